"""Cross-modal fusion: two rounds of multi-head cross-attention, each with a LayerNorm.

    tac'' = LN(tac + MHA(Q=tac, K=img, V=img))
    img'' = LN(img + MHA(Q=img, K=tac'', V=tac''))

The paper writes MHAttn -> LayerNorm; the residual is the official release's. Without it, in the
`cls` form, tac'' would be a function of the image alone and the fused feature would not see
touch. In the `cls` form each side is one token: with one key the softmax weight is 1, so the
first round is an affine map of the image's CLS vector (W_o W_v z_img + b) added to tac.
"""

from __future__ import annotations

import torch
from torch import nn


class CrossModalFusion(nn.Module):
    """(tactile (B, Lt, d), image (B, Li, d)) -> (updated tactile (B, Lt, d), updated image (B, Li, d))."""

    def __init__(self, embed_dim: int, heads: int, dropout: float):
        super().__init__()
        self.tactile_to_image = nn.MultiheadAttention(embed_dim, heads, dropout=dropout, batch_first=True)
        self.image_to_tactile = nn.MultiheadAttention(embed_dim, heads, dropout=dropout, batch_first=True)
        self.tactile_norm = nn.LayerNorm(embed_dim)
        self.image_norm = nn.LayerNorm(embed_dim)

    def forward(self, tactile: torch.Tensor, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        attended, _ = self.tactile_to_image(tactile, image, image, need_weights=False)  # (B, Lt, d)
        tactile = self.tactile_norm(tactile + attended)  # (B, Lt, d)
        attended, _ = self.image_to_tactile(image, tactile, tactile, need_weights=False)  # (B, Li, d)
        return tactile, self.image_norm(image + attended)  # (B, Lt, d), (B, Li, d)
