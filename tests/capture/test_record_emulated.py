"""Record two emulated pads over ptys with noise, corrupt frames, drops and replugs.

Oracle: the emulators' own account of what they sent intact; every such frame must be in
the CSVs with its values, nothing else may be, and every bad frame must be counted.
"""

import io
import threading

import numpy as np
import pytest

from touchwild.capture import protocol as p
from touchwild.capture.capture_log import LOG_FILE, read_capture_log
from touchwild.capture.emulator import EmulatorConfig, PadEmulator
from touchwild.capture.patterns import ramp
from touchwild.capture.recorder import RecordConfig, record
from touchwild.formats.tactile_csv import read_tactile_csv

FAULTS = dict(
    rate_hz=150.0,
    pattern="ramp",
    noise_prob=0.15,
    corrupt_prob=0.05,
    drop_prob=0.05,
    truncate_prob=0.04,
    version_prob=0.03,
    disconnect_every_s=1.4,
    disconnect_for_s=0.4,
    duration_s=4.2,
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    configs = {
        "left": EmulatorConfig(
            pad_id=0, seed=1, start_device_us=2**32 - 1_500_000, **FAULTS
        ),  # wraps at 1.5 s
        "right": EmulatorConfig(pad_id=1, seed=2, drift_ppm=500.0, reset_on_reconnect=True, **FAULTS),
    }
    emulators = {side: PadEmulator(cfg, root / f"pad-{side}") for side, cfg in configs.items()}
    stop = threading.Event()
    threads = [threading.Thread(target=e.run, args=(stop,)) for e in emulators.values()]
    for t in threads:
        t.start()
    status = io.StringIO()
    try:
        final = record(
            RecordConfig(
                root / "session",
                {s: str(e.link) for s, e in emulators.items()},
                duration_s=5.0,
                status_interval_s=0.1,
            ),
            status_stream=status,
        )
    finally:
        stop.set()
        for t in threads:
            t.join()
    return root / "session", emulators, final, status.getvalue()


@pytest.mark.parametrize("side", ["left", "right"])
def test_every_good_frame_is_recorded_with_its_values(recording, side):
    session, emulators, final, _ = recording
    sent = emulators[side].counts
    log = read_tactile_csv(session / f"tactile_{side}.csv")
    assert log.report.rows_removed == 0
    got = list(zip(log.seq.tolist(), (log.device_time_us % 2**32).tolist()))
    assert got == sent.good  # the same frames, in the same order, on the pad's clock, nothing extra
    for row in (0, len(log) // 2, len(log) - 1):
        assert np.array_equal(log.values[row], ramp(int(log.seq[row]), 0.0, None))
    assert final[side]["rows_written"] == sent.sent_good > 50


@pytest.mark.parametrize("side", ["left", "right"])
def test_every_bad_frame_is_counted(recording, side):
    session, emulators, final, _ = recording
    sent, c = emulators[side].counts, final[side]
    assert min(sent.corrupted, sent.truncated, sent.wrong_version, sent.dropped, sent.noise_bytes) > 0
    assert sent.disconnects >= 2 and sent.torn == 0
    events = read_capture_log(session / LOG_FILE)
    mine = [e for e in events if e.get("pad") == side]
    # a partial frame fails its CRC once the next frame arrives, or is dropped whole at a disconnect
    assert c["crc_errors"] == sent.corrupted + sent.truncated - sent.truncated_cut_off
    assert (sum(e.get("partial_bytes", 0) > 0 for e in mine) > 0) == (sent.truncated_cut_off > 0)
    assert c["version_errors"] == sent.wrong_version
    assert c["skipped_bytes"] == sent.noise_bytes + sent.corrupted * p.FRAME_LEN + sent.truncated_bytes
    unplugs = sent.disconnects + 1  # the emulator's exit unplugs the pad once more
    assert c["disconnects"] == unplugs and c["connects"] == sent.disconnects + 1
    seq = read_tactile_csv(session / f"tactile_{side}.csv").seq
    step = np.diff(seq)
    assert c["drops"] == int((step[step > 0] - 1).sum())
    if not emulators[side].config.reset_on_reconnect:
        assert c["drops"] == int(seq[-1] - seq[0] + 1) - len(seq) >= sent.disconnects
    rejected = [e for e in mine if e["event"] == "rejected"]
    assert sum(e["crc_errors"] for e in rejected) == c["crc_errors"]
    assert sum(e["version_errors"] for e in rejected) == sent.wrong_version
    assert sum(e["missing"] for e in mine if e["event"] == "gap") == c["drops"]
    assert sum(e["event"] == "disconnect" for e in mine) == unplugs


def test_device_clock_unwrapped_per_power_cycle(recording):
    session, emulators, final, _ = recording
    left = read_tactile_csv(session / "tactile_left.csv").device_time_us
    right = read_tactile_csv(session / "tactile_right.csv")
    assert (np.diff(left) > 0).all() and left.max() > 2**32  # crossed the 32-bit wrap, over replugs
    assert final["left"]["resets"] == 0
    resets = emulators["right"].counts.disconnects  # each replug restarted the right pad
    assert final["right"]["resets"] == resets
    back = np.diff(right.device_time_us) < 0
    assert back.sum() == resets and np.array_equal(back, np.diff(right.seq) < 0)


def test_status_line_and_log_bracket_the_run(recording):
    session, _, final, status = recording
    assert "L up" in status and "R " in status and "crc" in status and "DOWN" in status
    events = read_capture_log(session / LOG_FILE)
    assert events[0]["event"] == "start" and events[-1]["event"] == "stop"
    assert events[-1]["counters"] == final


def test_swapped_pad_is_flagged_and_still_recorded(tmp_path):
    emulator = PadEmulator(
        EmulatorConfig(pad_id=1, rate_hz=100.0, pattern="zeros", duration_s=1.0), tmp_path / "pad"
    )
    stop = threading.Event()
    thread = threading.Thread(target=emulator.run, args=(stop,))
    thread.start()
    try:
        final = record(
            RecordConfig(tmp_path / "s", {"left": str(emulator.link)}, duration_s=1.6, status_interval_s=0.1),
            status_stream=None,
        )
    finally:
        stop.set()
        thread.join()
    assert (
        final["left"]["pad_id_mismatches"] == final["left"]["rows_written"] == emulator.counts.sent_good > 0
    )
    events = read_capture_log(tmp_path / "s" / LOG_FILE)
    assert [e["expected"] for e in events if e["event"] == "pad_id_mismatch"] == [0]  # logged once
