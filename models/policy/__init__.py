"""Stage 2: the diffusion policy (`Policy`), its configs, encoders and training loop."""

from touchwild.models.policy.config import (
    ENCODERS,
    DiffusionConfig,
    PolicyConfig,
    PolicyTrainConfig,
    UNetConfig,
)
from touchwild.models.policy.policy import Policy

__all__ = ["ENCODERS", "DiffusionConfig", "Policy", "PolicyConfig", "PolicyTrainConfig", "UNetConfig"]
