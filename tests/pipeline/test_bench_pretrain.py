"""The demo-level bootstrap interval of `touchwild bench pretrain`, on closed-form cases."""

import pytest

from touchwild.pipeline.bench.pretrain import demo_bootstrap


def test_identical_demos_give_a_point_interval_at_their_ratio():
    demos = [{"n": 10, "mse": 0.02, "mse_mean": 0.04}] * 5
    assert demo_bootstrap(demos, "mse", "mse_mean") == pytest.approx((0.5, 0.5))


def test_the_interval_spans_the_demo_ratios_and_weights_by_samples():
    demos = [{"n": 100, "mse": 1.0, "mse_mean": 2.0}, {"n": 100, "mse": 3.0, "mse_mean": 2.0}]
    low, high = demo_bootstrap(demos, "mse", "mse_mean")
    assert low == pytest.approx(0.5) and high == pytest.approx(1.5)  # both demos drawn twice at the ends
    heavy = [{"n": 1, "mse": 1.0, "mse_mean": 2.0}, {"n": 1000, "mse": 3.0, "mse_mean": 2.0}]
    assert demo_bootstrap(heavy, "mse", "mse_mean")[1] == pytest.approx(1.5)
