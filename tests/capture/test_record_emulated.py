"""Record two emulated pads over ptys with noise, corrupt frames, drops and replugs.

Oracle: the emulators' own account of what they sent intact; every such frame must be in
the CSVs with its values, nothing else may be, and every bad frame must be counted.

Nothing here waits on the clock: each emulator unplugs only once the recorder has read every
byte it sent (`drained`), and the recording stops once each reader has seen its pad's last
unplug (a fixed record duration and a quiet pause lost frames when a reader stalled).
"""

import io
import threading
import time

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
    send_timeout_s=30.0,  # a reader stalled by fsync on a busy disk is slow, not gone
)


def _wait_until(condition, what: str, timeout_s: float = 60.0, state=lambda: "") -> None:
    """Wait for an event another thread brings about (the timeout only bounds a broken run)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} did not happen within {timeout_s} s; {state()}")
        time.sleep(0.01)


def _record_emulated(session, configs: dict, root, status=None, asked: threading.Event | None = None):
    """Run emulators for `configs` (side -> EmulatorConfig, each with a duration) into a recorder
    until each pad has run its course and its reader has seen it unplug; returns (emulators, final).
    `asked` is set when an emulator first waits for its reader before an unplug."""
    readers: dict = {}

    def drained(side):  # the host read every byte this pad sent
        def check(sent: int) -> bool:
            if asked is not None:
                asked.set()
            return side in readers and readers[side].decoder.stats.bytes_in >= sent

        return check

    emulators = {side: PadEmulator(cfg, root / f"pad-{side}", drained(side)) for side, cfg in configs.items()}
    stop_recording, stop_emulators, final = threading.Event(), threading.Event(), {}
    config = RecordConfig(session, {s: str(e.link) for s, e in emulators.items()}, status_interval_s=0.1)
    recorder = threading.Thread(
        target=lambda: final.update(record(config, stop_recording, status_stream=status, readers=readers))
    )
    threads = [threading.Thread(target=e.run, args=(stop_emulators,)) for e in emulators.values()]
    recorder.start()
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        unplugged = lambda: all(
            readers[s].link.disconnects == e.counts.host_unplugs for s, e in emulators.items()
        )
        state = lambda: {
            s: {
                "reader": readers[s].counters(),
                "error": repr(readers[s].error),
                "emulator": {k: v for k, v in vars(e.counts).items() if k != "good"},
            }
            for s, e in emulators.items()
        }
        _wait_until(unplugged, "every reader seeing its pad's last unplug", state=state)
    finally:
        stop_emulators.set()
        stop_recording.set()
        recorder.join()
    return emulators, final


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    configs = {
        "left": EmulatorConfig(
            pad_id=0, seed=1, start_device_us=2**32 - 1_500_000, **FAULTS
        ),  # wraps at 1.5 s
        "right": EmulatorConfig(pad_id=1, seed=2, drift_ppm=500.0, reset_on_reconnect=True, **FAULTS),
    }
    status = io.StringIO()
    emulators, final = _record_emulated(root / "session", configs, root, status)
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
    # every unplug while the recorder held the port, the emulator's exit included; a reader held up
    # through a whole connection (a loaded machine) sees fewer than were scheduled
    unplugs = sent.host_unplugs
    assert sent.disconnects + 1 >= unplugs >= 2
    assert c["disconnects"] == unplugs and c["connects"] == unplugs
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
    resets = emulators["right"].counts.host_unplugs - 1  # each replug the recorder saw restarted it
    assert final["right"]["resets"] == resets
    back = np.diff(right.device_time_us) < 0
    assert back.sum() == resets and np.array_equal(back, np.diff(right.seq) < 0)


def test_status_line_and_log_bracket_the_run(recording):
    session, _, final, status = recording
    assert "L up" in status and "R " in status and "crc" in status and "DOWN" in status
    events = read_capture_log(session / LOG_FILE)
    assert events[0]["event"] == "start" and events[-1]["event"] == "stop"
    assert events[-1]["counters"] == final


def test_a_reader_stalled_across_an_unplug_loses_no_frame(tmp_path, monkeypatch):
    """The flake's cause, made to happen on purpose: the reader stalls (a slow fsync) while the
    emulator's last frames before an unplug are still in the pty; destroying the pty then threw
    them away. Now the unplug waits until the reader has read every byte."""
    import touchwild.capture.csv_appender as appender

    config = EmulatorConfig(
        rate_hz=150.0,
        pattern="ramp",
        disconnect_every_s=0.8,
        disconnect_for_s=0.3,
        duration_s=1.2,
        send_timeout_s=30.0,
    )
    asked, emulators, real_fsync, stalled = threading.Event(), {}, appender.os.fsync, []

    def slow_fsync(fd):
        if not stalled and emulators and emulators["left"].counts.sent_good >= 20:
            stalled.append(True)  # stall until the emulator is unplugging: it waits for us, or has unplugged
            _wait_until(lambda: asked.is_set() or not emulators["left"].linked.is_set(), "the unplug")
        real_fsync(fd)

    monkeypatch.setattr(appender.os, "fsync", slow_fsync)
    original_init = PadEmulator.__init__

    def remember(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        emulators["left"] = self

    monkeypatch.setattr(PadEmulator, "__init__", remember)
    _, final = _record_emulated(tmp_path / "s", {"left": config}, tmp_path, asked=asked)
    sent = emulators["left"].counts
    log = read_tactile_csv(tmp_path / "s" / "tactile_left.csv")
    assert stalled and sent.disconnects >= 1 and sent.torn == 0
    assert list(zip(log.seq.tolist(), log.device_time_us.tolist())) == sent.good
    assert final["left"]["rows_written"] == sent.sent_good


def test_swapped_pad_is_flagged_and_still_recorded(tmp_path):
    config = EmulatorConfig(pad_id=1, rate_hz=100.0, pattern="zeros", duration_s=1.0, send_timeout_s=30.0)
    emulators, final = _record_emulated(tmp_path / "s", {"left": config}, tmp_path)
    emulator = emulators["left"]
    assert (
        final["left"]["pad_id_mismatches"] == final["left"]["rows_written"] == emulator.counts.sent_good > 0
    )
    events = read_capture_log(tmp_path / "s" / LOG_FILE)
    assert [e["expected"] for e in events if e["event"] == "pad_id_mismatch"] == [0]  # logged once
