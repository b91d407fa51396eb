"""Tactile patches and the per-sample random masking of stage 1 (paper section 4.1).

The colormapped tactile image (B, 3, 24, 32) is cut into 4x4 patches: a 6x8 grid of 48 patches,
numbered row by row. `random_masking` draws a masking ratio for each sample on its own from
U(low, high), shows a sample in full with probability `unmasked_share` (the paper: 60-80 % of
the patches in 95 % of the samples; the official release draws one ratio per batch), and masks
every patch with probability `hidden_share` (not in the paper, whose masking always leaves some
patches visible: 0 by default; docs/models.md "Choices"). Which patches are masked comes from
sorting uniform noise, as facebookresearch/mae does.
`apply_mask_token` then puts the learnable token patch in place of each masked patch, in pixel
space, before the tactile CNN sees the image.
"""

from __future__ import annotations

import torch


def patchify(images: torch.Tensor, patch_px: int) -> torch.Tensor:
    """(B, C, H, W) -> (B, H/p * W/p, C*p*p), patches row by row, each flattened as (C, p, p)."""
    b, c, h, w = images.shape
    grid = images.reshape(b, c, h // patch_px, patch_px, w // patch_px, patch_px)  # (B, C, gh, p, gw, p)
    grid = grid.permute(0, 2, 4, 1, 3, 5)  # (B, gh, gw, C, p, p)
    return grid.reshape(b, (h // patch_px) * (w // patch_px), c * patch_px * patch_px)  # (B, L, C*p*p)


def unpatchify(patches: torch.Tensor, patch_px: int, height: int, width: int) -> torch.Tensor:
    """Inverse of `patchify`: (B, L, C*p*p) -> (B, C, H, W)."""
    b, _, size = patches.shape
    c, gh, gw = size // (patch_px * patch_px), height // patch_px, width // patch_px
    grid = patches.reshape(b, gh, gw, c, patch_px, patch_px)  # (B, gh, gw, C, p, p)
    return grid.permute(0, 3, 1, 4, 2, 5).reshape(b, c, height, width)  # (B, C, H, W)


def random_masking(
    batch_size: int,
    generator: torch.Generator,
    num_patches: int = 48,
    ratio_range: tuple[float, float] = (0.6, 0.8),
    unmasked_share: float = 0.05,
    hidden_share: float = 0.0,
) -> torch.Tensor:
    """Which patches to mask, drawn per sample: (B, L) bool, True = masked, on `generator`'s device.

    Sample i masks round(r_i * L) patches, r_i ~ U(ratio_range); none with probability
    `unmasked_share`, all with probability `hidden_share` (one uniform draw decides both, so the
    two never overlap). The same generator state always gives the same mask.
    """
    if unmasked_share + hidden_share > 1.0:
        raise ValueError(f"unmasked_share {unmasked_share} + hidden_share {hidden_share} exceed 1")
    low, high = ratio_range
    device = generator.device
    ratio = low + (high - low) * torch.rand(batch_size, generator=generator, device=device)  # (B,)
    draw = torch.rand(batch_size, generator=generator, device=device)  # (B,)
    n_masked = torch.round(ratio * num_patches).long()  # (B,)
    n_masked = torch.where(draw < unmasked_share, 0, n_masked)  # (B,)
    n_masked = torch.where(draw >= 1.0 - hidden_share, num_patches, n_masked)  # (B,)
    noise = torch.rand(batch_size, num_patches, generator=generator, device=device)  # (B, L)
    rank = noise.argsort(dim=1).argsort(dim=1)  # (B, L) place of each patch in its sample's noise order
    return rank < n_masked[:, None]  # (B, L)


def apply_mask_token(images: torch.Tensor, mask: torch.Tensor, token: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) images with each masked patch replaced by `token` (C, p, p): (B, C, H, W)."""
    _, _, height, width = images.shape
    patch_px = token.shape[-1]
    patches = patchify(images, patch_px)  # (B, L, C*p*p)
    token = token.reshape(1, 1, -1).to(patches.dtype)  # (1, 1, C*p*p)
    patches = torch.where(mask[..., None], token, patches)  # (B, L, C*p*p)
    return unpatchify(patches, patch_px, height, width)  # (B, C, H, W)
