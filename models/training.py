"""What the stage-1 and stage-2 training loops share: per-step seeds, the DDP rank, bf16 autocast,
the metrics window and the divergence error.

Determinism: each loop seeds every step's randomness from a key such as (seed, rank, step) with
`step_seeds`, and takes each epoch's data from a `BatchSource` as a function of (epoch, batch), so
a run resumed from any checkpoint ends with the same weights, bit for bit on CPU, as a run never
interrupted, and no RNG state needs storing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.distributed as dist

from touchwild.models.batches import BatchSource


class MetricsLogger(Protocol):
    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        """E.g. mlflow.log_metrics; called on rank 0 only."""


class TrainingDiverged(RuntimeError):
    """A non-finite loss or gradient norm; nothing was written for that step."""


def step_seeds(*key: int) -> tuple[int, int]:
    """Two independent 32-bit seeds from an integer key such as (seed, rank, step)."""
    first, second = np.random.SeedSequence(list(key)).generate_state(2)
    return int(first), int(second)


def distributed() -> tuple[int, int]:
    """(rank, world size) of the initialised process group, else (0, 1)."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def step_batches(
    batches: BatchSource, start: int, end: int, seed: int, rank: int
) -> Iterator[tuple[int, float, object, float]]:
    """(step, epochs done after it, its batch, seconds waited for the batch) for the optimizer
    steps `start` .. `end` - 1. Epoch e's batches from batch j on come from `batches.epoch(e, j)`,
    the global RNG seeded from (seed, rank, e, j) where an epoch (or a resumed run) starts."""
    per_epoch = len(batches)
    iterator = None
    for step in range(start, end):
        epoch, index = divmod(step, per_epoch)
        if iterator is None or index == 0:
            torch.manual_seed(step_seeds(seed, rank, epoch, index)[0])
            iterator = iter(batches.epoch(epoch, index))
        waited = time.perf_counter()
        batch = next(iterator, None)
        if batch is None:
            raise RuntimeError(
                f"the batch source gave fewer than its {per_epoch} batches in epoch {epoch} "
                f"(ran out at batch {index}); its len() must count the batches it yields"
            )
        yield step, epoch + (index + 1) / per_epoch, batch, time.perf_counter() - waited


def default_device(device: str | torch.device | None) -> torch.device:
    """`device`, or this process's CUDA device when there is one, else the CPU."""
    if device is None:
        device = f"cuda:{torch.cuda.current_device()}" if torch.cuda.is_available() else "cpu"
    return torch.device(device)


def autocast(device: torch.device) -> torch.autocast:
    """bf16 autocast on CUDA; a no-op on the CPU (the determinism tests run there)."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=device.type == "cuda")


def optimizer_step(
    loss: torch.Tensor,
    parameters,
    optimizer: torch.optim.Optimizer,
    grad_clip_norm: float | None,
    number: int,
    world: int,
    checkpoint: Path | None,
) -> float:
    """The `number`-th optimizer step on `loss`; returns the loss averaged over ranks. A non-finite
    loss or gradient norm raises TrainingDiverged (nothing stepped), naming `checkpoint`, the
    newest good one."""
    reported = loss.detach().clone()
    if world > 1:
        dist.all_reduce(reported)  # a sum: gloo has no average
    value = reported.item() / world
    kept = f"the last good checkpoint, {checkpoint}, is kept" if checkpoint else "none was written"
    if not math.isfinite(value):
        raise TrainingDiverged(
            f"loss is {value} at step {number}; training stopped and {kept}. Look for "
            "NaN/inf in that step's batch, or lower the learning rate"
        )
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip_norm is not None:
        norm = torch.nn.utils.clip_grad_norm_(parameters, grad_clip_norm)
        if not torch.isfinite(norm):
            raise TrainingDiverged(
                f"gradient norm is {norm.item()} at step {number}; training stopped and {kept}"
            )
    optimizer.step()
    return value


def log(logger: MetricsLogger | None, metrics: dict[str, float], step: int) -> None:
    if logger is not None:
        logger.log_metrics(metrics, step)


@dataclass(frozen=True)
class WarmupCosine:
    """LambdaLR factor of optimizer step k (0-based): (k + 1) / W for k < W, then
    0.5 (1 + cos(pi (k - W) / (T - W))); W = warmup steps, T = total steps."""

    total_steps: int
    warmup_steps: int

    def __call__(self, step: int) -> float:
        if step < self.warmup_steps:
            return (step + 1) / self.warmup_steps
        progress = min(1.0, (step - self.warmup_steps) / max(1, self.total_steps - self.warmup_steps))
        return 0.5 * (1.0 + math.cos(math.pi * progress))


class MetricsWindow:
    """Loss, throughput, data-wait share and learning rates since the last log.

    The optimizer's param groups carry a "name"; the one named "main" is logged as `lr`, every
    other as `lr_<name>`.
    """

    def __init__(self) -> None:
        self.start, self.wait, self.losses, self.samples = time.perf_counter(), 0.0, [], 0
        self.lrs: dict[str, float] = {}

    def add(self, loss: float, samples: int, optimizer: torch.optim.Optimizer) -> None:
        """Count a step, with the learning rates it used."""
        self.losses.append(loss)
        self.samples += samples
        self.lrs = {group["name"]: group["lr"] for group in optimizer.param_groups}

    def metrics(self, epoch: float) -> dict[str, float]:
        elapsed = max(time.perf_counter() - self.start, 1e-9)
        rates = {("lr" if name == "main" else f"lr_{name}"): lr for name, lr in self.lrs.items()}
        return {
            "loss": float(np.mean(self.losses)),
            **rates,
            "epoch": epoch,
            "samples_per_s": self.samples / elapsed,
            "data_wait_share": self.wait / elapsed,
        }
