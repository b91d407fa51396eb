"""diffusion_policy's conditional 1-D convolutional U-Net noise predictor, FiLM-conditioned.

    eps = unet(noisy actions (B, Ta, A), diffusion step k (B,), observation condition (B, C))

The condition is the step embedding (sinusoidal, then an MLP) concatenated with the observation
features; every residual block maps it to a per-channel scale and bias (FiLM) applied after its
first convolution. Each level but the last halves the time axis, so Ta must be divisible by
2 ** (levels - 1).
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

from touchwild.models.policy.config import UNetConfig


class SinusoidalStepEmbedding(nn.Module):
    """(B,) diffusion steps -> (B, dim) sin/cos features at geometric frequencies."""

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(
            torch.arange(half, device=steps.device) * (-math.log(10000) / (half - 1))
        )  # (half,)
        angles = steps.float()[:, None] * freqs[None]  # (B, half)
        return torch.cat([angles.sin(), angles.cos()], dim=-1)  # (B, dim)


def conv_block(c_in: int, c_out: int, kernel: int, groups: int) -> nn.Sequential:
    """Conv1d -> GroupNorm -> Mish, length kept."""
    return nn.Sequential(
        nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish()
    )


class FiLMResidualBlock(nn.Module):
    """(B, c_in, T), (B, C) -> (B, c_out, T): two conv blocks, the condition's scale and bias between."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int):
        super().__init__()
        self.first = conv_block(c_in, c_out, kernel, groups)
        self.second = conv_block(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond)[:, :, None].chunk(2, dim=1)  # (B, c_out, 1) each
        out = self.first(x) * scale + bias  # (B, c_out, T)
        return self.second(out) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """(noisy actions (B, Ta, A), steps (B,), condition (B, C)) -> predicted noise (B, Ta, A)."""

    def __init__(self, action_dim: int, cond_dim: int, config: UNetConfig):
        super().__init__()
        k, g, e = config.kernel_size, config.groups, config.step_embed_dim
        self.step_embedding = nn.Sequential(
            SinusoidalStepEmbedding(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e)
        )
        cond = e + cond_dim
        dims = (action_dim, *config.down_dims)
        pairs = list(itertools.pairwise(dims))
        self.down = nn.ModuleList(
            nn.ModuleList(
                [
                    FiLMResidualBlock(c_in, c_out, cond, k, g),
                    FiLMResidualBlock(c_out, c_out, cond, k, g),
                    nn.Conv1d(c_out, c_out, 3, stride=2, padding=1) if i < len(pairs) - 1 else nn.Identity(),
                ]
            )
            for i, (c_in, c_out) in enumerate(pairs)
        )
        mid = dims[-1]
        self.mid = nn.ModuleList([FiLMResidualBlock(mid, mid, cond, k, g) for _ in range(2)])
        ups = list(reversed(pairs[1:]))
        self.up = nn.ModuleList(
            nn.ModuleList(
                [
                    FiLMResidualBlock(2 * c_out, c_in, cond, k, g),
                    FiLMResidualBlock(c_in, c_in, cond, k, g),
                    nn.ConvTranspose1d(c_in, c_in, 4, stride=2, padding=1),
                ]
            )
            for c_in, c_out in ups
        )
        first = config.down_dims[0]
        self.head = nn.Sequential(conv_block(first, first, k, g), nn.Conv1d(first, action_dim, 1))

    def forward(self, sample: torch.Tensor, steps: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        cond = torch.cat([self.step_embedding(steps), condition], dim=-1)  # (B, e + C)
        x = sample.transpose(1, 2)  # (B, A, Ta)
        skips = []  # each level's output before its downsampling; the first level's is not used
        for block, block2, downsample in self.down:
            x = block2(block(x, cond), cond)
            skips.append(x)
            x = downsample(x)
        for block in self.mid:
            x = block(x, cond)
        for block, block2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(block2(block(x, cond), cond))
        return self.head(x).transpose(1, 2)  # (B, Ta, A)
