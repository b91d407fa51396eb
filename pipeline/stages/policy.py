"""policy stage: stage-2 diffusion policy training, one run per entry of `policy.runs` (`policy@<run>`).

A run names a downstream task, an encoder (the paper's four rows or `tokens`) and the pretraining
variant it stands on, whose folder dvc.yaml passes as `--stage1` (`out/pretrain/<variant>`):
every encoder takes the architecture of its `encoder_ema.safetensors`, and the pretrained ones
(`with_pretraining`, `tokens`) its weights, every tensor or an error. Recipe: the task's demos,
split by whole demo (`policy.split`; only the sessions matching `policy.sessions`), the first
`demos` training demos where the run says so; windows at the env's control rate
(`models.reader.EpisodeWindowDataset`), their frames encoded once where `train.freeze_encoder`
holds the encoder (`models.policy.features.FeatureWindows`); `models.policy.train_policy`,
resumed from `--out`'s newest checkpoint of the same run. Writes `<out>/policy_ema.safetensors`
(what evaluation loads), `<out>/policy.safetensors`, `<out>/checkpoints/`, `<out>/epochs/` (kept epochs),
`<out>/data.json` (task, encoder, demos, data hash), and the loss curve to `--plots`.
The `state` oracle reads no images: its privileged state comes from the sessions' ground truth
under `--raw` (`pipeline.oracle_state`), lined up with the dataset's rows.
"""

from __future__ import annotations

import csv
import dataclasses
import fnmatch
import io
import json
from pathlib import Path

import click
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.models.policy.config import (
    ORACLE,
    ROWS,
    AugmentConfig,
    DiffusionConfig,
    PolicyTrainConfig,
    UNetConfig,
)
from touchwild.pipeline.stage_record import Stage, StageRun, variant_entry

STAGE1_FILE = "encoder_ema.safetensors"
LOSS_COLUMNS = ("step", "epoch", "loss", "val_loss", "lr", "samples_per_s")


class PolicyModelParams(Params):
    """What `models.policy.PolicyConfig` takes beyond the encoder (which comes from stage 1)."""

    tactile_dim: int = Field(512, ge=1)  # `without_cross_attention`'s tactile CNN feature
    obs_horizon: int = Field(2, ge=1)
    action_horizon: int = Field(16, ge=1)
    unet: UNetConfig = UNetConfig()
    diffusion: DiffusionConfig = DiffusionConfig()
    augment: AugmentConfig = AugmentConfig()  # image crop and colour jitter in training (off by default)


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


class PolicyParams(Params):
    """The `policy:` section of params.yaml (docs/policy.md)."""

    model: PolicyModelParams = PolicyModelParams()
    train: PolicyTrainConfig = PolicyTrainConfig()
    batch_size: int = Field(64, ge=1)
    loader_workers: int = Field(1, ge=0)
    device: str = Field("auto", pattern="^(auto|cpu|cuda(:[0-9]+)?)$")
    control_rate_hz: float = Field(10.0, gt=0)  # one obs/action step; the env's control_rate_hz
    anchor_every: int = Field(1, ge=1)  # every n-th row anchors a window (1: every row, as diffusion_policy)
    sessions: tuple[str, ...] = ()  # only sessions matching these patterns (fnmatch; empty: every session)
    split: PolicySplitParams = PolicySplitParams()
    runs: dict[str, PolicyRunParams] = Field(min_length=1)

    def run(self, name: str | None) -> PolicyRunParams:
        return variant_entry(self.runs, name, "policy run", "policy.runs")


class LossCurve:
    """Forwards the loop's metrics to MLflow and keeps the rows of the loss-curve CSV."""

    def __init__(self, tracked):
        self.tracked, self.rows = tracked, []

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        self.tracked.log_metrics(metrics, step=step)
        if self.rows and self.rows[-1]["step"] == step:
            self.rows[-1].update(metrics)
        else:
            self.rows.append({"step": step, **metrics})

    def csv(self) -> str:
        text = io.StringIO()
        writer = csv.DictWriter(text, LOSS_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(self.rows)
        return text.getvalue()


def _demos(handle, params: PolicyParams, name: str, spec: PolicyRunParams):
    """(train keys, val keys) of the run's task; a ClickException naming the count where too few."""
    from touchwild.formats.dataset import split_demos

    keys = [k for k in handle.select(tasks=[spec.task]) if _wanted(k, params.sessions)]
    if not keys:
        tasks = sorted(set(handle.episodes["task"].to_pylist()))
        within = f" in sessions {', '.join(params.sessions)}" if params.sessions else ""
        raise click.ClickException(
            f"policy@{name}: the dataset {handle.root} has no demo of task {spec.task!r}{within} "
            f"(its tasks: {', '.join(tasks)}); record that task's demos or fix policy.runs.{name}.task"
        )
    need = 2 if params.split.val_fraction > 0 else 1
    if len(keys) < need:
        raise click.ClickException(
            f"policy@{name}: task {spec.task!r} has {len(keys)} demo(s); the split needs at least {need} "
            "(one to train, one to validate); record more or set policy.split.val_fraction: 0"
        )
    split = split_demos(keys, params.split.val_fraction, seed=params.split.seed)
    train = split.train
    if spec.demos is not None:
        if spec.demos > len(train):
            raise click.ClickException(
                f"policy@{name}: demos: {spec.demos} asked, task {spec.task!r} has {len(train)} "
                f"training demos ({len(split.val)} more are validation)"
            )
        train = train[: spec.demos]
    return train, split.val


def _wanted(key: str, patterns: tuple[str, ...]) -> bool:
    """Whether episode `key` ("session/demo") belongs to a session matching one of `patterns`."""
    session = key.split("/", 1)[0]
    return not patterns or any(fnmatch.fnmatchcase(session, p) for p in patterns)


def _windows(handle, keys, spec, name: str, side: str, state=None):
    """The windows of `keys` (with the oracle's `state`, and then no images), saying which demos were
    left out and why; an error if none is left."""
    from touchwild.models.reader import EpisodeWindowDataset

    windows = EpisodeWindowDataset(handle, keys, spec, with_images=state is None, state=state)
    for why, left in (("without any pose", windows.skipped), ("shorter than one window", windows.too_short)):
        if left:
            click.echo(f"policy@{name}: {len(left)} {side} demo(s) left out, {why}: {', '.join(left)}")
    if keys and not windows.episodes:
        raise click.ClickException(
            f"policy@{name}: none of the {len(keys)} {side} demos is usable (a window spans "
            f"{spec.steps()} control steps at {spec.control_rate_hz} Hz); lower the horizons or "
            "record longer demos"
        )
    return windows


def main(run: StageRun) -> None:
    from torch.utils.data import DataLoader, Subset

    from touchwild.formats.atomic import atomic_write_text
    from touchwild.formats.dataset import open_dataset
    from touchwild.models.batches import ShuffledBatches
    from touchwild.models.policy import PolicyConfig
    from touchwild.models.policy.features import HeldWindows
    from touchwild.models.policy.obs_encoder import stage1_config
    from touchwild.models.policy.train import train_policy
    from touchwild.models.reader import WindowSpec
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.tracking import stage_run
    from touchwild.pipeline.train_run import (
        StepProgress,
        join_distributed,
        resolve_device,
        resume_only_the_same_run,
    )

    params: PolicyParams = run.params
    name, spec = run.variant, params.run(run.variant)
    out, device = Path(run.out), resolve_device(params.device)
    rank, world = join_distributed(device)
    stage1 = Path(run.inputs["stage1"]) / STAGE1_FILE
    try:
        handle = open_dataset(run.inputs["dataset"])
    except (FileNotFoundError, ValueError) as error:
        raise click.ClickException(f"policy@{name}: {error}") from error
    train_keys, val_keys = _demos(handle, params, name, spec)
    state_keys, state = (), None
    if spec.encoder == ORACLE:
        state_keys, state = _oracle(run.inputs["raw"], handle, [*train_keys, *val_keys], name)
    try:
        encoder = stage1_config(stage1)
        model = params.model
        config = PolicyConfig(
            encoder=spec.encoder,
            vision_tactile=encoder,
            tactile_dim=model.tactile_dim,
            obs_horizon=model.obs_horizon,
            action_horizon=model.action_horizon,
            unet=model.unet,
            diffusion=model.diffusion,
            state_keys=state_keys,
            augment=model.augment,
        )
    except FileNotFoundError as error:
        raise click.ClickException(
            f"policy@{name}: {error} (run `dvc repro pretrain@{spec.pretrain}`)"
        ) from error
    except ValueError as error:
        raise click.ClickException(f"policy@{name}: {error}") from error
    train_cfg = params.train if spec.epochs is None else dataclasses.replace(params.train, epochs=spec.epochs)
    window = WindowSpec(config.obs_horizon, config.action_horizon, params.control_rate_hz)
    windows = _windows(handle, train_keys, window, name, "training", state)
    val = _windows(handle, val_keys, window, name, "validation", state)
    if state is None:
        _check_image_size(windows, config, name)
    low_dim = windows.low_dim()
    items = range(0, len(windows), params.anchor_every)
    if state is not None:  # no image to decode: each window built once (the reader was half a step)
        anchors = HeldWindows(windows, items)
    elif train_cfg.freeze_encoder:
        anchors = _encoded(
            windows, items, config, train_cfg, low_dim, stage1, device, params.batch_size, name
        )
    else:
        anchors = Subset(windows, items)
    try:
        batches = ShuffledBatches(
            anchors,
            params.batch_size,
            train_cfg.seed,
            params.loader_workers,
            rank,
            world,
            device.startswith("cuda"),
        )
    except ValueError as error:
        raise click.ClickException(f"policy@{name}: {error}") from error
    data_hash = windows.content_hash()
    click.echo(
        f"policy@{name}: {spec.task}, {spec.encoder} on pretrain@{spec.pretrain}; {len(windows.episodes)} "
        f"train demos ({len(anchors)} windows), {len(val.episodes)} val; {len(batches)} batches an epoch on "
        f"{device} x {world}"
    )
    logged = {
        "policy": params.model_dump(exclude={"runs"}),
        "run": spec.model_dump(),
        "model": dataclasses.asdict(config),
        "data": {
            "train_demos": len(windows.episodes),
            "val_demos": len(val.episodes),
            "windows": len(anchors),
        },
    }
    identity = {
        "model": logged["model"],
        "train": dataclasses.asdict(train_cfg),
        "data_hash": data_hash,
        "batch_size": params.batch_size,
        "anchor_every": params.anchor_every,
        "world_size": world,
    }
    if rank == 0:
        resume_only_the_same_run(out, identity, STAGE.code)
    with stage_run(f"policy@{name}", params=logged) as tracked:
        tracked.tag_input("train_data", data_hash)
        curve = LossCurve(tracked)
        val_batches = (
            DataLoader(val, batch_size=params.batch_size, num_workers=params.loader_workers)
            if len(val)
            else None
        )
        steps = train_cfg.epochs * len(batches)
        with StepProgress(curve, steps, f"policy@{name}", rank == 0) as progress:
            result = train_policy(
                config,
                train_cfg,
                batches,
                out,
                low_dim,
                val_batches,
                stage1=stage1 if config.pretrained else None,
                logger=progress,
                device=device,
            )
        if rank != 0:
            return
        if result.loaded is not None:
            click.echo(f"policy@{name}: {result.loaded}")
            tracked.log_metrics({"stage1_tensors_loaded": result.loaded.loaded, "stage1_tensors_missing": 0})
        data = {
            "task": spec.task,
            "encoder": spec.encoder,
            "train": list(train_keys),
            "val": list(val_keys),
            "data_hash": data_hash,
            "stage1": str(stage1),
        }
        atomic_write_text(out / "data.json", json.dumps(data, indent=1) + "\n")
        tracked.log_artifact(result.ema_weights)
    if run.plots is not None:
        atomic_write_text(Path(run.plots), curve.csv())
    losses = [row["loss"] for row in curve.rows if "loss" in row]
    write_metrics(
        run.metrics,
        {  # the run's task and encoder: params.yaml policy.runs
            "steps": result.step,
            "train_demos": len(windows.episodes),
            "loss": losses[-1] if losses else None,  # the last logged; every step: the plots CSV
            "val_loss": result.val_loss,
        },
    )
    click.echo(f"policy@{name}: {result.step} steps, val loss {result.val_loss} -> {result.ema_weights}")


def _encoded(
    windows, items, config, train_cfg, low_dim, stage1: Path, device: str, batch_size: int, name: str
):
    """`FeatureWindows` of `items`: each frame through the encoder the run starts from and keeps
    (`train.freeze_encoder`), the same seeded init and stage-1 weights as `train_policy`'s."""
    from tqdm import tqdm

    from touchwild.models.policy.features import FeatureWindows
    from touchwild.models.policy.train import initial_policy

    policy, _ = initial_policy(config, train_cfg.seed, low_dim, stage1 if config.pretrained else None)
    bar = lambda batches: tqdm(batches, desc=f"policy@{name}: encoding frames", unit="batch")
    return FeatureWindows(windows, items, policy.obs_encoder.to(device), batch_size, progress=bar)


def _oracle(raw: Path | None, handle, keys: list[str], name: str):
    """The `state` oracle's state keys and privileged state per episode (`pipeline.oracle_state`)."""
    from touchwild.pipeline.oracle_state import OracleStateError, oracle_states

    if raw is None:
        raise click.ClickException(
            f"policy@{name}: the `state` oracle reads the sessions' ground truth: pass --raw (e.g. data/raw)"
        )
    try:
        return oracle_states(raw, handle, keys)
    except OracleStateError as error:
        raise click.ClickException(f"policy@{name}: {error}") from error


def _check_image_size(windows, config, name: str) -> None:
    """The dataset's images must be the size the vision tower was built for."""
    size = config.vision_tactile.vision.image_size_px
    got = tuple(windows[0]["obs"]["image"].shape[-2:])
    if got != (size, size):
        raise click.ClickException(
            f"policy@{name}: the dataset's images are {got[0]}x{got[1]} px, the encoder takes {size}x{size} "
            "(dataset.image_size_px and pretrain.model.encoder.vision.image_size_px must agree)"
        )


STAGE = Stage(
    name="policy",
    help="Stage-2 diffusion policy training of one run (params.yaml policy.runs).",
    main=main,
    inputs=("dataset", "stage1", "raw"),
    optional_inputs=("raw",),  # the `state` oracle's ground truth; the other rows read none
    params=PolicyParams,
    code=(
        "touchwild.pipeline.stages.policy",
        "touchwild.pipeline.train_run",
        "touchwild.pipeline.oracle_state",
        "touchwild.models",
        "touchwild.formats",
    ),
    variants=True,
    plots=True,
)
