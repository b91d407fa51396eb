"""The stage-1 training loop: plain PyTorch, CPU or CUDA (bf16 autocast), DDP under torchrun.

Determinism: every step seeds its own randomness from (seed, rank, step), the masks from a
`torch.Generator` and dropout from the global RNG, and each epoch's data comes from
`batches.epoch(epoch, start)`; so a run resumed from any checkpoint ends with the same weights,
bit for bit on CPU, as a run never interrupted, and no RNG state needs storing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from touchwild.models.checkpoint import save_weights
from touchwild.models.config import MAEConfig, TrainConfig
from touchwild.models.ema import EMA
from touchwild.models.mae import MAE
from touchwild.models.masking import random_masking
from touchwild.models.pretrain import state
from touchwild.models.pretrain.batches import Batch, BatchSource
from touchwild.models.pretrain.optim import build_optimizer, build_scheduler

MAE_WEIGHTS = "mae.safetensors"  # the online MAE at the end of training
EMA_WEIGHTS = "encoder_ema.safetensors"  # the EMA encoder at the end: what stage 2 and the figures load


class MetricsLogger(Protocol):
    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        """E.g. mlflow.log_metrics; called on rank 0 only."""


class TrainingDiverged(RuntimeError):
    """A non-finite loss or gradient norm; nothing was written for that step."""


@dataclass
class TrainResult:
    step: int  # optimizer steps done
    total_steps: int
    checkpoint: Path | None  # the newest training checkpoint folder
    mae_weights: Path | None  # <out>/mae.safetensors, once training is complete
    ema_weights: Path | None  # <out>/encoder_ema.safetensors, once training is complete
    val_loss: float | None  # the last validation loss of the online model
    val_loss_ema: float | None  # ... of the EMA encoder with the online decoder


@dataclass
class _Run:
    """What one training run updates."""

    mae: MAE
    model: nn.Module  # `mae`, or `mae` wrapped in DDP
    ema: EMA
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    checkpoint: Path | None  # the newest checkpoint folder written or resumed from


def _distributed() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _seeds(*key: int) -> tuple[int, int]:
    """Two independent 32-bit seeds from an integer key such as (seed, rank, step)."""
    first, second = np.random.SeedSequence(list(key)).generate_state(2)
    return int(first), int(second)


def _to_device(batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    missing = {"image", "tactile"} - set(batch)
    if missing:
        raise ValueError(
            f"a training batch lacks {sorted(missing)}; a batch maps 'image' (B, 3, H, W) and "
            "'tactile' (B, 1, 24, 32)"
        )
    return batch["image"].to(device, non_blocking=True), batch["tactile"].to(device, non_blocking=True)


def _masks(config: MAEConfig, batch_size: int, seed: int, device: torch.device) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    mask = random_masking(
        batch_size,
        generator,
        config.encoder.num_tactile_patches,
        config.mask_ratio_range,
        config.unmasked_share,
    )  # (B, 48)
    return mask.to(device)


def _autocast(device: torch.device) -> torch.autocast:
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=device.type == "cuda")


@torch.no_grad()
def evaluate(mae: MAE, batches: Iterable[Batch], seed: int, encoder: nn.Module | None = None) -> float:
    """Mean reconstruction loss over `batches` (per sample), with masks drawn from `seed` alone, so
    successive evaluations are comparable; `encoder` (e.g. the EMA one) replaces the online one."""
    device = next(mae.parameters()).device
    was_training = mae.training
    mae.eval()
    mask_seed, total, count = seed, 0.0, 0
    for batch in batches:
        image, tactile = _to_device(batch, device)
        mask_seed, _ = _seeds(mask_seed)
        mask = _masks(mae.config, len(image), mask_seed, device)  # (B, 48)
        with _autocast(device):
            loss = mae(image, tactile, mask, encoder=encoder).loss
        total, count = total + loss.item() * len(image), count + len(image)
    mae.train(was_training)
    if count == 0:
        raise ValueError("the validation batches are empty; give at least one batch or pass val_batches=None")
    return total / count


def train_mae(
    config: MAEConfig,
    train: TrainConfig,
    batches: BatchSource,
    out_dir: Path,
    val_batches: Iterable[Batch] | None = None,
    *,
    logger: MetricsLogger | None = None,
    device: str | torch.device | None = None,
    stop_at_step: int | None = None,
) -> TrainResult:
    """Train the MAE for `train.epochs` epochs of `batches`, resuming from `out_dir`'s newest checkpoint.

    Writes checkpoints every `train.checkpoint_every_steps` steps and when it stops, then, once all
    steps are done, `<out>/mae.safetensors` and `<out>/encoder_ema.safetensors`. `stop_at_step`
    stops early after that many steps (the schedule still spans all epochs), to resume later.
    Under torchrun (torch.distributed initialised, world size > 1) the model is wrapped in DDP and
    only rank 0 writes and logs; `batches` must then give each rank its own share.
    """
    rank, world = _distributed()
    if device is None:
        device = f"cuda:{torch.cuda.current_device()}" if torch.cuda.is_available() else "cpu"
    device = torch.device(device)
    per_epoch = len(batches)
    if per_epoch < 1:
        raise ValueError(
            "the batch source gives no batch per epoch (too small a training set for the batch "
            "size); add data or lower the batch size"
        )
    total, out_dir = train.epochs * per_epoch, Path(out_dir)
    end = total if stop_at_step is None else min(stop_at_step, total)
    run, step = _start(config, train, total, device, out_dir, rank, world)

    iterator, window, val, val_ema = None, _Window(), None, None
    while step < end:
        epoch, index = divmod(step, per_epoch)
        if iterator is None or index == 0:
            torch.manual_seed(_seeds(train.seed, rank, epoch, index)[0])
            iterator = iter(batches.epoch(epoch, index))
        waited = time.perf_counter()
        batch = next(iterator, None)
        if batch is None:
            raise RuntimeError(
                f"the batch source gave fewer than its {per_epoch} batches in epoch {epoch} "
                f"(ran out at batch {index}); its len() must count the batches it yields"
            )
        image, tactile = _to_device(batch, device)
        window.wait += time.perf_counter() - waited
        mask_seed, dropout_seed = _seeds(train.seed, rank, step)
        torch.manual_seed(dropout_seed)
        mask = _masks(config, len(image), mask_seed, device)  # (B, 48)
        loss = _step(run, train, image, tactile, mask, step + 1, world)
        window.add(loss, len(image) * world, run.optimizer)
        run.scheduler.step()
        step += 1
        if step % train.checkpoint_every_steps == 0 or step == end:
            _save(run, out_dir, rank, step, total, train)
        if val_batches is not None and rank == 0 and (step % train.val_every_steps == 0 or step == end):
            val = evaluate(run.mae, val_batches, train.seed)
            val_ema = evaluate(run.mae, val_batches, train.seed, encoder=run.ema.module)
            _log(logger, {"val_loss": val, "val_loss_ema": val_ema}, step)
        if rank == 0 and (step % train.log_every_steps == 0 or step == end):
            _log(logger, window.metrics(epoch + (index + 1) / per_epoch), step)
            window = _Window()
    done = step == total and rank == 0
    if done:
        save_weights(out_dir / MAE_WEIGHTS, run.mae)
        save_weights(out_dir / EMA_WEIGHTS, run.ema.module)
    return TrainResult(
        step,
        total,
        run.checkpoint,
        out_dir / MAE_WEIGHTS if done else None,
        out_dir / EMA_WEIGHTS if done else None,
        val,
        val_ema,
    )


def _start(
    config: MAEConfig,
    train: TrainConfig,
    total: int,
    device: torch.device,
    out_dir: Path,
    rank: int,
    world: int,
) -> tuple[_Run, int]:
    """A fresh run (seeded by `train.seed`), or the one in `out_dir`'s newest checkpoint; and its step."""
    torch.manual_seed(train.seed)
    mae = MAE(config).to(device)
    ema = EMA(mae.encoder, train.ema_decay)
    optimizer = build_optimizer(mae, train)
    scheduler = build_scheduler(optimizer, total, train.warmup_ratio)
    checkpoint = state.latest_checkpoint(out_dir)
    step = 0
    if checkpoint is not None:
        step = state.load_training_state(checkpoint, total, mae, ema, optimizer, scheduler, train)
    if rank == 0:
        state.remove_stale(out_dir, train.keep_checkpoints)
    model = mae
    if world > 1:
        model = DistributedDataParallel(mae, device_ids=[device] if device.type == "cuda" else None)
    mae.train()
    return _Run(mae, model, ema, optimizer, scheduler, checkpoint), step


def _step(
    run: _Run,
    train: TrainConfig,
    image: torch.Tensor,
    tactile: torch.Tensor,
    mask: torch.Tensor,
    number: int,
    world: int,
) -> float:
    """The `number`-th optimizer step; returns its loss (averaged over ranks)."""
    with _autocast(image.device):
        loss = run.model(image, tactile, mask).loss
    reported = loss.detach().clone()
    if world > 1:
        dist.all_reduce(reported)  # a sum: gloo has no average
    value = reported.item() / world
    kept = f"the last good checkpoint, {run.checkpoint}, is kept" if run.checkpoint else "none was written"
    if not math.isfinite(value):
        raise TrainingDiverged(
            f"loss is {value} at step {number}; training stopped and {kept}. Look for "
            "NaN/inf in that step's batch, or lower the learning rate"
        )
    run.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if train.grad_clip_norm is not None:
        norm = torch.nn.utils.clip_grad_norm_(run.mae.parameters(), train.grad_clip_norm)
        if not torch.isfinite(norm):
            raise TrainingDiverged(
                f"gradient norm is {norm.item()} at step {number}; training stopped and {kept}"
            )
    run.optimizer.step()
    run.ema.update(run.mae.encoder)
    return value


def _save(run: _Run, out_dir: Path, rank: int, step: int, total: int, train: TrainConfig) -> None:
    """Rank 0 writes the checkpoint of `step`; every rank then points `run.checkpoint` at it."""
    if rank == 0:
        state.save_training_state(out_dir, step, total, run.mae, run.ema, run.optimizer, run.scheduler, train)
        state.remove_stale(out_dir, train.keep_checkpoints)
    if dist.is_available() and dist.is_initialized():
        dist.barrier()
    run.checkpoint = state.checkpoint_folder(out_dir, step)


def _log(logger: MetricsLogger | None, metrics: dict[str, float], step: int) -> None:
    if logger is not None:
        logger.log_metrics(metrics, step)


class _Window:
    """Loss, throughput and data-wait share since the last log."""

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
        return {
            "loss": float(np.mean(self.losses)),
            "lr": self.lrs["main"],
            "lr_clip": self.lrs["clip"],
            "epoch": epoch,
            "samples_per_s": self.samples / elapsed,
            "data_wait_share": self.wait / elapsed,
        }
