"""Typed, frozen configs of the stage-2 diffusion policy (paper appendix, downstream training table).

`PolicyConfig()` and `PolicyTrainConfig()` are the paper's values (ViT-B/16 at 224 px, obs horizon
2, action horizon 16, DDPM 50 / DDIM 16 steps, AdamW (0.95, 0.999), 3e-4 / 3e-5, batch 64 is the
caller's, 60 epochs). The observation encoder is one of `ENCODER_ROWS` (its class, fusion and
stage-1 weights): `ENCODERS` (the paper's four rows and this project's `tokens`) and the `state`
oracle (privileged state, `state_keys`); its architecture is an `EncoderConfig` of stage 1, so a
pretrained encoder and its policy cannot disagree on shapes. The configs are params models
(`formats.params.Params`): `PolicyModelParams`, the part params.yaml's `policy.model` sets, is
`PolicyConfig`'s base, and a policy file stores its `PolicyConfig` as JSON.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from touchwild.formats.params import Params
from touchwild.models.config import EncoderConfig
from touchwild.models.weights_metadata import read_metadata

FORMAT = "touchwild.policy/1"  # a policy file's metadata format (`Policy.save`)


@dataclass(frozen=True)
class EncoderRow:
    """One observation encoder a policy may have: the class that builds it (`module:Class`, whose
    `from_config(PolicyConfig)` makes it, imported when built), the stage-1 fusion it needs (None:
    any), whether it starts from the stage-1 file's weights, and whether it reads the env's
    privileged state in place of the image and pads. A new row is its class plus one entry here."""

    builder: str
    fusion: str | None = None
    loads_stage1: bool = False
    privileged: bool = False


_BUILT_IN = "touchwild.models.policy.obs_encoder"
ENCODER_ROWS: dict[str, EncoderRow] = {
    "vision_only": EncoderRow(f"{_BUILT_IN}:VisionOnly"),  # the tower's summary token (+ proprioception)
    "without_cross_attention": EncoderRow(f"{_BUILT_IN}:ConcatTactile"),  # ... and a 512-d tactile CNN
    "without_pretraining": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="cls"),  # stage 1's, fresh
    "with_pretraining": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="cls", loads_stage1=True),
    # this project's token-level fusion, pretrained
    "tokens": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="tokens", loads_stage1=True),
    "state": EncoderRow(f"{_BUILT_IN}:PrivilegedState", privileged=True),  # the diagnostic oracle
}
ROWS: tuple[str, ...] = tuple(ENCODER_ROWS)  # every encoder a policy may have
# the paper's four and `tokens`: the rows that see the image and pads
ENCODERS: tuple[str, ...] = tuple(n for n, row in ENCODER_ROWS.items() if not row.privileged)
(ORACLE,) = (n for n, row in ENCODER_ROWS.items() if row.privileged)  # "state"


class UNetConfig(Params):
    """diffusion_policy's ConditionalUnet1D: channels per level, FiLM from the observation."""

    down_dims: tuple[int, ...] = Field((256, 512, 1024), min_length=1)
    kernel_size: int = Field(5, ge=1)
    groups: int = Field(8, ge=1)  # GroupNorm groups; every entry of down_dims must be divisible by it
    step_embed_dim: int = Field(128, ge=1)

    @model_validator(mode="after")
    def _groups_divide_dims(self) -> UNetConfig:
        if any(d % self.groups for d in self.down_dims):
            raise ValueError(
                f"UNetConfig: down_dims {self.down_dims} must be divisible by groups {self.groups}"
            )
        return self


class DiffusionConfig(Params):
    """The noise schedules (diffusers): DDPM to train, DDIM to act."""

    train_steps: int = Field(50, ge=1)
    inference_steps: int = Field(16, ge=1)
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: Literal["epsilon"] = "epsilon"
    clip_sample: bool = True  # actions are normalised to [-1, 1]

    @model_validator(mode="after")
    def _fewer_inference_steps(self) -> DiffusionConfig:
        if self.inference_steps > self.train_steps:
            raise ValueError(
                f"DiffusionConfig: inference_steps {self.inference_steps} must be in 1..train_steps "
                f"({self.train_steps})"
            )
        return self


class AugmentConfig(Params):
    """Image augmentation inside the observation encoder (`models.policy.augment`), in every image row
    alike; off by default and in the paper profile. `crop_fraction` < 1: a random crop of that
    share of each side in training, the centre crop in evaluation (Diffusion Policy's
    CropRandomizer); `color_jitter`: UMI's ColorJitter(0.3, 0.4, 0.5, 0.08), in training only."""

    crop_fraction: float = Field(1.0, gt=0, le=1)  # 1: no crop; 0.9 crops 86 px of 96
    color_jitter: bool = False


class PolicyModelParams(Params):
    """A policy's settings that params.yaml's `policy.model` gives: all but its encoder row, the
    row's stage-1 architecture and the oracle's keys, which the run, the stage-1 file and the task
    give (`PolicyConfig` adds them)."""

    tactile_dim: int = Field(512, ge=1)  # `without_cross_attention`'s tactile CNN feature
    obs_horizon: int = Field(2, ge=1)  # image, tactile and proprioception steps
    action_horizon: int = Field(16, ge=1)
    # the actions' ranges: one per dimension over the chunk (diffusion_policy's), or one per chunk
    # step and dimension (the near steps keep millimetres that the far steps' range would flatten)
    action_norm: Literal["per_dim", "per_step"] = "per_dim"
    unet: UNetConfig = UNetConfig()
    diffusion: DiffusionConfig = DiffusionConfig()
    augment: AugmentConfig = AugmentConfig()  # the image rows' training augmentation


class PolicyConfig(PolicyModelParams):
    """Observation encoder, denoiser, schedules and horizons of one policy."""

    encoder: str = "with_pretraining"  # a key of ENCODER_ROWS
    vision_tactile: EncoderConfig = EncoderConfig()  # the stage-1 architecture
    state_keys: tuple[str, ...] = ()  # the `state` oracle's privileged values (ground truth `oracle_*`)

    @model_validator(mode="after")
    def _row_fits(self) -> PolicyConfig:
        if self.encoder not in ENCODER_ROWS:
            close = difflib.get_close_matches(str(self.encoder), ENCODER_ROWS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(ENCODER_ROWS)}"
            raise ValueError(f"PolicyConfig: unknown encoder {self.encoder!r}{hint}")
        if self.row.privileged != bool(self.state_keys):
            raise ValueError(
                f"PolicyConfig: the `{ORACLE}` encoder needs state_keys (the privileged values it reads) and "
                f"no other encoder takes them; got encoder {self.encoder!r} with {len(self.state_keys)} keys"
            )
        fusion = self.row.fusion
        if fusion is not None and self.vision_tactile.fusion != fusion:
            raise ValueError(
                f"PolicyConfig: encoder {self.encoder!r} needs vision_tactile.fusion {fusion!r}, "
                f"got {self.vision_tactile.fusion!r}"
            )
        levels = len(self.unet.down_dims) - 1
        if self.action_horizon % (2**levels):
            raise ValueError(
                f"PolicyConfig: action_horizon {self.action_horizon} must be divisible by "
                f"{2**levels} (the U-Net halves it {levels} times)"
            )
        return self

    @property
    def row(self) -> EncoderRow:
        return ENCODER_ROWS[self.encoder]

    @property
    def pretrained(self) -> bool:
        """Whether this encoder starts from stage-1 weights."""
        return self.row.loads_stage1


class PolicyTrainConfig(Params):
    """Stage-2 optimisation. The batch size and the split belong to the caller's data."""

    epochs: int = Field(60, ge=1)
    lr: float = Field(3e-4, gt=0)  # the denoiser, and encoder parts trained from scratch
    encoder_lr: float = Field(3e-5, ge=0)  # encoder parts that start from weights (stage 1 or CLIP)
    betas: tuple[float, float] = (0.95, 0.999)
    weight_decay: float = Field(1e-6, ge=0)  # diffusion_policy's
    warmup_steps: int = Field(500, ge=0)  # linear, then cosine decay to 0
    # diffusion_policy's EMA: decay = min(ema_max, 1 - (1 + step) ** -power)
    ema_power: float = Field(0.75, gt=0)
    ema_max: float = Field(0.9999, ge=0, le=1)
    grad_clip_norm: float | None = Field(1.0, gt=0)  # the paper is silent
    # the encoder keeps its starting weights and each frame is encoded once (`FeatureWindows`): a
    # CPU profile's shortcut, for every encoder row alike; the paper trains the encoder end to end
    freeze_encoder: bool = False
    seed: int = 42
    checkpoint_every_steps: int = Field(500, ge=1)
    keep_checkpoints: int = Field(2, ge=1)
    keep_epochs: tuple[int, ...] = ()  # EMA weights kept at these epochs (the low-epoch ablation)
    val_every_steps: int = Field(500, ge=1)
    log_every_steps: int = Field(50, ge=1)

    @model_validator(mode="after")
    def _kept_epochs_run(self) -> PolicyTrainConfig:
        outside = [e for e in self.keep_epochs if not 1 <= e <= self.epochs]
        if outside:
            raise ValueError(f"PolicyTrainConfig: keep_epochs {outside} outside 1..epochs ({self.epochs})")
        return self


def read_policy_config(path: Path) -> PolicyConfig:
    """The config of a policy file from its header alone (no torch): what an evaluation sets its env
    up from before its workers load the weights."""
    metadata = read_metadata(path, FORMAT, "policy file", "Policy.save")
    return PolicyConfig.model_validate_json(metadata["config"])
