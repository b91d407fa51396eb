"""Sequence gaps, duplicates, resets and the 32-bit device clock unwrap, on closed-form cases."""

from touchwild.capture.continuity import WRAP_US, PadContinuity, Verdict

PERIOD_US = 43_478  # 23 Hz


def test_unwrap_across_the_32_bit_wrap_is_exact():
    tracker = PadContinuity()
    start = WRAP_US - 2 * PERIOD_US
    times = [(start + k * PERIOD_US) % WRAP_US for k in range(5)]  # wraps between k=1 and k=2
    steps = [tracker.step(k, t, host_time_ns=k * PERIOD_US * 1000) for k, t in enumerate(times)]
    assert [s.device_time_us for s in steps] == [start + k * PERIOD_US for k in range(5)]
    assert all(s.verdict is Verdict.OK for s in steps)


def test_gap_counts_missing_frames():
    tracker = PadContinuity()
    tracker.step(10, 0, 0)
    step = tracker.step(14, 4 * PERIOD_US, 4 * PERIOD_US * 1000)
    assert (step.verdict, step.missing, tracker.stats.drops, tracker.stats.gaps) == (Verdict.GAP, 3, 3, 1)


def test_duplicate_is_flagged_not_counted_as_drop():
    tracker = PadContinuity()
    tracker.step(5, 100, 0)
    assert tracker.step(5, 100, 1000).verdict is Verdict.DUPLICATE
    assert (tracker.stats.duplicates, tracker.stats.drops) == (1, 0)


def test_long_unplug_adds_whole_wraps_from_the_host_clock():
    tracker = PadContinuity()
    tracker.step(0, 1000, 0)
    away_us = 3 * WRAP_US + 5000  # about 3.6 hours unplugged, pad kept running on its battery
    step = tracker.step(1, (1000 + away_us) % WRAP_US, away_us * 1000)
    assert step.device_time_us == 1000 + away_us


def test_reset_restarts_on_the_pads_own_clock():
    tracker = PadContinuity()
    tracker.step(100, 5_000_000, 0)
    step = tracker.step(0, 300_000, 2_000_000_000)  # board restarted; setup() took 0.3 s
    assert step.verdict is Verdict.RESET and tracker.stats.resets == 1 and tracker.stats.drops == 0
    assert step.device_time_us == 300_000
    assert (
        tracker.step(1, 300_000 + PERIOD_US, 2_000_000_000 + PERIOD_US * 1000).device_time_us
        == 300_000 + PERIOD_US
    )


def test_a_resent_old_chunk_is_stale_not_a_reset():
    tracker = PadContinuity()
    boot_us = 60_000_000  # the pad has been up a minute
    for k in range(200):
        tracker.step(k, boot_us + k * PERIOD_US, k * PERIOD_US * 1000)
    now_ns = 200 * PERIOD_US * 1000
    for k in range(150, 163):  # the link hands over 13 old frames again, as they were
        step = tracker.step(k, boot_us + k * PERIOD_US, now_ns + (k - 150) * 1000)
        assert step.verdict is Verdict.STALE
    step = tracker.step(200, boot_us + 200 * PERIOD_US, now_ns + 20_000)
    assert step.verdict is Verdict.OK and step.device_time_us == boot_us + 200 * PERIOD_US
    assert (tracker.stats.resets, tracker.stats.stale, tracker.stats.drops) == (0, 13, 0)


def test_a_reset_seen_late_still_counts_when_the_pads_clock_restarted():
    tracker = PadContinuity()
    tracker.step(5000, 400_000_000, 0)
    # unplugged 2 min; after its restart the pad numbered frames while no host listened
    step = tracker.step(2700, 117_000_000, 120_000_000_000)
    assert step.verdict is Verdict.RESET and tracker.stats.resets == 1
