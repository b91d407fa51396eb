"""Stage-1 training augmentation: the tactile image shifted along the pads' columns.

A grasp can hold an object a few millimetres further along the fingers than any training demo did.
`shift_columns` moves both stacked pads of a sample by the same whole number of taxels along the
32 columns (the finger's length), zero-filling what comes in from the edge, so the position of a
contact in the training set stops being a function of the scene: the model must read it from the
visible patches. Not in the paper (docs/models.md "Choices" has the measured effect); off by
default and in the paper profile.
"""

from __future__ import annotations

import torch

from touchwild.models.config import TACTILE_HW


def shift_columns(tactile: torch.Tensor, max_shift: int, generator: torch.Generator) -> torch.Tensor:
    """(B, 1, 24, 32) -> (B, 1, 24, 32), sample i moved by s_i ~ U{-max_shift..max_shift} columns
    (to higher columns for s_i > 0), zeros where nothing is left. The draw is `generator`'s alone."""
    if max_shift == 0:
        return tactile
    batch, columns = len(tactile), TACTILE_HW[1]
    shifts = torch.randint(-max_shift, max_shift + 1, (batch,), generator=generator)  # (B,)
    source = torch.arange(columns)[None, :] - shifts[:, None]  # (B, 32) column each one reads
    inside = ((source >= 0) & (source < columns)).to(tactile.device)  # (B, 32)
    index = source.clamp(0, columns - 1).to(tactile.device)[:, None, None, :].expand_as(tactile)
    return torch.gather(tactile, 3, index) * inside[:, None, None, :]  # (B, 1, 24, 32)
