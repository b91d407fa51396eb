"""Clock models against closed-form answers."""

import numpy as np
import pytest

from touchwild.sim.clocks import (
    NS_PER_S,
    CameraClock,
    ClockConfig,
    DisplayClock,
    DisplayConfig,
    PadClock,
    PadClockConfig,
    QrSchedule,
    draw_clocks,
    pad_schedule,
)

START = 1_780_000_000 * NS_PER_S


def test_camera_frame_times_closed_form():
    camera = CameraClock(fps=59.94, drift_ppm=40.0, exposure_ms=8.0)
    times = camera.frame_host_ns(START, 600)
    assert times[0] == START
    # frame 599 is at camera time 599 / 59.94 s; the camera clock runs 40 ppm slow against the host
    assert times[599] - START == round(599 / 59.94 * 1e9 * (1 + 40e-6))
    start, end = camera.exposure_ns(times)
    assert np.all(end - start == 8_000_000) and np.all((start + end) // 2 == times)


def _quiet_pad(**changes) -> PadClockConfig:
    return PadClockConfig(
        loop_jitter_us=0.0, usb_jitter_ms=0.0, spike_probability=0.0, drop_probability=0.0, **changes
    )


def test_pad_device_clock_closed_form():
    clock = PadClock(_quiet_pad(), drift_ppm=-80.0, device_offset_us=1_000_000.0, reset_ns=None)
    schedule = pad_schedule(clock, START, START + 10 * NS_PER_S, np.random.default_rng(0))
    period_us = round(1e6 / 23.0)  # 43478
    # the first sample is the first multiple of the period on the device clock after its offset
    first = int(np.ceil(1_000_000 / period_us) * period_us)
    np.testing.assert_array_equal(schedule.device_time_us, first + period_us * np.arange(len(schedule.seq)))
    expected_ns = START + np.rint((schedule.device_time_us - 1_000_000.0) * 1e3 / (1 - 80e-6)).astype(
        np.int64
    )
    np.testing.assert_array_equal(schedule.sample_ns, expected_ns)
    np.testing.assert_array_equal(schedule.seq, np.arange(len(schedule.seq)))
    assert len(schedule.seq) == pytest.approx(10 * 23, abs=1)
    # no jitter: every frame arrives exactly the fixed USB latency after it was sampled
    np.testing.assert_array_equal(schedule.arrival_ns - schedule.sample_ns, 2_000_000)


def test_pad_drift_is_recoverable_from_the_samples():
    clock = PadClock(
        PadClockConfig(drop_probability=0.0), drift_ppm=65.0, device_offset_us=3e8, reset_ns=None
    )
    s = pad_schedule(clock, START, START + 120 * NS_PER_S, np.random.default_rng(1))
    slope = np.polyfit((s.sample_ns - START) / 1e3, s.device_time_us.astype(np.float64), 1)[0]
    assert slope == pytest.approx(1 + 65e-6, abs=0.5e-6)


def test_pad_arrivals_spikes_and_drops():
    clock = PadClock(PadClockConfig(spike_probability=0.05, drop_probability=0.02), 0.0, 1e7, None)
    s = pad_schedule(clock, START, START + 600 * NS_PER_S, np.random.default_rng(2))
    delay_ms = (s.arrival_ns - s.sample_ns) / 1e6
    assert delay_ms.min() >= 2.0  # never before the fixed USB latency
    assert np.all(np.diff(s.arrival_ns) >= 1000)  # FIFO order, 1 µs apart at least
    assert 0.03 < np.mean(delay_ms > 5.0 + 8.0) < 0.07  # spikes, well above the exponential jitter
    assert 0.01 < s.dropped.mean() < 0.03


def test_pad_reset_restarts_clock_and_seq():
    reset = START + 5 * NS_PER_S
    clock = PadClock(_quiet_pad(), 0.0, 2e8, reset_ns=reset)
    s = pad_schedule(clock, START, START + 10 * NS_PER_S, np.random.default_rng(3))
    assert set(s.boot.tolist()) == {0, 1}
    after = s.boot == 1
    assert s.seq[after][0] == 0 and s.device_time_us[after][0] < 400_000
    assert s.sample_ns[after][0] - s.sample_ns[~after][-1] >= 1.5 * NS_PER_S
    assert np.all(s.sample_ns[~after] < reset)


def test_pad_reset_after_the_session_is_ignored():
    clock = PadClock(_quiet_pad(), 0.0, 2e8, reset_ns=START + 20 * NS_PER_S)
    s = pad_schedule(clock, START, START + 10 * NS_PER_S, np.random.default_rng(3))
    assert s.boot.max() == 0 and s.sample_ns.max() < START + 10 * NS_PER_S


@pytest.mark.parametrize("refresh_hz", [60.0, 144.0])
def test_display_lights_codes_on_refreshes(refresh_hz):
    display = DisplayClock(refresh_hz, 30.0, 0.5, 8.0, drift_ppm=0.0, phase_ns=START + 1234567)
    qr = display.schedule(START, START + 20 * NS_PER_S, np.random.default_rng(4))
    period_ns = 1e9 / refresh_hz
    delay_ms = (qr.lit_ns - qr.drawn_ns) / 1e6
    assert np.all(delay_ms >= 8.0) and np.all(delay_ms <= 8.0 + period_ns / 1e6 + 1e-6)
    refreshes = (qr.lit_ns - 8_000_000 - display.phase_ns) / period_ns
    np.testing.assert_allclose(refreshes, np.rint(refreshes), atol=1e-5)  # on the refresh grid
    assert np.all(np.diff(qr.lit_ns) > 0)
    assert display.mean_delay_ms == pytest.approx(8.0 + 500.0 / refresh_hz)
    if refresh_hz == 144.0:  # 144 / 30 is not whole: the phase cycles and the mean delay is half a refresh
        assert delay_ms.mean() == pytest.approx(display.mean_delay_ms, abs=1.0)


@pytest.mark.parametrize("refresh_hz, codes_hz", [(60.0, 30.0), (120.0, 30.0), (144.0, 144.0 / 5)])
def test_vsync_page_draws_after_a_refresh_and_is_lit_at_the_next(refresh_hz, codes_hz):
    display = DisplayClock(refresh_hz, 30.0, 0.3, 8.0, drift_ppm=20.0, phase_ns=START + 1234567, page="vsync")
    qr = display.schedule(START, START + 10 * NS_PER_S, np.random.default_rng(4))
    period_ns = 1e9 / refresh_hz * (1 + 20e-6)
    assert np.diff(qr.drawn_ns).mean() == pytest.approx(
        1e9 / codes_hz * (1 + 20e-6), rel=1e-3
    )  # as qr_clock.html redraws
    refreshes = (qr.lit_ns - 8_000_000 - display.phase_ns) / period_ns
    np.testing.assert_allclose(refreshes, np.rint(refreshes), atol=1e-5)
    delay_ms = (qr.lit_ns - qr.drawn_ns) / 1e6
    assert (
        np.all(delay_ms <= 8.0 + period_ns / 1e6) and np.std(delay_ms) < 0.5
    )  # no refresh wait: the same delay for every code
    assert delay_ms.mean() == pytest.approx(display.mean_delay_ms, abs=0.05)


def test_unknown_page_is_refused():
    with pytest.raises(ValueError, match="page"):
        DisplayConfig(page="flash")


def test_lit_during_shares():
    qr = QrSchedule(drawn_ns=np.array([0, 100, 200]), lit_ns=np.array([10, 110, 210]))
    assert qr.lit_during(20, 60) == [(0, 1.0)]
    assert qr.lit_during(100, 120) == [(0, 0.5), (1, 0.5)]
    (first, share_a), (second, share_b) = qr.lit_during(90, 140)  # 30 of code 1, 20 of code 0: longest first
    assert (first, second) == (1, 0) and share_a == pytest.approx(0.6) and share_b == pytest.approx(0.4)
    assert qr.lit_during(0, 5) == []  # before the first code is lit


def test_draw_clocks_is_seeded():
    a = draw_clocks(ClockConfig(), START, START + NS_PER_S * 60, np.random.default_rng(7))
    b = draw_clocks(ClockConfig(), START, START + NS_PER_S * 60, np.random.default_rng(7))
    assert a == b
    assert -50 <= a.camera.drift_ppm <= 50 and 4 <= a.camera.exposure_ms <= 12


def test_device_clock_wraps_like_micros():
    near_wrap_us = 2**32 - 2_000_000.0  # 2 s before micros() wraps
    clock = PadClock(_quiet_pad(), 0.0, near_wrap_us, reset_ns=None)
    s = pad_schedule(clock, START, START + 5 * NS_PER_S, np.random.default_rng(5))
    steps = np.diff(s.device_time_us)
    assert (steps < 0).sum() == 1 and s.device_time_us.max() < 2**32
    assert np.all(np.diff(s.sample_ns) > 0)  # true time goes on
    wrapped = steps[steps < 0][0]
    assert wrapped + 2**32 == pytest.approx(1e6 / 23, abs=1)  # one period, modulo 2**32


def test_timer_ticks_keep_their_phase():
    phase = START + 12_345_678
    display = DisplayClock(60.0, 30.0, 0.0, 8.0, drift_ppm=0.0, phase_ns=START, timer_phase_ns=phase)
    qr = display.schedule(START + 5 * NS_PER_S, START + 6 * NS_PER_S, np.random.default_rng(0))
    ticks = (qr.drawn_ns - phase) / (NS_PER_S / 30.0)
    np.testing.assert_allclose(ticks, np.rint(ticks), atol=1e-6)
    assert qr.drawn_ns[0] <= START + 5 * NS_PER_S < qr.drawn_ns[1]  # covers the start
    assert qr.drawn_ns[-1] >= START + 6 * NS_PER_S
