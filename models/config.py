"""Typed, frozen configs of the stage-1 model and its training (paper appendix, pretraining table).

`MAEConfig()` and `TrainConfig()` are the paper's values; `preset(name)` lists the CPU sizes.
Configs round-trip through JSON (`to_dict` / `*.from_dict`), which checkpoints store beside
their weights; an unknown key raises with a "did you mean".
"""

from __future__ import annotations

import difflib
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

Fusion = Literal["cls", "tokens"]
FUSIONS = ("cls", "tokens")
TowerKind = Literal["vit", "cnn"]
TOWER_KINDS = ("vit", "cnn")  # `models.towers.TOWERS` builds each
TACTILE_HW = (24, 32)  # the stacked tactile image: left pad rows 0-11, right pad rows 12-23


COUNTS = ("epochs", "checkpoint_every_steps", "keep_checkpoints", "val_every_steps", "log_every_steps")


def require_counts(config) -> None:
    """A training config's counts (`COUNTS`) must be >= 1; the error names the config and field."""
    for name in COUNTS:
        if getattr(config, name) < 1:
            raise ValueError(f"{type(config).__name__}: {name} must be >= 1, got {getattr(config, name)}")


def checked_keys(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """`data` if every key is a field of `cls`; else a ValueError with the closest names."""
    names = [f.name for f in fields(cls)]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(names)}"
            raise ValueError(f"{cls.__name__}: unknown key {key!r}{hint}")
    return dict(data)


@dataclass(frozen=True)
class ViTDims:
    """A randomly initialised open_clip VisionTransformer for CPU profiles and tests."""

    width: int = 192
    layers: int = 4
    heads: int = 3
    patch_size_px: int = 16
    mlp_ratio: float = 4.0

    def __post_init__(self) -> None:
        if self.width % self.heads:
            raise ValueError(f"ViT width {self.width} is not divisible by heads {self.heads}")


@dataclass(frozen=True)
class CNNDims:
    """The `cnn` tower (`models.cnn_tower`): a ResNet-style CNN from scratch, GroupNorm, spatial softmax.

    A stride-2 stem to `channels[0]`, then one stage per entry of `channels` (`blocks` residual
    blocks each; every stage after the first halves the map), then `keypoints` spatial-softmax
    keypoints projected to `width`, the tower's W."""

    channels: tuple[int, ...] = (16, 32, 64, 128)  # 96 px: a 6x6 map; as fast as the cpu ViT on a CPU
    blocks: int = 1  # residual blocks per stage (ResNet-18 has 2)
    channels_per_group: int = 16  # GroupNorm groups = channels // 16, Diffusion Policy's choice
    keypoints: int = 32  # robomimic's and Diffusion Policy's
    width: int = 128
    stem_pool: bool = False  # ResNet's 3x3 stride-2 max pool after the stem: a quarter the cells, ~2x faster

    def __post_init__(self) -> None:
        if not self.channels or min(self.channels) < 1:
            raise ValueError(f"CNNDims: channels {self.channels} must be one or more positive counts")
        if any(c % self.channels_per_group for c in self.channels):
            raise ValueError(
                f"CNNDims: every entry of channels {self.channels} must be divisible by "
                f"channels_per_group {self.channels_per_group} (GroupNorm)"
            )
        for name in ("blocks", "keypoints", "width"):
            if getattr(self, name) < 1:
                raise ValueError(f"CNNDims: {name} must be >= 1, got {getattr(self, name)}")

    @property
    def downsamplings(self) -> int:
        """How often the map is halved: the stem, its pool where kept, each stage after the first."""
        return len(self.channels) + self.stem_pool

    def feature_side(self, image_px: int) -> int:
        """The last feature map's side for images of `image_px` (stride-2 3x3 convs and pool, padding 1)."""
        side = image_px
        for _ in range(self.downsamplings):
            side = (side + 1) // 2
        return side


@dataclass(frozen=True)
class VisionConfig:
    """The vision tower, by `kind`:

    - `vit` (default, the paper's): an open_clip model by name (`pretrained`: a tag such as
      "openai", a local weights file, or None for random init), or a small random ViT given by
      `dims`; exactly one.
    - `cnn`: a small CNN from scratch (`cnn`: its `CNNDims`, the defaults when omitted);
      model_name, pretrained and dims must be None.

    `image_size_px` is the tower's input side (either kind resizes other sizes to it);
    `quick_gelu` is the ViT's activation."""

    model_name: str | None = "ViT-B-16"
    pretrained: str | None = "openai"
    dims: ViTDims | None = None
    image_size_px: int = 224
    quick_gelu: bool = True  # OpenAI's CLIP weights were trained with QuickGELU
    kind: TowerKind = "vit"
    cnn: CNNDims | None = None

    def __post_init__(self) -> None:
        if self.kind not in TOWER_KINDS:
            close = difflib.get_close_matches(str(self.kind), TOWER_KINDS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"VisionConfig: kind {self.kind!r} is not one of {TOWER_KINDS}{hint}")
        if self.kind == "cnn":
            self._check_cnn()
            return
        if self.cnn is not None:
            raise ValueError("VisionConfig: cnn settings are for kind 'cnn'; this tower's kind is 'vit'")
        if (self.model_name is None) == (self.dims is None):
            raise ValueError(
                "VisionConfig: set exactly one of model_name (an open_clip model) and dims "
                f"(a small random ViT); got model_name={self.model_name!r}, dims={self.dims!r}"
            )
        if self.dims is not None and self.pretrained is not None:
            raise ValueError(
                f"VisionConfig: pretrained={self.pretrained!r} needs an open_clip model_name; "
                "a ViT given by dims is randomly initialised (set pretrained to None)"
            )

    def _check_cnn(self) -> None:
        given = [name for name in ("model_name", "pretrained", "dims") if getattr(self, name) is not None]
        if given:
            raise ValueError(
                f"VisionConfig: kind 'cnn' is a CNN from scratch; set {' and '.join(given)} to null "
                "(they are the open_clip ViT's settings)"
            )
        if self.cnn is None:
            object.__setattr__(self, "cnn", CNNDims())  # frozen: the defaults, written out in full
        side = self.cnn.feature_side(self.image_size_px)
        if side < 2:
            raise ValueError(
                f"VisionConfig: image_size_px {self.image_size_px} leaves the cnn tower a {side}x{side} "
                f"feature map after {self.cnn.downsamplings} halvings; give larger images or fewer "
                "channels entries (the spatial softmax needs at least 2x2)"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VisionConfig:
        data = checked_keys(cls, data)
        if data.get("dims") is not None:
            data["dims"] = ViTDims(**checked_keys(ViTDims, data["dims"]))
        if data.get("cnn") is not None:
            cnn = checked_keys(CNNDims, data["cnn"])
            data["cnn"] = CNNDims(**{**cnn, "channels": tuple(cnn.get("channels", CNNDims.channels))})
        return cls(**data)


@dataclass(frozen=True)
class EncoderConfig:
    """The visuo-tactile encoder: vision tower, tactile CNN to `embed_dim`, cross-attention fusion."""

    vision: VisionConfig = field(default_factory=VisionConfig)
    embed_dim: int = 768
    fusion: Fusion = "cls"
    heads: int = 8
    dropout: float = 0.2
    tactile_patch_px: int = 4

    def __post_init__(self) -> None:
        if self.fusion not in FUSIONS:
            close = difflib.get_close_matches(str(self.fusion), FUSIONS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"EncoderConfig: fusion {self.fusion!r} is not one of {FUSIONS}{hint}")
        if self.embed_dim % self.heads:
            raise ValueError(
                f"EncoderConfig: embed_dim {self.embed_dim} is not divisible by heads {self.heads}"
            )
        if any(side % self.tactile_patch_px for side in TACTILE_HW):
            raise ValueError(
                f"EncoderConfig: tactile_patch_px {self.tactile_patch_px} does not tile {TACTILE_HW}"
            )

    @property
    def num_tactile_patches(self) -> int:
        """48 for 4x4 patches: a 6x8 grid."""
        return (TACTILE_HW[0] // self.tactile_patch_px) * (TACTILE_HW[1] // self.tactile_patch_px)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EncoderConfig:
        data = checked_keys(cls, data)
        if "vision" in data:
            data["vision"] = VisionConfig.from_dict(data["vision"])
        return cls(**data)


@dataclass(frozen=True)
class MAEConfig:
    """Encoder, reconstruction decoder (2-layer MLP) and the per-sample tactile masking."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    decoder_hidden: int = 768
    decoder_dropout: float = 0.1
    mask_ratio_range: tuple[float, float] = (0.6, 0.8)
    unmasked_share: float = 0.05  # probability that a sample is shown in full
    hidden_share: float = 0.0  # probability that every patch is masked (not the paper's; docs/models.md)

    def __post_init__(self) -> None:
        low, high = self.mask_ratio_range
        if not 0.0 <= low <= high <= 1.0:
            raise ValueError(
                f"MAEConfig: mask_ratio_range {self.mask_ratio_range} must satisfy 0 <= low <= high <= 1"
            )
        if not 0.0 <= self.unmasked_share <= 1.0:
            raise ValueError(f"MAEConfig: unmasked_share {self.unmasked_share} is not a probability")
        if not 0.0 <= self.hidden_share <= 1.0 - self.unmasked_share:
            raise ValueError(
                f"MAEConfig: hidden_share {self.hidden_share} must lie in [0, 1 - unmasked_share]"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MAEConfig:
        data = checked_keys(cls, data)
        if "encoder" in data:
            data["encoder"] = EncoderConfig.from_dict(data["encoder"])
        if "mask_ratio_range" in data:
            data["mask_ratio_range"] = tuple(data["mask_ratio_range"])
        return cls(**data)


@dataclass(frozen=True)
class TrainConfig:
    """Stage-1 optimisation. The batch size and validation share belong to the caller's data."""

    epochs: int = 5
    lr: float = 1e-4
    clip_lr: float = 3e-5  # the CLIP vision tower
    weight_decay: float = 2e-3
    warmup_ratio: float = 0.1
    ema_decay: float = 0.9995
    grad_clip_norm: float | None = 1.0  # the paper is silent; clipped before the optimizer step
    seed: int = 42
    checkpoint_every_steps: int = 500
    keep_checkpoints: int = 2
    val_every_steps: int = 500
    log_every_steps: int = 50
    tactile_shift_taxels: int = 0  # augmentation, not the paper's: `models.augment.shift_columns`

    def __post_init__(self) -> None:
        require_counts(self)
        if not 0.0 <= self.warmup_ratio < 1.0:
            raise ValueError(f"TrainConfig: warmup_ratio {self.warmup_ratio} must be in [0, 1)")
        if not 0 <= self.tactile_shift_taxels < TACTILE_HW[1]:
            raise ValueError(
                f"TrainConfig: tactile_shift_taxels {self.tactile_shift_taxels} must be in "
                f"[0, {TACTILE_HW[1]})"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return cls(**checked_keys(cls, data))


def to_dict(
    config: ViTDims | CNNDims | VisionConfig | EncoderConfig | MAEConfig | TrainConfig,
) -> dict[str, Any]:
    """A config as plain JSON-able data (tuples become lists)."""
    return asdict(config)


def _small(width: int, layers: int, heads: int, image_px: int, embed_dim: int, hidden: int) -> MAEConfig:
    vision = VisionConfig(
        model_name=None,
        pretrained=None,
        dims=ViTDims(width, layers, heads),
        image_size_px=image_px,
        quick_gelu=False,
    )
    return MAEConfig(encoder=EncoderConfig(vision=vision, embed_dim=embed_dim), decoder_hidden=hidden)


PRESETS: dict[str, MAEConfig] = {
    "paper": MAEConfig(),
    "cpu": _small(width=192, layers=4, heads=3, image_px=112, embed_dim=192, hidden=384),
    "smoke": _small(width=64, layers=2, heads=2, image_px=32, embed_dim=64, hidden=128),
}


def preset(name: str, **encoder_changes: Any) -> MAEConfig:
    """A named size ("paper", "cpu", "smoke"), e.g. `preset("cpu", fusion="tokens")`."""
    if name not in PRESETS:
        close = difflib.get_close_matches(name, PRESETS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown model preset {name!r} (known: {', '.join(PRESETS)}){hint}")
    config = PRESETS[name]
    return replace(config, encoder=replace(config.encoder, **encoder_changes)) if encoder_changes else config
