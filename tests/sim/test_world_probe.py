"""The probe's numerics: ridge against a closed form, and tactile vs image on synthetic pairs."""

import numpy as np
import pytest

from touchwild.formats.pads import TACTILE_TAXELS
from touchwild.pipeline.bench.probe import Pairs, evaluate
from touchwild.pipeline.bench.probe_features import r2, ridge_fit, ridge_predict


def test_ridge_recovers_a_linear_map_and_shrinks():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 5))
    w = np.array([1.0, -2.0, 0.5, 0.0, 3.0])
    y = x @ w + 4.0
    model = ridge_fit(x, y, alpha=1e-9)
    np.testing.assert_allclose(ridge_predict(model, x), y, atol=1e-6)
    assert r2(y, ridge_predict(model, x)) == pytest.approx(1.0)
    # closed form on centred data with one global scale s: w_z = (Z'Z + a n I)^-1 Z'y
    weights, intercept, _mean, scale = ridge_fit(x, y, alpha=0.5)
    z = (x - x.mean(0)) / scale
    expected = np.linalg.solve(z.T @ z + 0.5 * len(z) * np.eye(5), z.T @ (y - y.mean()))
    np.testing.assert_allclose(weights, expected)
    assert intercept == pytest.approx(y.mean()) and r2(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    # fewer rows than features: the dual form gives the same weights as the primal closed form
    wide = rng.normal(size=(30, 80))
    target = wide @ rng.normal(size=80)
    dual, _, _, s_wide = ridge_fit(wide, target, alpha=0.1)
    zw = (wide - wide.mean(0)) / s_wide
    primal = np.linalg.solve(zw.T @ zw + 0.1 * 30 * np.eye(80), zw.T @ (target - target.mean()))
    np.testing.assert_allclose(dual, primal, rtol=1e-6, atol=1e-9)


def test_evaluate_prefers_the_modality_that_carries_the_target():
    rng = np.random.default_rng(1)
    n, demos = 160, 8
    force = rng.uniform(0, 10, n)
    tactile = rng.normal(0, 0.01, (n, 2, TACTILE_TAXELS)).astype(np.float32)
    tactile[:, :, :20] += (force[:, None, None] / 10) * rng.uniform(0.5, 1.5, 20)  # a pressed patch
    images = rng.integers(0, 255, (n, 2, 72, 96, 3), dtype=np.uint8)  # carries nothing
    state = {
        "force_total_n": force,
        "slip_m_s": rng.normal(size=n),
        "contact_z_left_mm": force * 2,
        "contact_left": np.ones(n),
    }
    pairs = Pairs(tactile, images, state, np.repeat(np.arange(demos), n // demos))
    results = {label: scores for label, _, scores in evaluate(pairs, {"f": "force_total_n"}, seed=0)}
    assert results["f"]["tactile"] > 0.9
    assert results["f"]["image pixels"] < 0.2 and results["f"]["image CNN"] < 0.2
