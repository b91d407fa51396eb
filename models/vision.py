"""The `vit` vision tower: an open_clip VisionTransformer giving its CLS and patch tokens.

The paper's tower is `open_clip.create_model("ViT-B-16", pretrained="openai").visual` (or a local
weights file as `pretrained`); CPU profiles and tests build a small `VisionTransformer` of the
same class with random weights. Tokens are taken after `ln_post` and before CLIP's projection to
the joint text-image space (dropped here): the CLS token is `width`-dimensional (768 for B/16).
It implements `models.tower.Tower`; CLIP's mean/std normalisation is its own.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from open_clip import create_model
from open_clip.constants import OPENAI_DATASET_MEAN, OPENAI_DATASET_STD
from open_clip.transformer import ResidualAttentionBlock, VisionTransformer
from torch import nn

from touchwild.models.config import VisionConfig
from touchwild.models.tower import TowerInput


def build_visual(config: VisionConfig) -> VisionTransformer:
    """The open_clip VisionTransformer of `config`, returning (pooled CLS, patch tokens), no projection.

    With `model_name`, open_clip builds the whole CLIP model (loading `pretrained` weights: a tag
    downloads them, a path reads a local file) and its text tower is dropped.
    """
    if config.dims is None:
        clip = create_model(
            config.model_name,
            pretrained=config.pretrained,
            force_quick_gelu=config.quick_gelu,
            force_image_size=config.image_size_px,
        )
        visual = clip.visual
    else:
        dims = config.dims
        visual = VisionTransformer(
            image_size=config.image_size_px,
            patch_size=dims.patch_size_px,
            width=dims.width,
            layers=dims.layers,
            heads=dims.heads,
            mlp_ratio=dims.mlp_ratio,
            output_dim=dims.width,
        )
    if not isinstance(visual, VisionTransformer):
        raise ValueError(
            f"open_clip model {config.model_name!r} has a {type(visual).__name__} vision tower; "
            "the encoder needs an open_clip VisionTransformer (a ViT-* model)"
        )
    visual.proj = None
    visual.output_tokens = True
    return visual


class VisionTower(nn.Module):
    """Images -> (CLS (B, W), patch tokens (B, N, W)), N = (image_size / patch_size)^2.

    Takes (B, 3, H, W) uint8 or float in [0, 1]; resizes (bilinear, antialiased) to the tower's
    size when H, W differ, then applies CLIP's mean/std normalisation (`input`).
    """

    def __init__(self, config: VisionConfig):
        super().__init__()
        self.visual = build_visual(config)
        self.image_size_px = config.image_size_px
        self.width = self.visual.transformer.width
        self.from_weights = config.pretrained is not None
        self.input = TowerInput(config.image_size_px, OPENAI_DATASET_MEAN, OPENAI_DATASET_STD)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        cls, tokens = self.visual(self.input(images))  # (B, W), (B, N, W)
        return cls, tokens

    def pretrained_parameters(self) -> list[nn.Parameter]:
        """The whole ViT where it was built from CLIP weights (`pretrained`), else none."""
        return list(self.visual.parameters()) if self.from_weights else []

    @torch.no_grad()
    def attention_map(self, images: torch.Tensor) -> torch.Tensor:
        """Attention of the CLS token on each patch in the last block: (B, heads, N).

        The last block's input is caught by a forward pre-hook, then its query/key projections are
        re-run on it (`ln_1`, then softmax(q k^T / sqrt(d_head)) over all 1 + N keys, as the block
        computes it); the CLS row without the CLS column is returned, so each head's row sums to
        1 minus the CLS token's attention on itself. Reshape to (B, heads, gh, gw) for a heatmap.
        """
        block = self.visual.transformer.resblocks[-1]
        if not isinstance(block, ResidualAttentionBlock) or block.attn.in_proj_weight is None:
            raise TypeError(
                f"attention_map reads a default open_clip block; this tower has {type(block).__name__}"
            )
        caught: list[torch.Tensor] = []
        hook = block.register_forward_pre_hook(lambda _, args: caught.append(args[0]))
        try:
            self(images)
        finally:
            hook.remove()
        x = block.ln_1(caught[0])  # (B, 1+N, W)
        attn = block.attn
        w_q, w_k, _ = attn.in_proj_weight.chunk(3)
        b_q, b_k, _ = attn.in_proj_bias.chunk(3)
        b, length, _ = x.shape
        heads, head_dim = attn.num_heads, attn.head_dim
        q = F.linear(x[:, :1], w_q, b_q).reshape(b, 1, heads, head_dim).transpose(1, 2)  # (B, h, 1, dh)
        k = F.linear(x, w_k, b_k).reshape(b, length, heads, head_dim).transpose(1, 2)  # (B, h, 1+N, dh)
        logits = attn.ln_q(q) @ attn.ln_k(k).transpose(-1, -2) * attn.scale  # (B, h, 1, 1+N)
        weights = logits.softmax(dim=-1)  # (B, h, 1, 1+N)
        return weights[:, :, 0, 1:]  # (B, h, N)
