"""The capture log: one JSON object a line (``capture_log.jsonl`` beside the CSVs).

Every connect, disconnect, gap, reset, rejected frame and a periodic counter snapshot
goes here, each stamped with the host clock, and is flushed at once; readers skip a torn
last line.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

LOG_FILE = "capture_log.jsonl"


class CaptureLog:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - kept open until close()
        self._lock = threading.Lock()
        if self._file.tell() > 0:
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    self._file.write("\n")

    def event(self, event: str, pad: str | None = None, **fields) -> None:
        record = {"host_time_ns": time.time_ns(), "event": event, **({"pad": pad} if pad else {}), **fields}
        line = json.dumps(record, default=str) + "\n"
        with self._lock:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        with self._lock:
            self._file.close()


def read_capture_log(path: Path) -> list[dict]:
    """The events of a capture log, in order; a line that is not JSON (torn by a power cut)
    becomes an ``unreadable_line`` event with its line number."""
    events = []
    for number, line in enumerate(Path(path).read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            events.append({"event": "unreadable_line", "line": number})
    return events
