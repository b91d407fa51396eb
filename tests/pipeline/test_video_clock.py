"""Camera clock fit from interval constraints: known offset and drift recovered (closed form)."""

import numpy as np
import pytest

from touchwild.pipeline.sync.qr_scan import CodeSighting
from touchwild.pipeline.sync.video_clock import (
    ClockFitError,
    VideoClockParams,
    fit_switch_times,
    fit_video_clock,
)

T0 = 1_767_225_600 * 10**9


def _sightings(offset_ns, drift_ppm, fps, seconds, latency_ms, refresh_hz=None, seed=0):
    """Codes on a 30 Hz timer (drawn a little late), lit after `latency_ms` (or at the first refresh
    after that, mean delay `latency_ms`), seen by frames whose mid-exposure falls in their lit interval."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 30) + 3
    drawn = T0 + np.rint(np.arange(n) * 1e9 / 30 + rng.exponential(0.5e6, n)).astype(np.int64)
    if refresh_hz is None:
        lit = drawn + int(latency_ms * 1e6)
    else:
        period = 1e9 / refresh_hz
        lit = (
            T0
            + 1234567
            + np.rint(
                np.ceil((drawn - T0 - 1234567) / period) * period + (latency_ms * 1e6 - period / 2)
            ).astype(np.int64)
        )
    frames = np.arange(int(seconds * fps))
    t = frames / fps
    host = offset_ns + np.rint(t * 1e9 * (1 + drift_ppm * 1e-6)).astype(np.int64)
    code = np.searchsorted(lit, host, side="right") - 1
    seen = {}
    for k, c in zip(frames, code):
        if 0 <= c < n - 1:
            s = seen.setdefault(
                int(drawn[c]), CodeSighting(int(drawn[c]), int(k), int(k), float(t[k]), float(t[k]))
            )
            s.last_frame, s.last_time_s = int(k), float(t[k])
            s.frames_seen += 1
    return list(seen.values())


def test_offset_recovered_when_frames_sample_every_phase():
    offset = T0 + 40_000_000
    fit = fit_video_clock(_sightings(offset, 0.0, 47.3, 3.0, 20.0), 20.0)
    assert abs(fit.offset_ns - offset) < 0.5e6
    assert abs(fit.offset_ns - offset) <= fit.uncertainty_ms * 1e6 + 1
    assert fit.consistent and fit.violations_over_1ms == 0


def test_truth_lies_in_the_feasible_interval_at_59_94_fps():
    offset = T0 + 13_000_000
    fit = fit_video_clock(_sightings(offset, 20.0, 59.94, 1.5, 16.0, seed=3), 16.0)
    assert abs(fit.offset_ns - offset) <= fit.uncertainty_ms * 1e6 + 0.1e6
    assert fit.uncertainty_ms < 1000 / 59.94  # never worse than a frame


def test_drift_recovered_from_a_long_lead_in():
    offset = T0 + 5_000_000
    sightings = _sightings(offset, 40.0, 47.3, 120.0, 10.0)
    fit = fit_video_clock(sightings, 10.0, VideoClockParams(drift_prior_ppm=1000.0))
    assert fit.drift_ppm == pytest.approx(40.0, abs=5.0)
    t_end = max(s.last_time_s for s in sightings)
    truth_end = offset + t_end * 1e9 * (1 + 40e-6)
    assert abs(fit.host_time_ns(np.array([t_end]))[0] - truth_end) < 1e6


def test_display_refresh_quantisation_stays_within_half_a_refresh_of_the_bounds():
    offset = T0 + 7_000_000
    latency_ms = 8.0 + 500 / 144
    fit = fit_video_clock(_sightings(offset, 0.0, 59.94, 2.0, latency_ms, refresh_hz=144.0), latency_ms)
    assert abs(fit.offset_ns - offset) <= (fit.uncertainty_ms + 500 / 144) * 1e6


def test_too_few_codes_is_an_error():
    with pytest.raises(ClockFitError, match="1 clock code"):
        fit_video_clock([CodeSighting(T0, 0, 1, 0.0, 0.0167)], 0.0)


def _switches(offset_ns, drift_ppm, exposure_ms, latency_ms, n=40, seed=0):
    """Exact switch observations: frame 2j sees the switch to code j at a share-given point of its
    exposure."""
    rng = np.random.default_rng(seed)
    t = 2 * np.arange(n) / 59.94  # (n,) s: a switch every other frame, as 30 Hz codes on a 59.94 fps camera
    k = rng.uniform(-0.4, 0.4, n)  # (n,) 1/2 - the new code's share
    switch_host = offset_ns + (t * 1e9 + exposure_ms * 1e6 * k) * (1 + drift_ppm * 1e-6)  # (n,)
    encoded = np.rint(switch_host - latency_ms * 1e6).astype(np.int64)  # lit exactly latency after drawn
    return encoded, t, k


def test_switch_fit_recovers_offset_drift_and_exposure_in_closed_form():
    offset = T0 + 17_250_000
    encoded, t, k = _switches(offset, 30.0, 7.5, 16.3)
    fit = fit_switch_times(encoded, t, k, 16.3, 1000 / 59.94, VideoClockParams(drift_prior_ppm=1e6))
    assert abs(fit.offset_ns - offset) < 2_000  # ns: exact data, prior off
    assert fit.drift_ppm == pytest.approx(30.0, abs=0.5) and fit.exposure_ms == pytest.approx(7.5, abs=0.01)
    assert fit.switches == 40 and fit.outliers == 0


def test_switch_fit_drops_codes_lit_a_refresh_late_and_tolerates_timer_noise():
    offset = T0 + 3_000_000
    encoded, t, k = _switches(offset, 0.0, 10.0, 16.3, seed=1)
    rng = np.random.default_rng(2)
    encoded = encoded + np.rint(rng.exponential(0.3e6, len(encoded))).astype(
        np.int64
    )  # drawn late, lit at the same refresh
    late = np.array([3, 17, 29])
    encoded[late] -= 16_666_667  # the timer fired after the refresh: lit one 60 Hz refresh later
    fit = fit_switch_times(encoded, t, k, 16.3, 1000 / 59.94)
    assert fit.outliers == 3 and fit.switches == 37
    assert abs(fit.offset_ns - (offset + 0.3e6)) < 0.3e6  # the lateness shortens the delay drawn -> lit
    assert fit.exposure_ms == pytest.approx(10.0, abs=1.0) and fit.uncertainty_ms < 0.3


def test_switch_fit_refuses_a_delay_that_varies_per_code():
    encoded, t, k = _switches(T0, 0.0, 8.0, 11.5, seed=3)
    encoded = encoded - np.random.default_rng(4).integers(
        0, 6_944_444, len(encoded)
    )  # 144 Hz: wait 0..6.9 ms per code
    with pytest.raises(ClockFitError, match="scatter"):
        fit_switch_times(encoded, t, k, 11.5, 1000 / 59.94)
    with pytest.raises(ClockFitError, match="at least 4"):
        fit_switch_times(encoded[:3], t[:3], k[:3], 11.5, 1000 / 59.94)
