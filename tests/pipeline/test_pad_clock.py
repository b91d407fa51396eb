"""Pad clock: lower envelope under positive jitter and spikes, resets, drops (closed-form lines)."""

import numpy as np
import pytest

from touchwild.formats.tactile_csv import TactileLog, TactileReadReport
from touchwild.pipeline.sync.pad_clock import PadClockParams, fit_pad_clock, lower_envelope, split_segments


def _log(device_us, arrival_ns, seq):
    n = len(device_us)
    return TactileLog(
        np.asarray(arrival_ns, np.int64),
        np.asarray(device_us, np.int64),
        np.asarray(seq, np.int64),
        np.zeros((n, 12, 32), np.uint16),
        TactileReadReport(path="x.csv"),
    )


def test_envelope_of_points_on_and_above_a_line_is_that_line():
    x = np.arange(0, 100, dtype=float)
    y = (
        3.0 + 2.0 * x + np.where(x % 7 == 0, 0.0, 5.0 + (x % 3))
    )  # every 7th point on the line, the rest above
    intercept, slope = lower_envelope(x, y)
    assert slope == pytest.approx(2.0) and intercept == pytest.approx(3.0)


def test_recovers_drifting_pad_clock_under_jitter_and_spikes():
    rng = np.random.default_rng(0)
    n, period_us, drift_ppm = 3000, 43478, 80.0
    device = 5_000_000 + np.arange(n) * period_us  # (N,) µs
    t0 = 1_767_225_600 * 10**9
    sample_ns = t0 + np.rint((device - device[0]) * 1e3 / (1 + drift_ppm * 1e-6)).astype(np.int64)
    latency_ms = 2.0 + rng.exponential(1.0, n)
    spikes = rng.random(n) < 0.02
    latency_ms[spikes] += rng.uniform(5, 50, spikes.sum())
    arrival = sample_ns + np.rint(latency_ms * 1e6).astype(np.int64)
    fit = fit_pad_clock(_log(device, arrival, np.arange(n)), "left", PadClockParams(min_latency_ms=2.0))
    err_ms = (fit.sample_time_ns - sample_ns) / 1e6
    assert np.median(np.abs(err_ms)) < 0.05 and np.abs(err_ms).max() < 0.2
    assert fit.segments[0].drift_ppm == pytest.approx(drift_ppm, abs=2.0)
    assert (fit.latency_ms >= -1e-6).all() and fit.resets == 0 and fit.drops == 0
    simple_ms = (arrival - sample_ns) / 1e6  # host arrival times, for comparison
    assert np.median(np.abs(simple_ms)) > 2.0


def test_reset_splits_segments_each_fitted_and_drops_counted():
    period = 43478
    dev_a = 9_000_000 + np.arange(200) * period
    dev_b = 300_000 + np.arange(150) * period  # rebooted: device clock restarts
    seq = np.r_[np.arange(200), np.arange(150)]
    t_a = 10**18 + (dev_a - dev_a[0]) * 1000
    t_b = t_a[-1] + 1_500_000_000 + (dev_b - dev_b[0]) * 1000
    keep = np.ones(350, bool)
    keep[[50, 51, 260]] = False  # three drops: two in the first boot, one in the second
    device, host = np.r_[dev_a, dev_b][keep], np.r_[t_a, t_b][keep] + 3_000_000
    fit = fit_pad_clock(_log(device, host, seq[keep]), "right")
    assert split_segments(device, seq[keep]) == [(0, 198), (198, 347)]
    assert fit.resets == 1 and fit.drops == 3
    np.testing.assert_allclose(
        (fit.sample_time_ns - host) / 1e6, 0.0, atol=1e-3
    )  # min latency 0: on the envelope


def test_single_frame_segment_uses_nominal_rate():
    fit = fit_pad_clock(_log([100], [5_000], [0]), "left")
    assert fit.sample_time_ns.tolist() == [5_000] and fit.segments[0].slope_ns_per_us == 1000.0


def test_corrupted_device_time_does_not_drag_the_envelope():
    n, period = 2000, 43478
    device = 1_000_000 + np.arange(n) * period
    host = (
        10**18 + (device - device[0]) * 1000 + 2_000_000 + (np.arange(n) % 5) * 300_000
    )  # latency 2.0-3.2 ms
    device[700] += 2_000_000  # one frame stamped 2 s late: as if it arrived 2 s early
    fit = fit_pad_clock(_log(device, host, np.arange(n)), "left", PadClockParams(min_latency_ms=2.0))
    assert fit.resets == 0 and fit.segments[0].glitches == 1  # a glitch, not a reset
    good = np.arange(n) != 700
    true_ns = 10**18 + (device[good] - device[0]) * 1000
    assert np.abs(fit.sample_time_ns[good] - true_ns).max() < 1000  # within 1 µs
