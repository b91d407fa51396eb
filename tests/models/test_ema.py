"""EMA update against its closed form."""

from __future__ import annotations

import torch
from torch import nn

from touchwild.models.ema import EMA


def _module(value: float) -> nn.Module:
    module = nn.Sequential(nn.Linear(3, 2), nn.BatchNorm1d(2))
    for p in module.parameters():
        nn.init.constant_(p, value)
    return module


def test_constant_target_closed_form():
    online, decay = _module(1.0), 0.9
    ema = EMA(_module(0.0), decay)  # e_0 = 0
    for _ in range(7):
        ema.update(online)
    expected = 1.0 + decay**7 * (0.0 - 1.0)
    for p in ema.module.parameters():
        torch.testing.assert_close(p, torch.full_like(p, expected))


def test_two_updates_weigh_each_online_value():
    decay = 0.9995
    ema = EMA(_module(2.0), decay)
    ema.update(_module(5.0))
    ema.update(_module(-1.0))
    expected = decay**2 * 2.0 + decay * (1 - decay) * 5.0 + (1 - decay) * -1.0
    weight = ema.module[0].weight
    torch.testing.assert_close(weight, torch.full_like(weight, expected), rtol=0, atol=1e-6)


def test_buffers_are_copied_and_the_copy_is_frozen():
    online = _module(1.0)
    online.train()(torch.randn(8, 3))  # moves the BatchNorm running statistics
    ema = EMA(_module(1.0), 0.99)
    ema.update(online)
    assert torch.equal(ema.module[1].running_mean, online[1].running_mean)
    assert not any(p.requires_grad for p in ema.module.parameters()) and not ema.module.training
    assert ema.state_dict().keys() == online.state_dict().keys()
