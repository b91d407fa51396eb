"""The vision towers by `VisionConfig.kind`: `vit` (open_clip, the paper's) and `cnn` (from scratch)."""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

from touchwild.models.cnn_tower import CNNTower
from touchwild.models.config import VisionConfig
from touchwild.models.tower import Tower
from touchwild.models.vision import VisionTower

TOWERS: dict[str, Callable[[VisionConfig], nn.Module]] = {"vit": VisionTower, "cnn": CNNTower}


def build_tower(config: VisionConfig) -> Tower:
    """The tower `config.kind` names (`VisionConfig` has checked the kind)."""
    return TOWERS[config.kind](config)
