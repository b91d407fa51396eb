"""The newest samples of one live source, each stamped with its capture time on the host clock."""

from __future__ import annotations

import bisect
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Stamped:
    time_ns: int  # capture time, host clock (arrival minus the source's latency)
    value: Any
    index: int  # the source's own count of samples, from 0


class Stream:
    """A thread-safe ring of the last `keep` samples of one source (camera, a pad, the robot)."""

    def __init__(self, name: str, keep: int = 64) -> None:
        self.name = name
        self._samples: deque[Stamped] = deque(maxlen=keep)
        self._lock = threading.Lock()
        self._count = 0
        self.note = ""  # the source's last word on why it may have stopped (a disconnect, an end)

    def push(self, time_ns: int, value: Any) -> None:
        with self._lock:
            self._samples.append(Stamped(int(time_ns), value, self._count))
            self._count += 1

    @property
    def count(self) -> int:
        return self._count

    def newest(self) -> Stamped | None:
        with self._lock:
            return self._samples[-1] if self._samples else None

    def nearest(self, time_ns: int) -> Stamped | None:
        """The sample captured closest to `time_ns`."""
        with self._lock:
            samples = list(self._samples)
        if not samples:
            return None
        i = bisect.bisect_left([s.time_ns for s in samples], time_ns)
        around = samples[max(i - 1, 0) : i + 1]
        return min(around, key=lambda s: abs(s.time_ns - time_ns))

    def last(self, n: int) -> list[Stamped]:
        with self._lock:
            return list(self._samples)[-n:]

    def age_ns(self, now_ns: int) -> int | None:
        """How old the newest sample is at `now_ns` (None: nothing yet)."""
        newest = self.newest()
        return None if newest is None else now_ns - newest.time_ns
