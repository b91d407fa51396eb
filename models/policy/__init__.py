"""Stage 2: the diffusion policy (`Policy`), its configs, encoders and training loop.

`Policy` is imported on first use: it pulls in diffusers (and through it torch._dynamo and
triton), which must not be loaded after a MuJoCo EGL context has rendered in the same process
(it crashes there), and the stage records import the configs at discovery.
"""

from touchwild.models.policy.config import (
    ENCODERS,
    AugmentConfig,
    DiffusionConfig,
    PolicyConfig,
    PolicyTrainConfig,
    UNetConfig,
)

__all__ = [
    "ENCODERS",
    "AugmentConfig",
    "DiffusionConfig",
    "Policy",
    "PolicyConfig",
    "PolicyTrainConfig",
    "UNetConfig",
]


def __getattr__(name: str):
    if name == "Policy":
        from touchwild.models.policy.policy import Policy

        return Policy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
