"""Stage 1: the visuo-tactile masked autoencoder (encoder + mask token + reconstruction decoder).

Loss: MSE between the full (unmasked) tactile image T and D(E(I, masked T)), over all pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from touchwild.models.config import TACTILE_HW, MAEConfig
from touchwild.models.encoder import VisuoTactileEncoder
from touchwild.models.masking import apply_mask_token
from touchwild.models.tactile import TACTILE_SHAPE, as_tactile_image


class TactileDecoder(nn.Module):
    """z_fusion (B, 2d) -> reconstructed tactile image (B, 1, 24, 32) in (0, 1).

    Linear(2d, hidden), ReLU, Dropout, Linear(hidden, 768), sigmoid.
    """

    def __init__(self, in_dim: int, hidden: int, dropout: float):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(in_dim, hidden),
            nn.ReLU(),
            nn.Dropout(dropout),
            nn.Linear(hidden, TACTILE_HW[0] * TACTILE_HW[1]),
        )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.mlp(features)).reshape(-1, *TACTILE_SHAPE)  # (B, 1, 24, 32)


@dataclass
class MAEOutput:
    reconstruction: torch.Tensor  # (B, 1, 24, 32) float32 in (0, 1)
    loss: torch.Tensor  # () float32 MSE against the full tactile image
    features: torch.Tensor  # (B, 2d) the encoder's z_fusion


class MAE(nn.Module):
    """Encoder + learnable mask-token patch (3, 4, 4) + decoder, built from an `MAEConfig`."""

    def __init__(self, config: MAEConfig):
        super().__init__()
        self.config = config
        patch = config.encoder.tactile_patch_px
        self.encoder = VisuoTactileEncoder(config.encoder)
        self.mask_token = nn.Parameter(torch.zeros(3, patch, patch))  # (3, p, p) in colormapped RGB space
        nn.init.normal_(self.mask_token, std=0.02)
        d = config.encoder.embed_dim
        self.decoder = TactileDecoder(2 * d, config.decoder_hidden, config.decoder_dropout)

    def forward(
        self,
        image: torch.Tensor,
        tactile: torch.Tensor,
        mask: torch.Tensor | None,
        encoder: VisuoTactileEncoder | None = None,
    ) -> MAEOutput:
        """image (B, 3, H, W); tactile (B, 1, 24, 32) in [0, 1]; mask (B, 48) bool, True = masked, or
        None to show all. `encoder` replaces this model's own (e.g. the EMA copy, for evaluation)."""
        encoder = encoder if encoder is not None else self.encoder
        target = as_tactile_image(tactile)  # (B, 1, 24, 32)
        tactile_rgb = encoder.colorize(target)  # (B, 3, 24, 32)
        if mask is not None:
            tactile_rgb = apply_mask_token(tactile_rgb, mask, self.mask_token)  # (B, 3, 24, 32)
        features = encoder.encode(image, tactile_rgb).features  # (B, 2d)
        reconstruction = self.decoder(features).float()  # (B, 1, 24, 32)
        return MAEOutput(reconstruction, F.mse_loss(reconstruction, target), features)
