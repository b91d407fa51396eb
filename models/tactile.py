"""The tactile side of the encoder: fixed colormap, 3-layer CNN, per-patch tokens.

The colormap is `formats.preprocess`'s viridis table (the one shared with the dataset stage and a
policy's live observations), held as a non-persistent buffer: checkpoints never carry it.
"""

from __future__ import annotations

import torch
from torch import nn

from touchwild.formats.preprocess import COLORMAP_LUT
from touchwild.models.config import TACTILE_HW
from touchwild.models.masking import patchify

TACTILE_SHAPE = (1, *TACTILE_HW)
FEATURE_CELLS = (TACTILE_HW[0] // 8) * (TACTILE_HW[1] // 8)  # the 3x4 map after three stride-2 convolutions


def as_tactile_image(tactile: torch.Tensor) -> torch.Tensor:
    """(B, 768), (B, 24, 32) or (B, 1, 24, 32) values in [0, 1] -> (B, 1, 24, 32) float."""
    if tactile.shape[1:] not in ((TACTILE_HW[0] * TACTILE_HW[1],), TACTILE_HW, TACTILE_SHAPE):
        raise ValueError(
            f"tactile batch of shape {tuple(tactile.shape)}: expected (B, 768), (B, 24, 32) or "
            "(B, 1, 24, 32), the stacked pads (left rows 0-11, right rows 12-23)"
        )
    return tactile.reshape(-1, *TACTILE_SHAPE).float()  # (B, 1, 24, 32)


class Colormap(nn.Module):
    """(B, 1, H, W) values in [0, 1] -> (B, 3, H, W) RGB through the fixed 256-entry table.

    NaN reads as 0 here, so a NaN input shows up in the loss (against the raw target), not as an
    out-of-range index.
    """

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("lut", torch.from_numpy(COLORMAP_LUT.copy()), persistent=False)  # (256, 3)

    def forward(self, tactile: torch.Tensor) -> torch.Tensor:
        index = torch.round(torch.nan_to_num(tactile[:, 0], nan=0.0).clamp(0, 1) * 255).long()  # (B, H, W)
        return self.lut[index].permute(0, 3, 1, 2)  # (B, 3, H, W)


class TactileCNN(nn.Module):
    """Three stride-2 3x3 convolutions (16/32/64 channels, ReLU), the 64x3x4 map flattened, linear to d.

    (B, 3, 24, 32) -> (B, d). The official release pools the map to 64 values, which drops where on
    the pads the contact is; flattening keeps it (docs/models.md "Choices" has the measured gain).
    The release puts BatchNorm after each convolution; the paper does not, and neither does this
    (no batch statistics to average in the EMA or sync in DDP).
    """

    def __init__(self, embed_dim: int):
        super().__init__()
        layers: list[nn.Module] = []
        for c_in, c_out in ((3, 16), (16, 32), (32, 64)):
            layers += [nn.Conv2d(c_in, c_out, kernel_size=3, stride=2, padding=1), nn.ReLU()]
        self.convs = nn.Sequential(*layers)
        self.head = nn.Linear(64 * FEATURE_CELLS, embed_dim)

    def forward(self, tactile_rgb: torch.Tensor) -> torch.Tensor:
        features = self.convs(tactile_rgb)  # (B, 64, 3, 4)
        return self.head(features.flatten(1))  # (B, 768) -> (B, d)


class TactilePatchTokens(nn.Module):
    """Per-patch tactile tokens for `fusion: tokens`: (B, 3, 24, 32) -> (B, 48, d).

    A linear embedding of each (masked) 4x4x3 patch plus a learned position embedding, as a ViT
    embeds its patches. The CNN's last feature map (3x4) is too coarse for one token per patch.
    """

    def __init__(self, embed_dim: int, patch_px: int):
        super().__init__()
        self.patch_px = patch_px
        num_patches = (TACTILE_HW[0] // patch_px) * (TACTILE_HW[1] // patch_px)
        self.embed = nn.Linear(3 * patch_px * patch_px, embed_dim)
        self.position = nn.Parameter(torch.zeros(1, num_patches, embed_dim))  # (1, 48, d)
        nn.init.trunc_normal_(self.position, std=0.02)

    def forward(self, tactile_rgb: torch.Tensor) -> torch.Tensor:
        patches = patchify(tactile_rgb, self.patch_px)  # (B, 48, 48)
        return self.embed(patches) + self.position  # (B, 48, d)
