"""What every vision tower is (`Tower`), and the input step they share (`TowerInput`).

A tower maps images (N, 3, H, W), uint8 or float in [0, 1], to a summary token (N, W) and spatial
tokens (N, L, W); the encoder reads the summary (the `cls` fusion, the policies' rows) and, with
`fusion: tokens`, the spatial tokens too. `models.towers.build_tower` builds one by
`VisionConfig.kind`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import torch
import torch.nn.functional as F
from torch import nn


class Tower(Protocol):
    width: int  # W
    image_size_px: int  # the side it resizes its input to

    def __call__(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """images (N, 3, H, W) -> (summary (N, W), spatial tokens (N, L, W))."""

    def pretrained_parameters(self) -> list[nn.Parameter]:
        """The parameters that start from weights (a CLIP checkpoint's); the rest start at random."""

    def attention_map(self, images: torch.Tensor) -> torch.Tensor | None:
        """The summary's attention on each spatial token (N, heads, L), or None if it has none."""


def as_unit_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 (scaled as `formats.observation.image_obs` scales it, to the bit: x * (1/255), not x / 255)
    or float images as float in [0, 1]."""
    return images.float().mul_(1 / 255) if images.dtype == torch.uint8 else images.float()


class TowerInput(nn.Module):
    """(N, 3, H, W) uint8 or [0, 1] float -> (N, 3, S, S) float, resized (bilinear, antialiased)
    where H, W differ from S, then normalised by a per-channel mean and std."""

    def __init__(self, size_px: int, mean: Sequence[float], std: Sequence[float]):
        super().__init__()
        self.size_px = size_px
        self.register_buffer("mean", torch.tensor(mean).reshape(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).reshape(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        images = as_unit_float(images)
        if images.shape[-2:] != (self.size_px, self.size_px):
            images = F.interpolate(
                images, size=(self.size_px,) * 2, mode="bilinear", antialias=True, align_corners=False
            )  # (N, 3, S, S)
        return (images - self.mean) / self.std
