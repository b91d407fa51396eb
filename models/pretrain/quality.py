"""Stage-1 quality on held-out batches: the MAE's reconstruction error beside two baselines.

Every sample gets a mask drawn from the model's ratio range with none shown in full (the training
draw's 5 % of unmasked samples would flatter the model), from `seed` alone, so every model and
baseline is scored on the same masks. Errors are MSE over all 24x32 taxels, averaged per sample.

- `mse`: the model's whole reconstruction, from the image and the masked tactile image;
- `mse_fill`: the visible patches as they are, the masked ones from the model (how well it fills
  in what it did not see: the same composition as `mse_visible_kept`, with the model for the mean);
- `mse_vision_only`: the model with every tactile patch masked (the image alone predicts touch);
- `mse_mean`: the per-taxel mean of the training set, whatever the input;
- `mse_visible_kept`: the visible patches as they are, the masked ones filled with that mean.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from torch import nn

from touchwild.formats.pads import TACTILE_SHAPE
from touchwild.models.batches import Batch
from touchwild.models.mae import MAE
from touchwild.models.masking import random_masking, unpatchify


def taxel_mean(tactile: np.ndarray) -> torch.Tensor:
    """(1, 24, 32) per-taxel mean of `tactile` (N, 1, 24, 32), e.g. `PairSamples(...).tactile`:
    the tactile column alone, no image decoded."""
    if len(tactile) == 0:
        raise ValueError("no training samples to average; the training split is empty")
    return torch.from_numpy(np.asarray(tactile, dtype=np.float64).mean(axis=0)).float()  # (1, 24, 32)


def pixel_mask(mask: torch.Tensor, patch_px: int) -> torch.Tensor:
    """(B, L) patch mask -> (B, 1, 24, 32) bool, True on the taxels of masked patches."""
    patches = mask[..., None].expand(-1, -1, patch_px * patch_px).float()  # (B, L, p*p)
    return unpatchify(patches, patch_px, *TACTILE_SHAPE).bool()  # (B, 1, 24, 32)


def _per_sample_mse(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return ((prediction.float() - target.float()) ** 2).flatten(1).mean(dim=1)  # (B,)


@torch.no_grad()
def reconstruction_quality(
    mae: MAE, batches: Iterable[Batch], mean: torch.Tensor, seed: int, encoder: nn.Module | None = None
) -> dict[str, float]:
    """The four errors of the module docstring over `batches`, and the sample count `n`.

    `mean` (1, 24, 32) is `taxel_mean` of the training split; `encoder` (e.g. the EMA one)
    replaces the model's own."""
    device = next(mae.parameters()).device
    was_training = mae.training
    mae.eval()
    config, generator = mae.config, torch.Generator().manual_seed(seed)
    patch = config.encoder.tactile_patch_px
    sums = dict.fromkeys(("mse", "mse_fill", "mse_vision_only", "mse_mean", "mse_visible_kept"), 0.0)
    count = 0
    for batch in batches:
        image, tactile = (
            batch["image"].to(device),
            batch["tactile"].to(device),
        )  # (B, 3, H, W), (B, 1, 24, 32)
        mask = random_masking(
            len(image),
            generator,
            config.encoder.num_tactile_patches,
            config.mask_ratio_range,
            unmasked_share=0.0,
        ).to(device)  # (B, L)
        every = torch.ones_like(mask)  # (B, L) all masked
        fill = mean.to(device).expand_as(tactile)  # (B, 1, 24, 32)
        hidden = pixel_mask(mask, patch)  # (B, 1, 24, 32)
        kept = torch.where(hidden, fill, tactile)  # (B, 1, 24, 32)
        reconstruction = mae(image, tactile, mask, encoder=encoder).reconstruction  # (B, 1, 24, 32)
        errors = {
            "mse": _per_sample_mse(reconstruction, tactile),
            "mse_fill": _per_sample_mse(torch.where(hidden, reconstruction, tactile), tactile),
            "mse_vision_only": _per_sample_mse(
                mae(image, tactile, every, encoder=encoder).reconstruction, tactile
            ),
            "mse_mean": _per_sample_mse(fill, tactile),
            "mse_visible_kept": _per_sample_mse(kept, tactile),
        }
        for name, values in errors.items():
            sums[name] += float(values.sum())
        count += len(image)
    mae.train(was_training)
    if count == 0:
        raise ValueError("no test samples: the test split is empty; record more demos or raise test_fraction")
    return {**{name: total / count for name, total in sums.items()}, "n": count}
