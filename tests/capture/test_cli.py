"""The CLI end to end: session new, emulate + record as processes, SIGKILL, a torn tail, Ctrl-C;
qr-clock and bench capture."""

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from touchwild.capture.capture_log import LOG_FILE, read_capture_log
from touchwild.formats.session import read_session_meta
from touchwild.formats.tactile_csv import read_tactile_csv

CLI = [sys.executable, "-m", "touchwild.pipeline.cli", "capture"]


def _default_signals() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, *args], preexec_fn=_default_signals, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _wait_rows(path: Path, rows: int, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.is_file() and path.read_bytes().count(b"\n") > rows:
            return
        time.sleep(0.05)
    raise TimeoutError(f"{path} did not reach {rows} rows")


@pytest.mark.parametrize(
    "option, value",
    [
        ("--session-id", "../../x"),
        ("--left-sensor", "../../x"),
        ("--right-sensor", "a/b"),
        ("--gripper", ".."),
    ],
)
def test_session_new_refuses_an_id_that_is_a_path_and_writes_nothing(tmp_path, option, value):
    from click.testing import CliRunner

    from touchwild.pipeline.cli import main

    root = tmp_path / "a" / "b" / "raw"
    args = {"--session-id": "s1", "--left-sensor": "L", "--right-sensor": "R", "--gripper": "g"} | {
        option: value
    }
    result = CliRunner().invoke(
        main,
        ["capture", "session", "new", "--root", str(root), "--task", "t", "--environment", "e"]
        + [x for pair in args.items() for x in pair],
    )
    assert (
        result.exit_code == 2 and "not a valid id" in result.output and option.split("-")[-1] in result.output
    )
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def test_session_new_writes_a_valid_session_yaml(tmp_path):
    out = subprocess.run(
        [
            *CLI,
            "session",
            "new",
            "--root",
            str(tmp_path),
            "--session-id",
            "s1",
            "--task",
            "cup",
            "--environment",
            "lab",
            "--gripper",
            "g1",
            "--left-sensor",
            "L7",
            "--right-sensor",
            "R7",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    assert out.stdout.strip() == str(tmp_path / "s1")
    meta = read_session_meta(tmp_path / "s1")
    assert (meta.task, meta.sensors.left, meta.sensors.right) == ("cup", "L7", "R7")
    again = subprocess.run(
        [
            *CLI,
            "session",
            "new",
            "--root",
            str(tmp_path),
            "--session-id",
            "s1",
            "--task",
            "x",
            "--environment",
            "y",
            "--gripper",
            "z",
            "--left-sensor",
            "a",
            "--right-sensor",
            "b",
        ],
        capture_output=True,
        text=True,
    )
    assert again.returncode != 0 and "exists" in again.stderr


@pytest.mark.slow
def test_kill_torn_tail_and_clean_restart(tmp_path):
    link, session, summary = tmp_path / "pad-left", tmp_path / "session", tmp_path / "sent.json"
    csv = session / "tactile_left.csv"
    emulator = _start(
        "emulate", "--left", str(link), "--rate-hz", "100", "--pattern", "ramp", "--summary", str(summary)
    )
    try:
        recorder = _start("record", "--left", str(link), "--session", str(session))
        try:
            _wait_rows(csv, 50)
        finally:
            os.kill(recorder.pid, signal.SIGKILL)
            recorder.wait(timeout=10)
        killed = read_tactile_csv(csv)
        assert len(killed) >= 50 and killed.report.rows_removed == 0  # each batch was written whole
        data = csv.read_bytes()
        csv.write_bytes(data[:-500])  # a power cut part way through the last row
        torn = read_tactile_csv(csv)
        assert torn.report.torn_last_line and len(torn) == len(killed) - 1

        recorder = _start("record", "--left", str(link), "--session", str(session))
        _wait_rows(csv, len(killed) + 50)
        os.kill(recorder.pid, signal.SIGINT)  # Ctrl-C
        _, stderr = recorder.communicate(timeout=20)
        assert recorder.returncode == 0, stderr
    finally:
        os.kill(emulator.pid, signal.SIGINT)
        emulator.communicate(timeout=20)
    final = read_tactile_csv(csv)
    assert final.report.garbage_rows == 1 and not final.report.torn_last_line  # the torn row, closed off
    assert len(final) >= len(torn) + 50
    sent = {seq for seq, _ in json.loads(summary.read_text())["left"]["good"]}
    assert set(final.seq.tolist()) <= sent
    events = [e["event"] for e in read_capture_log(session / LOG_FILE)]
    assert {"torn_tail_closed", "interrupted"} <= set(events) and events[-1] == "stop"
    assert events.count("start") == 2


def test_qr_clock_command_serves_the_host_clock_and_stops_on_sigterm():
    server = _start("qr-clock", "--port", "0")
    try:
        url = server.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:")
        before = time.time_ns()
        with urllib.request.urlopen(url + "now", timeout=5) as reply:
            now = int(json.loads(reply.read())["host_time_ns"])
        assert before <= now <= time.time_ns()
        with urllib.request.urlopen(url, timeout=5) as reply:
            assert b"encodeQr" in reply.read()
    finally:
        os.kill(server.pid, signal.SIGTERM)
        server.communicate(timeout=10)
    assert server.returncode == 0


@pytest.mark.slow
def test_bench_capture_prints_computed_and_measured_rates():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "touchwild.pipeline.cli",
            "bench",
            "capture",
            "--frames",
            "200",
            "--seconds",
            "1",
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    assert "computed max pad rate           403.2 Hz" in out
    measured = float(out.split("measured on the emulator")[1].split("Hz")[0])
    assert 0 < measured <= 403.2 * 1.01  # the emulator cannot beat the wire it emulates
