"""Crash-safe appender for one pad's tactile CSV.

Rows go out with one ``os.write`` per batch on an ``O_APPEND`` descriptor, then ``fsync``, so
a power cut loses at most the batch being written (one frame, as the recorder writes each
read's frames as one batch) and leaves at worst a torn last line, which
``touchwild.formats.tactile_csv.read_tactile_csv`` detects and reports. An existing file is
appended to (a restarted recording goes on in the same session): its header is checked and
a torn tail is closed with a newline first, so the next row is never glued to it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from touchwild.formats.tactile_csv import TACTILE_HEADER, format_tactile_row

_HEADER_LINE = (",".join(TACTILE_HEADER) + "\n").encode()


class CsvAppendError(RuntimeError):
    """The target file cannot be appended to safely."""


class TactileCsvAppender:
    def __init__(self, path: Path, fsync: bool = True) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self.rows_written = 0
        self.repaired_torn_tail = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            self._prepare()
        except BaseException:
            os.close(self._fd)
            raise

    def _prepare(self) -> None:
        size = os.fstat(self._fd).st_size
        if size == 0:
            self._write(_HEADER_LINE)
            dir_fd = os.open(self.path.parent, os.O_RDONLY)  # make the new file's entry durable
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
            return
        with open(self.path, "rb") as f:
            first = f.readline()
            f.seek(-1, os.SEEK_END)
            last = f.read(1)
        if first != _HEADER_LINE:
            raise CsvAppendError(
                f"{self.path}: exists with a different header; record into a new "
                "session folder or move the file away"
            )
        if last != b"\n":
            self.repaired_torn_tail = True
            self._write(b"\n")

    def append(self, rows: list[tuple[int, int, int, np.ndarray]]) -> None:
        """Append (host_time_ns, device_time_us, seq, values (12, 32)) rows as one batch."""
        if rows:
            self._write("".join(format_tactile_row(*row) for row in rows).encode())
            self.rows_written += len(rows)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view) :]
        if self.fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = -1
