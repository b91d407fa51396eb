"""What one policy run trains on and with, before any step: the recipe the stage hands to
`models.policy.train_policy`.

- The task's demos (only sessions matching `policy.sessions`), split by whole demo
  (`policy.split`), the first `demos` training demos where the run says so (`run_demos`).
- The policy config: the encoder row of the run on the architecture of its stage-1 file
  (`encoder_ema.safetensors`), with `policy.model`'s horizons, U-Net, schedules and augmentation.
- The windows at the control rate (`models.reader.EpisodeWindowDataset`), every `anchor_every`-th
  row an anchor, less those deep in a demo's trailing stillness where `trailing_still_s` is set:
  for the `state` oracle with its privileged state from the sessions' ground truth and no images,
  each window built once (`HeldWindows`); with `train.freeze_encoder`, each frame through the
  encoder once (`FeatureWindows`); else read as drawn.
- The run's identity (model, training, data hash, batching): what a resumed run must match.

Every problem raises `RunError`, its message naming the fix.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch.utils.data import Dataset

from touchwild.models.policy.config import ORACLE, PolicyConfig, PolicyTrainConfig
from touchwild.models.reader import EpisodeWindowDataset
from touchwild.pipeline.policy.params import PolicyParams, PolicyRunParams

STAGE1_FILE = "encoder_ema.safetensors"


class RunError(ValueError):
    """A run whose inputs or settings cannot train; the message says what to change."""


@dataclass(frozen=True)
class PolicyRecipe:
    config: PolicyConfig
    train: PolicyTrainConfig  # the section's, with the run's epochs
    stage1: Path  # the stage-1 file the architecture (and, for the pretrained rows, the weights) come from
    train_keys: list[str]
    val_keys: list[str]
    windows: EpisodeWindowDataset  # every training window; `anchors` are what the batches draw
    val: EpisodeWindowDataset
    anchors: Dataset
    low_dim: tuple[
        np.ndarray, ...
    ]  # the normalisers' data: actions (N, Ta, 10), proprio (N, To, 10)[, state]
    data_hash: str
    trailing_still_s: float | None  # how far into a demo's trailing stillness windows were kept

    def identity(self, params: PolicyParams, world_size: int) -> dict:
        """What a resumed run must share with the checkpoints it finds."""
        return {
            "model": self.config.model_dump(mode="json"),
            "train": self.train.model_dump(mode="json"),
            "data_hash": self.data_hash,
            "batch_size": params.batch_size,
            "anchor_every": params.anchor_every,
            "trailing_still_s": self.trailing_still_s,
            "world_size": world_size,
        }


def build_recipe(
    handle,
    params: PolicyParams,
    name: str,
    spec: PolicyRunParams,
    stage1_dir: Path,
    raw: Path | None,
    device: str,
    say: Callable[[str], None],
) -> PolicyRecipe:
    """The recipe of run `name` (`spec`) on the dataset `handle`; `say` is told which demos were left out."""
    from touchwild.models.policy.features import HeldWindows
    from touchwild.models.policy.obs_encoder import stage1_config
    from touchwild.models.reader import WindowSpec

    train_keys, val_keys = run_demos(handle, params, name, spec)
    state_keys, state = (), None
    if spec.encoder == ORACLE:
        state_keys, state = _oracle(raw, handle, [*train_keys, *val_keys])
    stage1 = Path(stage1_dir) / STAGE1_FILE
    try:
        config = PolicyConfig(
            **dict(params.model_of(spec)),
            encoder=spec.encoder,
            vision_tactile=stage1_config(stage1),
            state_keys=state_keys,
        )
    except FileNotFoundError as error:
        raise RunError(f"{error} (run `dvc repro pretrain@{spec.pretrain}`)") from error
    except ValueError as error:
        raise RunError(str(error)) from error
    train = params.train if spec.epochs is None else params.train.replace(epochs=spec.epochs)
    window = WindowSpec(config.obs_horizon, config.action_horizon, params.control_rate_hz)
    windows = _windows(handle, train_keys, window, "training", state, say)
    val = _windows(handle, val_keys, window, "validation", state, say)
    if state is None:
        _check_image_size(windows, config)
    low_dim = windows.low_dim()
    items = range(0, len(windows), params.anchor_every)
    still_s = params.still_s(spec)
    if still_s is not None:
        kept = windows.without_trailing_still(items, still_s)
        say(
            f"{len(items) - len(kept)} of {len(items)} windows left out: over {still_s:g} s into their "
            "demo's trailing stillness (trailing_still_s)"
        )
        items = kept
    if state is not None:  # no image to decode: each window built once (the reader was half a step)
        anchors = HeldWindows(windows, items)
    elif train.freeze_encoder:
        anchors = _encoded(windows, items, config, train, low_dim, stage1, device, params.batch_size, name)
    else:
        from torch.utils.data import Subset

        anchors = Subset(windows, items)
    return PolicyRecipe(
        config,
        train,
        stage1,
        train_keys,
        val_keys,
        windows,
        val,
        anchors,
        low_dim,
        windows.content_hash(),
        still_s,
    )


def run_demos(handle, params: PolicyParams, name: str, spec: PolicyRunParams) -> tuple[list[str], list[str]]:
    """(train keys, val keys) of the run's task; a RunError naming the count where too few."""
    from touchwild.formats.dataset import split_demos

    keys = [k for k in handle.select(tasks=[spec.task]) if _wanted(k, params.sessions)]
    if not keys:
        tasks = sorted(set(handle.episodes["task"].to_pylist()))
        within = f" in sessions {', '.join(params.sessions)}" if params.sessions else ""
        raise RunError(
            f"the dataset {handle.root} has no demo of task {spec.task!r}{within} "
            f"(its tasks: {', '.join(tasks)}); record that task's demos or fix policy.runs.{name}.task"
        )
    need = 2 if params.split.val_fraction > 0 else 1
    if len(keys) < need:
        raise RunError(
            f"task {spec.task!r} has {len(keys)} demo(s); the split needs at least {need} "
            "(one to train, one to validate); record more or set policy.split.val_fraction: 0"
        )
    split = split_demos(keys, params.split.val_fraction, seed=params.split.seed)
    train = split.train
    if spec.demos is not None:
        if spec.demos > len(train):
            raise RunError(
                f"demos: {spec.demos} asked, task {spec.task!r} has {len(train)} "
                f"training demos ({len(split.val)} more are validation)"
            )
        train = train[: spec.demos]
    return train, split.val


def _wanted(key: str, patterns: tuple[str, ...]) -> bool:
    """Whether episode `key` ("session/demo") belongs to a session matching one of `patterns`."""
    session = key.split("/", 1)[0]
    return not patterns or any(fnmatch.fnmatchcase(session, p) for p in patterns)


def _windows(handle, keys, spec, side: str, state, say: Callable[[str], None]) -> EpisodeWindowDataset:
    """The windows of `keys` (with the oracle's `state`, and then no images), saying which demos were
    left out and why; a RunError if none is left."""
    windows = EpisodeWindowDataset(handle, keys, spec, with_images=state is None, state=state)
    for why, left in (("without any pose", windows.skipped), ("shorter than one window", windows.too_short)):
        if left:
            say(f"{len(left)} {side} demo(s) left out, {why}: {', '.join(left)}")
    if keys and not windows.episodes:
        raise RunError(
            f"none of the {len(keys)} {side} demos is usable (a window spans "
            f"{spec.steps()} control steps at {spec.control_rate_hz} Hz); lower the horizons or "
            "record longer demos"
        )
    return windows


def _encoded(windows, items, config, train, low_dim, stage1: Path, device: str, batch_size: int, name: str):
    """`FeatureWindows` of `items`: each frame through the encoder the run starts from and keeps
    (`train.freeze_encoder`), the same seeded init and stage-1 weights as `train_policy`'s."""
    from tqdm import tqdm

    from touchwild.models.policy.features import FeatureWindows
    from touchwild.models.policy.train import initial_policy

    policy, _ = initial_policy(config, train.seed, low_dim, stage1 if config.pretrained else None)
    bar = lambda batches: tqdm(batches, desc=f"policy@{name}: encoding frames", unit="batch")
    return FeatureWindows(windows, items, policy.obs_encoder.to(device), batch_size, progress=bar)


def _oracle(raw: Path | None, handle, keys: list[str]):
    """The `state` oracle's state keys and privileged state per episode (`pipeline.oracle_state`)."""
    from touchwild.pipeline.oracle_state import OracleStateError, oracle_states

    if raw is None:
        raise RunError("the `state` oracle reads the sessions' ground truth: pass --raw (e.g. data/raw)")
    try:
        return oracle_states(raw, handle, keys)
    except OracleStateError as error:
        raise RunError(str(error)) from error


def _check_image_size(windows, config: PolicyConfig) -> None:
    """The dataset's images must be the size the vision tower was built for."""
    size = config.vision_tactile.vision.image_size_px
    got = tuple(windows[0]["obs"]["image"].shape[-2:])
    if got != (size, size):
        raise RunError(
            f"the dataset's images are {got[0]}x{got[1]} px, the encoder takes {size}x{size} "
            "(dataset.image_size_px and pretrain.model.encoder.vision.image_size_px must agree)"
        )
