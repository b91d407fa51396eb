"""Exponential moving average of a module's weights (the paper's target encoder, decay 0.9995)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """A frozen copy of `module` whose floating-point parameters follow, at each `update(online)`,

        ema <- decay * ema + (1 - decay) * online

    and whose buffers are copied from the online module. After n updates against a constant
    online weight w, ema_n = w + decay^n (ema_0 - w).
    """

    def __init__(self, module: nn.Module, decay: float):
        if not 0.0 <= decay <= 1.0:
            raise ValueError(f"EMA decay {decay} must be in [0, 1]")
        self.decay = decay
        self.module = copy.deepcopy(module).eval().requires_grad_(False)

    @torch.no_grad()
    def update(self, online: nn.Module) -> None:
        emas, params = list(self.module.parameters()), [p.detach() for p in online.parameters()]
        if len(emas) != len(params):
            raise ValueError(f"EMA of {len(emas)} parameters updated from a module of {len(params)}")
        torch._foreach_lerp_(emas, params, 1.0 - self.decay)  # one fused call, not one per tensor
        for ema, buffer in zip(self.module.buffers(), online.buffers(), strict=True):
            ema.copy_(buffer)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.module.state_dict()

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.module.load_state_dict(state)
