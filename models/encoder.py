"""The visuo-tactile encoder E_phi: (image, tactile) -> z_fusion (B, 2d). Stage 2 reuses it whole.

- `fusion: cls` (the paper): the tactile CNN's embedding (one token) attends to the ViT's CLS
  token, then the CLS token to the updated tactile one; features = [tac''; img''].
- `fusion: tokens` (this project's variant): the tactile sequence is the CNN embedding followed
  by the 48 patch tokens of `TactilePatchTokens`, the image sequence the CLS token followed by
  the ViT's patch tokens; each attends to the other as above, and each side is read out at its
  first token, as a ViT reads its CLS: features = [tac''[0]; img''[0]]. Keeping the CNN and CLS
  tokens first makes the `cls` form's inputs a part of this one's. (A mean over each sequence
  instead diluted the CNN token 49-fold; docs/models.md "Choices" has the measured difference.)

"CLS" and "patch tokens" are the tower's summary and spatial tokens: for `vision.kind: cnn` its
keypoint summary and feature-map cells (`models.cnn_tower`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from touchwild.models.config import EncoderConfig
from touchwild.models.fusion import CrossModalFusion
from touchwild.models.tactile import Colormap, TactileCNN, TactilePatchTokens, as_tactile_image
from touchwild.models.towers import build_tower


@dataclass
class EncoderOutput:
    """What the encoder returns (d = `config.embed_dim`)."""

    features: torch.Tensor  # (B, 2d) z_fusion = [tactile part; image part]
    tactile: torch.Tensor  # (B, d) z_tac, the tactile CNN's embedding before fusion
    image: torch.Tensor  # (B, d) z_img, the ViT's CLS token (projected to d) before fusion


class VisuoTactileEncoder(nn.Module):
    """Tactile CNN + vision tower (`vision.kind`) + cross-attention fusion, built from an `EncoderConfig`.

    `forward(image, tactile)`: image (B, 3, H, W) uint8 or float in [0, 1]; tactile (B, 1, 24, 32)
    (or (B, 768), (B, 24, 32)) in [0, 1]. `encode(image, tactile_rgb)` takes the colormapped (and
    possibly masked) tactile image (B, 3, 24, 32) instead; the MAE masks between the two steps.
    """

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.config = config
        d = config.embed_dim
        self.colormap = Colormap()
        self.tactile_cnn = TactileCNN(d)
        tokens = config.fusion == "tokens"
        self.tactile_tokens = TactilePatchTokens(d, config.tactile_patch_px) if tokens else None
        self.vision = build_tower(config.vision)
        self.vision_proj = nn.Identity() if self.vision.width == d else nn.Linear(self.vision.width, d)
        self.fusion = CrossModalFusion(d, config.heads, config.dropout)

    def colorize(self, tactile: torch.Tensor) -> torch.Tensor:
        """(B, 1, 24, 32) in [0, 1] -> (B, 3, 24, 32) through the fixed colormap."""
        return self.colormap(as_tactile_image(tactile))

    def encode(self, image: torch.Tensor, tactile_rgb: torch.Tensor) -> EncoderOutput:
        z_tac = self.tactile_cnn(tactile_rgb)  # (B, d)
        cls, patches = self.vision(image)  # (B, W), (B, N, W)
        z_img = self.vision_proj(cls)  # (B, d)
        if self.tactile_tokens is None:
            tac, img = self.fusion(z_tac[:, None], z_img[:, None])  # (B, 1, d), (B, 1, d)
        else:
            tac = torch.cat([z_tac[:, None], self.tactile_tokens(tactile_rgb)], dim=1)  # (B, 1+48, d)
            img = torch.cat([z_img[:, None], self.vision_proj(patches)], dim=1)  # (B, 1+N, d)
            tac, img = self.fusion(tac, img)  # (B, 1+48, d), (B, 1+N, d)
        features = torch.cat([tac[:, 0], img[:, 0]], dim=1)  # (B, 2d): the CNN and CLS tokens, fused
        return EncoderOutput(features, z_tac, z_img)

    def forward(self, image: torch.Tensor, tactile: torch.Tensor) -> EncoderOutput:
        return self.encode(image, self.colorize(tactile))
