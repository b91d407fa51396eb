"""Resumable training checkpoints of both stages: one folder per step, renamed into place whole, no pickle.

    <out>/checkpoints/step_00000400/
        <name>.safetensors     each module given, e.g. model (the online MAE or policy) and ema,
                               written by the caller's `save` (its config in the metadata)
        optimizer.safetensors  AdamW's state tensors, as "state.<param index>.<name>"
        state.json             step, the run's identity (configs, total steps), optimizer param
                               groups, scheduler state

A folder is built under a hidden temp name and renamed to `step_*` only when complete, so a kill
-9 at any moment leaves the previous folders intact; temp leftovers are removed on the next run.
RNG state is not stored: the loops seed each step from (seed, rank, step) (`models.training`).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path

import torch
from safetensors.torch import load_file
from torch import nn

from touchwild.formats.atomic import atomic_dir
from touchwild.models.checkpoint import load_into, save_tensors

STEP_PREFIX = "step_"


def checkpoints_dir(out_dir: Path) -> Path:
    return Path(out_dir) / "checkpoints"


def checkpoint_folder(out_dir: Path, step: int) -> Path:
    return checkpoints_dir(out_dir) / f"{STEP_PREFIX}{step:08d}"


def latest_checkpoint(out_dir: Path) -> Path | None:
    """The complete checkpoint folder of the highest step, or None."""
    folders = sorted(checkpoints_dir(out_dir).glob(f"{STEP_PREFIX}*"))
    return next((f for f in reversed(folders) if (f / "state.json").is_file()), None)


def remove_stale(out_dir: Path, keep: int) -> None:
    """Delete temp folders of interrupted writes and all but the newest `keep` checkpoints."""
    root = checkpoints_dir(out_dir)
    for leftover in root.glob(f".{STEP_PREFIX}*"):
        shutil.rmtree(leftover, ignore_errors=True)
    for old in sorted(root.glob(f"{STEP_PREFIX}*"))[:-keep]:
        shutil.rmtree(old, ignore_errors=True)


def _optimizer_parts(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """AdamW's state dict split into tensors (for safetensors) and the rest (for JSON)."""
    state = optimizer.state_dict()
    tensors, scalars = {}, {}
    for index, values in state["state"].items():
        for name, value in values.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{index}.{name}"] = value
            else:
                scalars[f"{index}.{name}"] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def _optimizer_state(tensors: dict[str, torch.Tensor], rest: dict) -> dict:
    state: dict[int, dict] = {}
    for key, value in [*tensors.items(), *(("state." + k, v) for k, v in rest["scalars"].items())]:
        _, index, name = key.split(".", 2)
        state.setdefault(int(index), {})[name] = value
    groups = [{**group, "betas": tuple(group["betas"])} for group in rest["param_groups"]]
    return {"state": state, "param_groups": groups}


def save_training_state(
    out_dir: Path,
    step: int,
    modules: Mapping[str, nn.Module],
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    identity: dict,
    save: Callable[[Path, nn.Module], None],
) -> Path:
    """Write `<out>/checkpoints/step_<step>/` (skipped if it exists: the same step is the same state).

    `save(path, module)` writes each of `modules` as `<name>.safetensors`; `identity` (JSON-able:
    configs, total steps) must be equal when the folder is loaded again.
    """
    target = checkpoint_folder(out_dir, step)
    if target.is_dir():
        return target
    tensors, rest = _optimizer_parts(optimizer)
    with atomic_dir(target) as tmp:
        for name, module in modules.items():
            save(tmp / f"{name}.safetensors", module)
        save_tensors(tmp / "optimizer.safetensors", tensors, {"format": "touchwild.optimizer/1"})
        record = {"step": step, "identity": identity, "optimizer": rest, "scheduler": scheduler.state_dict()}
        (tmp / "state.json").write_text(json.dumps(record, indent=1))
    return target


def _differences(saved: dict, now: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(saved.keys() | now.keys()):
        a, b = saved.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} in the checkpoint, {b!r} now")
    return out


def load_training_state(
    folder: Path,
    modules: Mapping[str, nn.Module],
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    identity: dict,
) -> int:
    """Restore everything from `folder` into the given objects; returns the step it was written at.

    Raises ValueError when the checkpoint was written by another run (another `identity`).
    """
    record = json.loads((folder / "state.json").read_text())
    if differences := _differences(record.get("identity", {}), json.loads(json.dumps(identity))):
        raise ValueError(
            f"{folder}: written by another run than this one ({'; '.join(differences)}); "
            "resume with the same configs and data, or start in a fresh out_dir"
        )
    for name, module in modules.items():
        device = str(next(module.parameters()).device)
        path = folder / f"{name}.safetensors"
        load_into(module, load_file(str(path), device=device), str(path))
    tensors = load_file(str(folder / "optimizer.safetensors"))
    optimizer.load_state_dict(_optimizer_state(tensors, record["optimizer"]))
    scheduler.load_state_dict(record["scheduler"])
    return record["step"]
