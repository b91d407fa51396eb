"""Stage-2 image augmentation, a module inside each image row's observation encoder (`AugmentConfig`).

- Crop (Diffusion Policy's CropRandomizer): in `train()` mode each image gets its own random
  window of `round(crop_fraction * side)` px a side; in `eval()` mode (validation, FeatureWindows,
  acting) the centre window. The crop goes to the tower as it is, and the tower resizes it to its
  `image_size_px` (both kinds do), so the tower, its stored weights and the observations keep the
  observation's size; in effect a random zoom of 1 / crop_fraction with a random shift.
- Colour jitter (UMI's ColorJitter(0.3, 0.4, 0.5, 0.08)), in training only, each image its own
  factors, applied in a fixed order: brightness b ~ U[0.7, 1.3] (x b), contrast c ~ U[0.6, 1.4]
  (about the image's mean grey), saturation s ~ U[0.5, 1.5] (about each pixel's grey), hue
  h ~ U[-0.08, 0.08] (a rotation of the colours about the grey axis by 2 pi h, as CSS hue-rotate:
  torchvision shifts H in HSV instead), clamped to [0, 1] after each.

Every draw is from torch's global generator, which the training loop seeds per step
(`models.training.step_seeds`), so a resumed run stays bit-identical. Nothing is drawn when off.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from touchwild.models.policy.config import AugmentConfig
from touchwild.models.tower import as_unit_float

JITTER = (0.3, 0.4, 0.5, 0.08)  # brightness, contrast, saturation, hue: UMI's
GREY = (0.299, 0.587, 0.114)  # ITU-R 601 luma, as torchvision's rgb_to_grayscale
_SKEW = ((0.0, -1.0, 1.0), (1.0, 0.0, -1.0), (-1.0, 1.0, 0.0))  # cross product with (1, 1, 1)


def crop(images: torch.Tensor, fraction: float, random: bool) -> torch.Tensor:
    """(N, C, H, W) -> (N, C, h, w), h = round(fraction H): a random window per image, or the centre one."""
    n, _, height, width = images.shape
    h, w = round(fraction * height), round(fraction * width)
    if not random:
        top, left = (height - h) // 2, (width - w) // 2
        return images[:, :, top : top + h, left : left + w]
    rows = torch.randint(0, height - h + 1, (n, 1)) + torch.arange(h)  # (N, h)
    cols = torch.randint(0, width - w + 1, (n, 1)) + torch.arange(w)  # (N, w)
    index = torch.arange(n)[:, None, None], rows[:, :, None], cols[:, None, :]
    index = tuple(i.to(images.device) for i in index)
    return images[index[0], :, index[1], index[2]].permute(0, 3, 1, 2)  # (N, h, w, C) -> (N, C, h, w)


def _uniform(n: int, spread: float, centre: float, like: torch.Tensor) -> torch.Tensor:
    """(N, 1, 1, 1) factors ~ U[centre - spread, centre + spread]."""
    return (centre + spread * (2 * torch.rand(n) - 1)).to(like)[:, None, None, None]


def _grey(images: torch.Tensor) -> torch.Tensor:
    """(N, 3, H, W) -> (N, 1, H, W) luma."""
    return (images * images.new_tensor(GREY)[None, :, None, None]).sum(dim=1, keepdim=True)


def color_jitter(images: torch.Tensor) -> torch.Tensor:
    """(N, 3, H, W) float in [0, 1] -> the same, each image jittered by its own factors (see above)."""
    n = len(images)
    brightness, contrast, saturation, hue = JITTER
    x = (images * _uniform(n, brightness, 1.0, images)).clamp(0, 1)
    mean = _grey(x).mean(dim=(2, 3), keepdim=True)  # (N, 1, 1, 1)
    x = (mean + _uniform(n, contrast, 1.0, x) * (x - mean)).clamp(0, 1)
    grey = _grey(x)  # (N, 1, H, W)
    x = (grey + _uniform(n, saturation, 1.0, x) * (x - grey)).clamp(0, 1)
    angle = 2 * math.pi * _uniform(n, hue, 0.0, x)[:, :, 0]  # (N, 1, 1)
    eye, skew = torch.eye(3).to(x), x.new_tensor(_SKEW)
    rotation = angle.cos() * eye + (1 - angle.cos()) / 3 + angle.sin() / math.sqrt(3) * skew  # (N, 3, 3)
    return torch.einsum("nij,njhw->nihw", rotation, x).clamp(0, 1)


class ImageAugment(nn.Module):
    """(N, 3, H, W) uint8 or [0, 1] float -> crop (train: random, eval: centre) -> jitter (train only).
    The identity (the input itself) when `config` turns both off."""

    def __init__(self, config: AugmentConfig):
        super().__init__()
        self.config = config

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.config.crop_fraction < 1.0:
            images = crop(images, self.config.crop_fraction, random=self.training)
        if self.config.color_jitter and self.training:
            images = color_jitter(as_unit_float(images))
        return images
