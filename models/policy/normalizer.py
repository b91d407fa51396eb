"""Range normalisation to [-1, 1] (diffusion_policy's "limits" mode), fitted on the training set and
kept in the policy's state dict, so every checkpoint carries its own statistics.

The statistics have a `shape`: (D,) is one range per last-axis dimension; (Ta, D) one per step of
an action chunk as well (`PolicyConfig.action_norm: per_step`), so the near steps, which move a
few millimetres, are not scaled by the far steps' decimetres.

A dimension whose training range is narrower than `min_range` (e.g. a width that never changed)
is not stretched: an input's is only centred (scale 1), so a value off the constant is not
amplified; an output's is pinned (scale `min_range / 2`), so a model's residual noise in it comes
back within `min_range / 2` of the constant, not as that many metres. `clamp` saturates a
normalised input at its training range: a value the training set never reached (a count past its
largest, a grasp slipped a millimetre on an axis that held to 0.1 mm) reads as the nearest one seen,
not as 10 or 17 times the range.
"""

from __future__ import annotations

import torch
from torch import nn


class RangeNormalizer(nn.Module):
    """x -> (x - offset) / scale over the last `len(shape)` axes; buffers `offset` and `scale` (shape)."""

    def __init__(self, shape: int | tuple[int, ...], clamp: bool = False):
        super().__init__()
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.clamp = clamp
        self.register_buffer("offset", torch.zeros(shape))
        self.register_buffer("scale", torch.ones(shape))

    @torch.no_grad()
    def fit(self, values: torch.Tensor, min_range: float = 1e-4, output: bool = False) -> RangeNormalizer:
        """Set the statistics from `values` (..., *shape): its min and max per entry of `shape` map to
        -1 and 1; `output` pins a constant dimension (the module docstring)."""
        shape = self.offset.shape
        if values.shape[-len(shape) :] != shape:
            raise ValueError(
                f"cannot fit a normaliser of shape {tuple(shape)} on values of {tuple(values.shape)}"
            )
        flat = values.reshape(-1, *shape).to(self.offset)  # (N, *shape)
        if not len(flat) or not torch.isfinite(flat).all():
            raise ValueError(f"cannot fit a normaliser on {len(flat)} rows with non-finite or no values")
        low, high = flat.min(dim=0).values, flat.max(dim=0).values
        half = (high - low) / 2
        self.offset.copy_((high + low) / 2)
        constant = torch.full_like(half, min_range / 2 if output else 1.0)
        self.scale.copy_(torch.where(half > min_range / 2, half, constant))
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = (x - self.offset) / self.scale
        return y.clamp(-1.0, 1.0) if self.clamp else y

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.scale + self.offset
