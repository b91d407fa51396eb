"""Per-sample tactile masking: statistics of the ratios, determinism, the token in pixel space."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from touchwild.models.masking import apply_mask_token, patchify, random_masking, unpatchify


def _counts(batches: int, batch_size: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    masks = torch.stack([random_masking(batch_size, generator) for _ in range(batches)])  # (batches, B, 48)
    return masks.sum(dim=-1)  # (batches, B)


def test_share_shown_in_full_is_five_percent():
    counts = _counts(200, 100).flatten()  # 20 000 samples
    unmasked = (counts == 0).float().mean().item()
    assert abs(unmasked - 0.05) < 0.0075  # about 5 standard errors


def test_masked_fractions_are_uniform_over_60_to_80_percent():
    counts = _counts(200, 100).flatten()
    masked = counts[counts > 0]
    assert masked.min() == 29 and masked.max() == 38  # round(0.6 * 48) .. round(0.8 * 48)
    # r ~ U(0.6, 0.8), n = round(48 r): P(n) = |[n - 0.5, n + 0.5] & [28.8, 38.4]| / 9.6
    edges = np.clip(np.arange(29, 39)[:, None] + np.array([-0.5, 0.5]), 28.8, 38.4)  # (10, 2)
    expected = (edges[:, 1] - edges[:, 0]) / 9.6
    observed = np.bincount(masked.numpy() - 29, minlength=10) / len(masked)
    np.testing.assert_allclose(observed, expected, atol=0.012)


def test_samples_of_one_batch_get_their_own_ratios():
    counts = _counts(1, 64)[0]
    assert len(set(counts[counts > 0].tolist())) >= 6


def test_each_masked_sample_masks_the_drawn_number_of_patches_at_random_places():
    masks = random_masking(2000, torch.Generator().manual_seed(1))
    per_patch = masks[masks.sum(1) > 0].float().mean(0)  # (48,)
    assert per_patch.min() > 0.6 and per_patch.max() < 0.8  # no patch favoured


def test_same_generator_state_same_mask():
    first = random_masking(32, torch.Generator().manual_seed(7))
    again = random_masking(32, torch.Generator().manual_seed(7))
    other = random_masking(32, torch.Generator().manual_seed(8))
    assert first.dtype == torch.bool and first.shape == (32, 48)
    assert torch.equal(first, again) and not torch.equal(first, other)


def test_patches_are_4x4_row_by_row_and_unpatchify_inverts():
    images = torch.rand(2, 3, 24, 32)
    patches = patchify(images, 4)  # (2, 48, 48)
    assert patches.shape == (2, 48, 48)
    k = 13  # grid row 1, column 5
    assert torch.equal(patches[1, k].reshape(3, 4, 4), images[1, :, 4:8, 20:24])
    assert torch.equal(unpatchify(patches, 4, 24, 32), images)


def test_masked_patches_become_the_token_others_stay():
    images = torch.rand(4, 3, 24, 32)
    mask = random_masking(4, torch.Generator().manual_seed(3), unmasked_share=0.0)
    token = torch.randn(3, 4, 4)
    masked = patchify(apply_mask_token(images, mask, token), 4)  # (4, 48, 48)
    original = patchify(images, 4)
    assert torch.equal(masked[mask], token.reshape(1, -1).expand(int(mask.sum()), -1))
    assert torch.equal(masked[~mask], original[~mask])


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_unmasked_share_extremes(share):
    counts = random_masking(256, torch.Generator().manual_seed(0), unmasked_share=share).sum(1)
    assert bool((counts == 0).all()) == (share == 1.0)
    assert bool((counts > 0).all()) == (share == 0.0)


def test_hidden_share_masks_every_patch_of_its_samples_apart_from_those_shown_in_full():
    generator = torch.Generator().manual_seed(4)
    counts = torch.cat([random_masking(100, generator, hidden_share=0.1).sum(1) for _ in range(200)])
    hidden, shown = (counts == 48).float().mean().item(), (counts == 0).float().mean().item()
    assert abs(hidden - 0.10) < 0.011 and abs(shown - 0.05) < 0.0075  # about 5 standard errors
    partial = counts[(counts > 0) & (counts < 48)]
    assert partial.min() == 29 and partial.max() == 38  # the others keep the paper's 60-80 %


def test_by_default_every_sample_shows_some_patches():
    assert not (random_masking(4096, torch.Generator().manual_seed(5)).sum(1) == 48).any()


def test_shares_that_overlap_are_refused():
    with pytest.raises(ValueError, match="exceed 1"):
        random_masking(4, torch.Generator().manual_seed(0), unmasked_share=0.5, hidden_share=0.6)
