"""Record both pads of a session: one reader thread per pad, a status line, a capture log.

``record`` returns when ``duration_s`` has passed, when ``stop`` is set, or on Ctrl-C
(KeyboardInterrupt in the calling thread); either way every reader stops, every CSV is
fsynced and closed, and the final counters go to the log and the return value. A caller that
watches the readers while they run (a test waiting for an event) passes a dict as ``readers``.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from touchwild.capture.capture_log import LOG_FILE, CaptureLog
from touchwild.capture.csv_appender import TactileCsvAppender
from touchwild.capture.pad_reader import PadReader, PadReaderConfig
from touchwild.capture.status import StatusLine
from touchwild.formats.session import PAD_FILES, SESSION_FILE

PAD_IDS = {"left": 0, "right": 1}


@dataclass(frozen=True)
class RecordConfig:
    session_dir: Path
    ports: dict[str, str]  # side ("left"/"right") -> serial port path
    baud: int = 2_000_000
    fsync_every_batch: bool = True
    check_pad_ids: bool = True
    duration_s: float | None = None
    status_interval_s: float = 1.0
    log_interval_s: float = 10.0
    reconnect_interval_s: float = 0.2


def record(
    config: RecordConfig,
    stop: threading.Event | None = None,
    status_stream: TextIO | None = sys.stderr,
    readers: dict[str, PadReader] | None = None,
) -> dict[str, dict[str, int]]:
    unknown = set(config.ports) - set(PAD_FILES)
    if unknown or not config.ports:
        raise ValueError(f"pads must be some of {sorted(PAD_FILES)}, got {sorted(config.ports)}")
    session = Path(config.session_dir)
    session.mkdir(parents=True, exist_ok=True)
    stop = stop or threading.Event()
    log = CaptureLog(session / LOG_FILE)
    log.event(
        "start", ports=config.ports, baud=config.baud, has_session_yaml=(session / SESSION_FILE).is_file()
    )
    writers, readers = {}, readers if readers is not None else {}
    try:
        for side, port in config.ports.items():
            writers[side] = TactileCsvAppender(session / PAD_FILES[side], fsync=config.fsync_every_batch)
            if writers[side].repaired_torn_tail:
                log.event("torn_tail_closed", side, path=str(writers[side].path))
            reader_cfg = PadReaderConfig(
                side,
                port,
                config.baud,
                PAD_IDS[side] if config.check_pad_ids else None,
                reconnect_interval_s=config.reconnect_interval_s,
            )
            readers[side] = PadReader(reader_cfg, writers[side], log, stop)
        for reader in readers.values():
            reader.start()
        _supervise(config, readers, log, stop, status_stream)
    finally:
        stop.set()
        for reader in readers.values():
            reader.join(timeout=5.0)
        for writer in writers.values():
            writer.close()
        final = {side: r.counters() for side, r in readers.items()}
        log.event("stop", counters=final)
        log.close()
    errors = {side: r.error for side, r in readers.items() if r.error is not None}
    if errors:
        raise RuntimeError(f"pad reader failed: {errors}; see {session / LOG_FILE}")
    return final


def _supervise(
    config: RecordConfig,
    readers: dict[str, PadReader],
    log: CaptureLog,
    stop: threading.Event,
    status_stream: TextIO | None,
) -> None:
    start = last_log = time.monotonic()
    status = StatusLine()
    try:
        while not stop.wait(config.status_interval_s):
            now = time.monotonic()
            counters = {side: r.counters() for side, r in readers.items()}
            line = status.format(now, counters, {side: r.connected for side, r in readers.items()})
            if status_stream is not None:
                status_stream.write("\r" + line)
                status_stream.flush()
            if now - last_log >= config.log_interval_s:
                log.event("status", counters=counters)
                last_log = now
            if any(r.error for r in readers.values()):
                return
            if config.duration_s is not None and now - start >= config.duration_s:
                return
    except KeyboardInterrupt:
        log.event("interrupted")
    finally:
        if status_stream is not None:
            status_stream.write("\n")
