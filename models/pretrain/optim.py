"""AdamW with two learning rates (the CLIP tower lower) and a linear-warmup-then-cosine schedule."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch.optim.lr_scheduler import LambdaLR

from touchwild.models.config import TrainConfig
from touchwild.models.mae import MAE


def param_groups(mae: MAE, config: TrainConfig) -> list[dict]:
    """[{"name": "clip", lr: clip_lr}: the open_clip vision tower; {"name": "main", lr: lr}: the rest
    (tactile CNN and tokens, projection, fusion, mask token, decoder)]. Weight decay on all."""
    clip = list(mae.encoder.vision.visual.parameters())
    clip_ids = {id(p) for p in clip}
    main = [p for p in mae.parameters() if id(p) not in clip_ids]
    return [
        {"name": "clip", "params": clip, "lr": config.clip_lr, "weight_decay": config.weight_decay},
        {"name": "main", "params": main, "lr": config.lr, "weight_decay": config.weight_decay},
    ]


def build_optimizer(mae: MAE, config: TrainConfig) -> torch.optim.AdamW:
    return torch.optim.AdamW(param_groups(mae, config), lr=config.lr, weight_decay=config.weight_decay)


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


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int, warmup_ratio: float) -> LambdaLR:
    """Per-step schedule: `round(warmup_ratio * total_steps)` warmup steps, cosine to 0 at the end."""
    return LambdaLR(optimizer, WarmupCosine(total_steps, round(warmup_ratio * total_steps)))
