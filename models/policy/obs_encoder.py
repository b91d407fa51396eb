"""The policy's observation encoders: one per row of the paper's comparison table (+ `tokens`),
and the `state` oracle.

Each is built by `from_config(PolicyConfig)` through its row of `ENCODER_ROWS`
(`build_obs_encoder`), reads the observation keys of its `reads` and maps one step of them to
features (N, F): the
image rows take image (N, 3, H, W) in [0, 1] and tactile (N, 1, 24, 32); the oracle takes the
privileged state (N, S) alone.

| encoder | modules | F |
| --- | --- | --- |
| `vision_only` | the tower's summary token (a ViT's CLS) | W |
| `without_cross_attention` | the summary token and a tactile CNN (colormap, 3 convs) to 512 | W + 512 |
| `without_pretraining` | the stage-1 `VisuoTactileEncoder`, fresh (CLIP init where weights exist) | 2d |
| `with_pretraining`, `tokens` | the same, its stage-1 EMA weights loaded (`load_stage1`) | 2d |
| `state` (oracle) | the privileged state, range-normalised (fitted with the actions) | S |

The vision tower (`vit` or `cnn`: `models.towers`) is `EncoderConfig.vision` of stage 1 in every
row, and every image row augments its images alike (`ImageRow`, `PolicyConfig.augment`), so the
rows differ in what the paper varies and nothing else. `pretrained_parameters()` gives the
parameters that start from CLIP weights (none for the oracle and the `cnn` tower).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from touchwild.models.checkpoint import check_state_dict, offline, read_weights
from touchwild.models.config import EncoderConfig
from touchwild.models.encoder import VisuoTactileEncoder
from touchwild.models.policy.augment import ImageAugment
from touchwild.models.policy.config import AugmentConfig, PolicyConfig
from touchwild.models.policy.normalizer import RangeNormalizer
from touchwild.models.tactile import Colormap, TactileCNN, as_tactile_image
from touchwild.models.tower import Tower
from touchwild.models.towers import build_tower

IMAGE_KEYS = ("image", "tactile")  # what the image rows read
STATE_KEY = "state"  # the oracle's privileged observation: (To, S), `PolicyConfig.state_keys` in order


class ImageRow(nn.Module):
    """What the image rows share: they read image and tactile, augment the image first
    (`ImageAugment`, a no-op unless `PolicyConfig.augment` turns it on), and have a `tower`."""

    reads = IMAGE_KEYS
    tower: Tower

    def __init__(self, augment: AugmentConfig):
        super().__init__()
        self.augment = ImageAugment(augment)

    def pretrained_parameters(self) -> list[nn.Parameter]:
        """The tower's parameters that start from weights (CLIP's), if any."""
        return self.tower.pretrained_parameters()


class VisionOnly(ImageRow):
    def __init__(self, config: EncoderConfig, augment: AugmentConfig):
        super().__init__(augment)
        self.vision = build_tower(config.vision)
        self.feature_dim = self.vision.width

    @classmethod
    def from_config(cls, config: PolicyConfig) -> VisionOnly:
        return cls(config.vision_tactile, config.augment)

    @property
    def tower(self) -> Tower:
        return self.vision

    def forward(self, image: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:
        cls, _ = self.vision(self.augment(image))  # (N, W)
        return cls


class ConcatTactile(VisionOnly):
    def __init__(self, config: EncoderConfig, augment: AugmentConfig, tactile_dim: int):
        super().__init__(config, augment)
        self.colormap = Colormap()
        self.tactile_cnn = TactileCNN(tactile_dim)
        self.feature_dim = self.vision.width + tactile_dim

    @classmethod
    def from_config(cls, config: PolicyConfig) -> ConcatTactile:
        return cls(config.vision_tactile, config.augment, config.tactile_dim)

    def forward(self, image: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:
        cls = super().forward(image, tactile)  # (N, W)
        touch = self.tactile_cnn(self.colormap(as_tactile_image(tactile)))  # (N, 512)
        return torch.cat([cls, touch], dim=-1)  # (N, W + 512)


class FusedVisuoTactile(ImageRow):
    def __init__(self, config: EncoderConfig, augment: AugmentConfig):
        super().__init__(augment)
        self.encoder = VisuoTactileEncoder(config)
        self.feature_dim = 2 * config.embed_dim

    @classmethod
    def from_config(cls, config: PolicyConfig) -> FusedVisuoTactile:
        return cls(config.vision_tactile, config.augment)

    @property
    def tower(self) -> Tower:
        return self.encoder.vision

    def forward(self, image: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.augment(image), tactile).features  # (N, 2d)


class PrivilegedState(nn.Module):
    """The oracle: the state the expert reads, each value scaled to [-1, 1] by its training range and
    held there (a value past it reads as the range's edge: `RangeNormalizer`'s clamp)."""

    reads = (STATE_KEY,)

    def __init__(self, keys: tuple[str, ...]):
        super().__init__()
        self.norm = RangeNormalizer(len(keys), clamp=True)
        self.feature_dim = len(keys)

    @classmethod
    def from_config(cls, config: PolicyConfig) -> PrivilegedState:
        return cls(config.state_keys)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.norm(state)  # (N, S)

    def pretrained_parameters(self) -> list[nn.Parameter]:
        """None: no tower; the normaliser holds buffers alone."""
        return []


def build_obs_encoder(config: PolicyConfig) -> nn.Module:
    """The encoder of `config.encoder`'s row (`ENCODER_ROWS`), freshly initialised: CLIP weights
    fetched where its vision config names them, except for the rows whose weights come from stage 1."""
    if config.pretrained:
        config = config.replace(vision_tactile=offline(config.vision_tactile))
    module, _, name = config.row.builder.partition(":")
    return getattr(importlib.import_module(module), name).from_config(config)


def stage1_config(path: Path) -> EncoderConfig:
    """The `EncoderConfig` a stage-1 weights file was written with (its CLIP tag kept: the
    encoders that load the file build it offline, `without_pretraining` takes CLIP's weights)."""
    _, kind, config = read_weights(path)
    return EncoderConfig.model_validate(config["encoder"] if kind == "mae" else config)


@dataclass(frozen=True)
class LoadReport:
    """What `load_stage1` copied: every tensor of the encoder, or it raised."""

    source: str
    loaded: int  # tensors copied
    missing: int  # encoder tensors the file lacked (always 0: a missing one raises)

    def __str__(self) -> str:
        return f"stage-1 weights from {self.source}: {self.loaded} tensors loaded, {self.missing} missing"


def load_stage1(obs_encoder: nn.Module, path: Path) -> LoadReport:
    """Copy a stage-1 encoder file (`encoder_ema.safetensors`, or an MAE file's encoder) into a
    `FusedVisuoTactile`, exactly. Raises ValueError naming the missing, unexpected and
    mismatched keys when the file holds another architecture or fusion."""
    if not isinstance(obs_encoder, FusedVisuoTactile):
        raise ValueError(f"{type(obs_encoder).__name__} has no stage-1 encoder to load {path} into")
    state, kind, _ = read_weights(path)
    if kind == "mae":
        state = {k.removeprefix("encoder."): v for k, v in state.items() if k.startswith("encoder.")}
    check_state_dict(obs_encoder.encoder, state, str(path))
    obs_encoder.encoder.load_state_dict(state, strict=True)
    return LoadReport(str(path), len(state), 0)
