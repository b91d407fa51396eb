"""The `cnn` vision tower: a small ResNet-style CNN from scratch, GroupNorm, a spatial-softmax readout.

Diffusion Policy's vision encoder in small (its Table 5: a ResNet-18 with GroupNorm and spatial
softmax, trained from scratch, 0.94 on Square-ph against 0.22 for a ViT-B/16 from scratch):

    image (N, 3, S, S) -> stem conv 3x3 stride 2 (then ResNet's 3x3 stride-2 max pool with
    `stem_pool`) -> stages of residual blocks (each stage after the first halves the map)
    -> feature map (N, C, h, w), h = w = `CNNDims.feature_side(S)`
    tokens (N, h w, W): each cell of the map, linearly projected to W, plus a learned position
    summary (N, W): K spatial-softmax keypoints read from the tokens (the expected x, y in [-1, 1]
        of a softmax over the cells of each of K linear maps) -> Linear(2K, W)

Reading the keypoints from the projected cells, not the map itself, is robomimic's readout with
its 1x1 conv factored in two (both linear) plus a learned per-cell prior; it also keeps every
parameter in use when the encoder reads the summary alone (`fusion: cls`), as DDP requires.

Input: uint8 or [0, 1] float, resized to `image_size_px` where it differs, then normalised with
ImageNet's per-channel mean and std (a convention only: GroupNorm follows the first conv anyway).
Nothing starts from weights; there is no attention map.
"""

from __future__ import annotations

import torch
from torch import nn

from touchwild.models.config import VisionConfig
from touchwild.models.tower import TowerInput

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _norm(channels: int, per_group: int) -> nn.GroupNorm:
    return nn.GroupNorm(channels // per_group, channels)


class ResidualBlock(nn.Module):
    """ResNet's basic block with GroupNorm: (N, C_in, h, w) -> (N, C_out, h / stride, w / stride)."""

    def __init__(self, c_in: int, c_out: int, stride: int, per_group: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False),
            _norm(c_out, per_group),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False),
            _norm(c_out, per_group),
        )
        self.shortcut = (
            nn.Identity()
            if stride == 1 and c_in == c_out
            else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), _norm(c_out, per_group))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


class SpatialSoftmax(nn.Module):
    """robomimic's SpatialSoftmax (temperature 1) on a square map given as tokens (N, side^2, C):
    K linear maps of each cell, a softmax over the cells each, the expected (x, y) in [-1, 1].
    Returns the keypoints (N, K, 2) and the softmax maps (N, K, side^2) they are read from."""

    def __init__(self, channels: int, keypoints: int, side: int):
        super().__init__()
        self.project = nn.Linear(channels, keypoints)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, side), torch.linspace(-1, 1, side), indexing="ij")
        self.register_buffer("grid", torch.stack([xs, ys], -1).reshape(-1, 2), persistent=False)  # (hw, 2)

    def forward(self, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        maps = self.project(cells).transpose(1, 2).softmax(dim=-1)  # (N, K, hw)
        return maps @ self.grid, maps  # (N, K, 2), (N, K, hw)


class CNNTower(nn.Module):
    """Images -> (keypoint summary (N, W), cell tokens (N, h w, W)); see the module docstring."""

    def __init__(self, config: VisionConfig):
        super().__init__()
        dims = config.cnn
        self.image_size_px = config.image_size_px
        self.width = dims.width
        self.input = TowerInput(config.image_size_px, IMAGENET_MEAN, IMAGENET_STD)
        per_group, first = dims.channels_per_group, dims.channels[0]
        layers: list[nn.Module] = [
            nn.Conv2d(3, first, 3, 2, 1, bias=False),
            _norm(first, per_group),
            nn.ReLU(),
        ]
        if dims.stem_pool:
            layers.append(nn.MaxPool2d(3, 2, 1))
        c_in = first
        for stage, c_out in enumerate(dims.channels):
            for block in range(dims.blocks):
                stride = 2 if stage > 0 and block == 0 else 1
                layers.append(ResidualBlock(c_in, c_out, stride, per_group))
                c_in = c_out
        self.backbone = nn.Sequential(*layers)
        side = dims.feature_side(config.image_size_px)
        self.tokens = nn.Linear(c_in, dims.width)
        self.position = nn.Parameter(torch.empty(1, side * side, dims.width))
        nn.init.trunc_normal_(self.position, std=0.02)
        self.keypoints = SpatialSoftmax(dims.width, dims.keypoints, side)
        self.summary = nn.Linear(2 * dims.keypoints, dims.width)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.backbone(self.input(images))  # (N, C, h, w)
        tokens = self.tokens(features.flatten(2).transpose(1, 2)) + self.position  # (N, hw, W)
        points, _ = self.keypoints(tokens)  # (N, K, 2)
        return self.summary(points.flatten(1)), tokens  # (N, W), (N, hw, W)

    def pretrained_parameters(self) -> list[nn.Parameter]:
        """None: the CNN learns from scratch."""
        return []

    def attention_map(self, images: torch.Tensor) -> None:
        """None: the CNN has no summary-token attention."""
        return None
