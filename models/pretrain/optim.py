"""AdamW with two learning rates (the CLIP tower lower) and a linear-warmup-then-cosine schedule."""

from __future__ import annotations

import torch
from torch.optim.lr_scheduler import LambdaLR

from touchwild.models.config import TrainConfig
from touchwild.models.mae import MAE
from touchwild.models.training import WarmupCosine


def param_groups(mae: MAE, config: TrainConfig) -> list[dict]:
    """[{"name": "clip", lr: clip_lr}: the vision tower's parameters that start from weights (the
    open_clip ViT built with `pretrained`; none for a random ViT or the cnn tower); {"name": "main",
    lr: lr}: the rest (tower from scratch, tactile CNN and tokens, projection, fusion, mask token,
    decoder)]. Weight decay on all."""
    clip = mae.encoder.vision.pretrained_parameters()
    clip_ids = {id(p) for p in clip}
    main = [p for p in mae.parameters() if id(p) not in clip_ids]
    return [
        {"name": "clip", "params": clip, "lr": config.clip_lr, "weight_decay": config.weight_decay},
        {"name": "main", "params": main, "lr": config.lr, "weight_decay": config.weight_decay},
    ]


def build_optimizer(mae: MAE, config: TrainConfig) -> torch.optim.AdamW:
    return torch.optim.AdamW(  # foreach: one fused update per group, not a loop over tensors
        param_groups(mae, config), lr=config.lr, weight_decay=config.weight_decay, foreach=True
    )


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int, warmup_ratio: float) -> LambdaLR:
    """Per-step schedule: `round(warmup_ratio * total_steps)` warmup steps, cosine to 0 at the end."""
    return LambdaLR(optimizer, WarmupCosine(total_steps, round(warmup_ratio * total_steps)))
