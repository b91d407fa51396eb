"""`touchwild bench fit`'s split of a policy's chunk error into the draws' spread and their mean's bias."""

from __future__ import annotations

import pytest
import torch

from touchwild.pipeline.bench.fit import chunk_fit


def test_spread_and_bias_are_told_apart():
    """Draws that fall 3 mm either side of a point 4 mm off the demo: spread 3, bias 4, error 5."""
    actions = torch.zeros(5, 8, 10)  # (N, Ta, 10) the demos stand still
    actions[:, 7, 0] = 0.010  # step 8 moves 10 mm in x
    calls = []

    def predict(obs):
        side = 1.0 if len(calls) % 2 == 0 else -1.0
        calls.append(side)
        chunk = actions.clone()
        chunk[..., 1] += 0.004  # the bias, y
        chunk[..., 2] += side * 0.003  # the spread, z
        return chunk

    rows = chunk_fit(predict, {}, actions, draws=4, steps=[1, 8])
    assert len(calls) == 4
    assert [r.step for r in rows] == [1, 8]
    assert rows[0].motion == pytest.approx(0.0) and rows[1].motion == pytest.approx(10.0)
    for row in rows:
        assert row.spread == pytest.approx(3.0, rel=1e-4)
        assert row.bias == pytest.approx(4.0, rel=1e-4)
        assert row.error == pytest.approx(5.0, rel=1e-4) and row.median == pytest.approx(5.0, rel=1e-4)
