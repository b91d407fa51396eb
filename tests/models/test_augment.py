"""The stage-1 tactile shift: whole columns, both pads alike, zeros from the edge, seeded."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from touchwild.models.augment import shift_columns
from touchwild.models.config import TrainConfig


def _shifted_by(original: np.ndarray, moved: np.ndarray) -> int | None:
    """The one shift s (moved[..., c] = original[..., c - s], zeros elsewhere) that explains `moved`."""
    for s in range(-31, 32):
        expected = np.zeros_like(original)
        if s >= 0:
            expected[..., s:] = original[..., : 32 - s]
        else:
            expected[..., :s] = original[..., -s:]
        if np.array_equal(expected, moved):
            return s
    return None


def test_each_sample_moves_along_the_columns_by_one_shift_for_both_pads():
    tactile = torch.rand(64, 1, 24, 32) + 0.1  # (64, 1, 24, 32) no zeros to hide a shift
    moved = shift_columns(tactile, 5, torch.Generator().manual_seed(0))
    shifts = [_shifted_by(t.numpy(), m.numpy()) for t, m in zip(tactile, moved)]
    assert None not in shifts and set(shifts) == set(range(-5, 6))  # 64 draws cover all 11


def test_the_draw_is_the_generator_s_and_zero_is_the_identity():
    tactile = torch.rand(16, 1, 24, 32)
    first = shift_columns(tactile, 3, torch.Generator().manual_seed(1))
    assert torch.equal(first, shift_columns(tactile, 3, torch.Generator().manual_seed(1)))
    assert not torch.equal(first, shift_columns(tactile, 3, torch.Generator().manual_seed(2)))
    assert shift_columns(tactile, 0, torch.Generator().manual_seed(1)) is tactile


@pytest.mark.parametrize("shift", [-1, 32])
def test_a_shift_off_the_pad_is_refused(shift):
    with pytest.raises(ValueError, match="tactile_shift_taxels"):
        TrainConfig(tactile_shift_taxels=shift)
