"""Per-dimension range normalisation to [-1, 1] (diffusion_policy's "limits" mode), fitted on the
training set and kept in the policy's state dict, so every checkpoint carries its own statistics.

A dimension whose training range is narrower than `min_range` (e.g. a width that never changed)
is not stretched: an input's is only centred (scale 1), so a value off the constant is not
amplified; an output's is pinned (scale `min_range / 2`), so a model's residual noise in it comes
back within `min_range / 2` of the constant, not as that many metres.
"""

from __future__ import annotations

import torch
from torch import nn


class RangeNormalizer(nn.Module):
    """x -> (x - offset) / scale per last-axis dimension; buffers `offset` (D,) and `scale` (D,)."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("offset", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @torch.no_grad()
    def fit(self, values: torch.Tensor, min_range: float = 1e-4, output: bool = False) -> RangeNormalizer:
        """Set the statistics from `values` (..., D): its min and max per dimension map to -1 and 1;
        `output` pins a constant dimension (the module docstring)."""
        flat = values.reshape(-1, values.shape[-1]).to(self.offset)  # (N, D)
        if not len(flat) or not torch.isfinite(flat).all():
            raise ValueError(f"cannot fit a normaliser on {len(flat)} rows with non-finite or no values")
        low, high = flat.min(dim=0).values, flat.max(dim=0).values
        half = (high - low) / 2
        self.offset.copy_((high + low) / 2)
        constant = torch.full_like(half, min_range / 2 if output else 1.0)
        self.scale.copy_(torch.where(half > min_range / 2, half, constant))
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.offset) / self.scale

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.scale + self.offset
