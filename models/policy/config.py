"""Typed, frozen configs of the stage-2 diffusion policy (paper appendix, downstream training table).

`PolicyConfig()` and `PolicyTrainConfig()` are the paper's values (ViT-B/16 at 224 px, obs horizon
2, action horizon 16, DDPM 50 / DDIM 16 steps, AdamW (0.95, 0.999), 3e-4 / 3e-5, batch 64 is the
caller's, 60 epochs). The observation encoder is one of `ENCODER_ROWS` (its class, fusion and
stage-1 weights): `ENCODERS` (the paper's four rows and this project's `tokens`) and the `state`
oracle (privileged state, `state_keys`); its architecture is an `EncoderConfig` of stage 1, so a
pretrained encoder and its policy cannot disagree on shapes.
"""

from __future__ import annotations

import difflib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from touchwild.models.config import EncoderConfig, checked_keys, require_counts
from touchwild.models.weights_metadata import read_metadata

FORMAT = "touchwild.policy/1"  # a policy file's metadata format (`Policy.save`)


@dataclass(frozen=True)
class EncoderRow:
    """One observation encoder a policy may have: the class that builds it (`module:Class`, whose
    `from_config(PolicyConfig)` makes it, imported when built), the stage-1 fusion it needs (None:
    any), whether it starts from the stage-1 file's weights, and whether it reads the env's
    privileged state in place of the image and pads. A new row is its class plus one entry here."""

    builder: str
    fusion: str | None = None
    loads_stage1: bool = False
    privileged: bool = False


_BUILT_IN = "touchwild.models.policy.obs_encoder"
ENCODER_ROWS: dict[str, EncoderRow] = {
    "vision_only": EncoderRow(f"{_BUILT_IN}:VisionOnly"),  # the tower's summary token (+ proprioception)
    "without_cross_attention": EncoderRow(f"{_BUILT_IN}:ConcatTactile"),  # ... and a 512-d tactile CNN
    "without_pretraining": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="cls"),  # stage 1's, fresh
    "with_pretraining": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="cls", loads_stage1=True),
    # this project's token-level fusion, pretrained
    "tokens": EncoderRow(f"{_BUILT_IN}:FusedVisuoTactile", fusion="tokens", loads_stage1=True),
    "state": EncoderRow(f"{_BUILT_IN}:PrivilegedState", privileged=True),  # the diagnostic oracle
}
ROWS: tuple[str, ...] = tuple(ENCODER_ROWS)  # every encoder a policy may have
# the paper's four and `tokens`: the rows that see the image and pads
ENCODERS: tuple[str, ...] = tuple(n for n, row in ENCODER_ROWS.items() if not row.privileged)
(ORACLE,) = (n for n, row in ENCODER_ROWS.items() if row.privileged)  # "state"


@dataclass(frozen=True)
class UNetConfig:
    """diffusion_policy's ConditionalUnet1D: channels per level, FiLM from the observation."""

    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    groups: int = 8  # GroupNorm groups; every entry of down_dims must be divisible by it
    step_embed_dim: int = 128

    def __post_init__(self) -> None:
        if not self.down_dims or any(d % self.groups for d in self.down_dims):
            raise ValueError(
                f"UNetConfig: down_dims {self.down_dims} must be divisible by groups {self.groups}"
            )


@dataclass(frozen=True)
class DiffusionConfig:
    """The noise schedules (diffusers): DDPM to train, DDIM to act."""

    train_steps: int = 50
    inference_steps: int = 16
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: Literal["epsilon"] = "epsilon"
    clip_sample: bool = True  # actions are normalised to [-1, 1]

    def __post_init__(self) -> None:
        if not 1 <= self.inference_steps <= self.train_steps:
            raise ValueError(
                f"DiffusionConfig: inference_steps {self.inference_steps} must be in 1..train_steps "
                f"({self.train_steps})"
            )


@dataclass(frozen=True)
class AugmentConfig:
    """Image augmentation inside the observation encoder (`models.policy.augment`), in every image row
    alike; off by default and in the paper profile. `crop_fraction` < 1: a random crop of that
    share of each side in training, the centre crop in evaluation (Diffusion Policy's
    CropRandomizer); `color_jitter`: UMI's ColorJitter(0.3, 0.4, 0.5, 0.08), in training only."""

    crop_fraction: float = 1.0  # 1: no crop; 0.9 crops 86 px of 96
    color_jitter: bool = False

    def __post_init__(self) -> None:
        if not 0.0 < self.crop_fraction <= 1.0:
            raise ValueError(f"AugmentConfig: crop_fraction {self.crop_fraction} must be in (0, 1]")


@dataclass(frozen=True)
class PolicyConfig:
    """Observation encoder, denoiser, schedules and horizons of one policy."""

    encoder: str = "with_pretraining"  # a key of ENCODER_ROWS
    vision_tactile: EncoderConfig = field(default_factory=EncoderConfig)  # the stage-1 architecture
    tactile_dim: int = 512  # `without_cross_attention`'s tactile CNN feature
    obs_horizon: int = 2  # image, tactile and proprioception steps
    action_horizon: int = 16
    unet: UNetConfig = field(default_factory=UNetConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    state_keys: tuple[str, ...] = ()  # the `state` oracle's privileged values (ground truth `oracle_*`)
    augment: AugmentConfig = field(default_factory=AugmentConfig)  # the image rows' training augmentation

    def __post_init__(self) -> None:
        if self.encoder not in ENCODER_ROWS:
            close = difflib.get_close_matches(str(self.encoder), ENCODER_ROWS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(ENCODER_ROWS)}"
            raise ValueError(f"PolicyConfig: unknown encoder {self.encoder!r}{hint}")
        if self.row.privileged != bool(self.state_keys):
            raise ValueError(
                f"PolicyConfig: the `{ORACLE}` encoder needs state_keys (the privileged values it reads) and "
                f"no other encoder takes them; got encoder {self.encoder!r} with {len(self.state_keys)} keys"
            )
        fusion = self.row.fusion
        if fusion is not None and self.vision_tactile.fusion != fusion:
            raise ValueError(
                f"PolicyConfig: encoder {self.encoder!r} needs vision_tactile.fusion {fusion!r}, "
                f"got {self.vision_tactile.fusion!r}"
            )
        if self.obs_horizon < 1 or self.action_horizon < 1:
            raise ValueError("PolicyConfig: obs_horizon and action_horizon must be >= 1")
        levels = len(self.unet.down_dims) - 1
        if self.action_horizon % (2**levels):
            raise ValueError(
                f"PolicyConfig: action_horizon {self.action_horizon} must be divisible by "
                f"{2**levels} (the U-Net halves it {levels} times)"
            )

    @property
    def row(self) -> EncoderRow:
        return ENCODER_ROWS[self.encoder]

    @property
    def pretrained(self) -> bool:
        """Whether this encoder starts from stage-1 weights."""
        return self.row.loads_stage1

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PolicyConfig:
        data = checked_keys(cls, data)
        if "vision_tactile" in data:
            data["vision_tactile"] = EncoderConfig.from_dict(data["vision_tactile"])
        if "unet" in data:
            unet = checked_keys(UNetConfig, data["unet"])
            data["unet"] = UNetConfig(
                **{**unet, "down_dims": tuple(unet.get("down_dims", UNetConfig.down_dims))}
            )
        if "diffusion" in data:
            data["diffusion"] = DiffusionConfig(**checked_keys(DiffusionConfig, data["diffusion"]))
        if "state_keys" in data:
            data["state_keys"] = tuple(data["state_keys"])
        if "augment" in data:
            data["augment"] = AugmentConfig(**checked_keys(AugmentConfig, data["augment"]))
        return cls(**data)


@dataclass(frozen=True)
class PolicyTrainConfig:
    """Stage-2 optimisation. The batch size and the split belong to the caller's data."""

    epochs: int = 60
    lr: float = 3e-4  # the denoiser, and encoder parts trained from scratch
    encoder_lr: float = 3e-5  # encoder parts that start from weights (stage 1 or CLIP)
    betas: tuple[float, float] = (0.95, 0.999)
    weight_decay: float = 1e-6  # diffusion_policy's
    warmup_steps: int = 500  # linear, then cosine decay to 0
    ema_power: float = 0.75  # diffusion_policy's EMA: decay = min(ema_max, 1 - (1 + step) ** -power)
    ema_max: float = 0.9999
    grad_clip_norm: float | None = 1.0  # the paper is silent
    # the encoder keeps its starting weights and each frame is encoded once (`FeatureWindows`): a
    # CPU profile's shortcut, for every encoder row alike; the paper trains the encoder end to end
    freeze_encoder: bool = False
    seed: int = 42
    checkpoint_every_steps: int = 500
    keep_checkpoints: int = 2
    keep_epochs: tuple[int, ...] = ()  # EMA weights kept at these epochs (the low-epoch ablation)
    val_every_steps: int = 500
    log_every_steps: int = 50

    def __post_init__(self) -> None:
        require_counts(self)
        outside = [e for e in self.keep_epochs if not 1 <= e <= self.epochs]
        if outside:
            raise ValueError(f"PolicyTrainConfig: keep_epochs {outside} outside 1..epochs ({self.epochs})")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PolicyTrainConfig:
        data = checked_keys(cls, data)
        for key in ("betas", "keep_epochs"):
            if key in data:
                data[key] = tuple(data[key])
        return cls(**data)


def read_policy_config(path: Path) -> PolicyConfig:
    """The config of a policy file from its header alone (no torch): what an evaluation sets its env
    up from before its workers load the weights."""
    metadata = read_metadata(path, FORMAT, "policy file", "Policy.save")
    return PolicyConfig.from_dict(json.loads(metadata["config"]))
