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
class VisionConfig:
    """The vision tower: an open_clip model by name (`pretrained`: a tag such as "openai", a local
    weights file, or None for random init), or a small random ViT given by `dims`; exactly one."""

    model_name: str | None = "ViT-B-16"
    pretrained: str | None = "openai"
    dims: ViTDims | None = None
    image_size_px: int = 224
    quick_gelu: bool = True  # OpenAI's CLIP weights were trained with QuickGELU

    def __post_init__(self) -> None:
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

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VisionConfig:
        data = checked_keys(cls, data)
        if data.get("dims") is not None:
            data["dims"] = ViTDims(**checked_keys(ViTDims, data["dims"]))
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


def to_dict(config: ViTDims | VisionConfig | EncoderConfig | MAEConfig | TrainConfig) -> dict[str, Any]:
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
