"""The `policy:` section of params.yaml (docs/policy.md): the model beyond the stage-1 encoder, the
training, the split and one entry per run."""

from __future__ import annotations

from typing import Any

from pydantic import Field, ValidationError, model_validator

from touchwild.formats.params import Params
from touchwild.models.policy.config import ROWS, PolicyModelParams, PolicyTrainConfig
from touchwild.pipeline.stage_record import variant_entry


class PolicySplitParams(Params):
    val_fraction: float = Field(0.1, ge=0, lt=1)  # whole demos, seeded
    seed: int = 42


class PolicyRunParams(Params):
    """One `policy@<run>`: what it trains on and with which encoder."""

    task: str
    encoder: str = Field(pattern="^(" + "|".join(ROWS) + ")$")
    pretrain: str = (
        "full"  # the pretrain variant (dvc.yaml: --stage1 out/pretrain/<it>); required by dvc.yaml
    )
    demos: int | None = Field(None, ge=1)  # only this many training demos (the low-data ablation)
    epochs: int | None = Field(None, ge=1)  # overrides train.epochs
    trailing_still_s: float | None = Field(None, ge=0)  # overrides policy.trailing_still_s
    # this run's own `policy.model` keys, merged over the section's (e.g. {action_norm: per_step})
    model: dict[str, Any] = Field(default_factory=dict)


class PolicyParams(Params):
    """The `policy:` section of params.yaml (docs/policy.md)."""

    model: PolicyModelParams = PolicyModelParams()
    train: PolicyTrainConfig = PolicyTrainConfig()
    batch_size: int = Field(64, ge=1)
    loader_workers: int = Field(1, ge=0)
    device: str = Field("auto", pattern="^(auto|cpu|cuda(:[0-9]+)?)$")
    control_rate_hz: float = Field(10.0, gt=0)  # one obs/action step; the env's control_rate_hz
    anchor_every: int = Field(1, ge=1)  # every n-th row anchors a window (1: every row, as diffusion_policy)
    # windows anchored more than this many seconds into a demo's trailing stillness (recorded on past
    # the task's end) are left out; None keeps every window
    trailing_still_s: float | None = Field(None, ge=0)
    sessions: tuple[str, ...] = ()  # only sessions matching these patterns (fnmatch; empty: every session)
    split: PolicySplitParams = PolicySplitParams()
    runs: dict[str, PolicyRunParams] = Field(min_length=1)

    def still_s(self, spec: PolicyRunParams) -> float | None:
        """How far into a demo's trailing stillness run `spec` keeps windows (None: all)."""
        return self.trailing_still_s if spec.trailing_still_s is None else spec.trailing_still_s

    @model_validator(mode="after")
    def _runs_models_validate(self) -> PolicyParams:
        for name, spec in self.runs.items():
            try:
                self.model_of(spec)
            except ValidationError as error:
                problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in error.errors())
                raise ValueError(f"runs.{name}.model: {problems}") from None
        return self

    def model_of(self, spec: PolicyRunParams) -> PolicyModelParams:
        """`policy.model` with run `spec`'s own keys merged in."""
        return self.model.merged(spec.model) if spec.model else self.model

    def run(self, name: str | None) -> PolicyRunParams:
        return variant_entry(self.runs, name, "policy run", "policy.runs")
