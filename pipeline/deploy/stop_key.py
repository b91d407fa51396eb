"""The stop key: q, Esc or the space bar on the terminal that runs the deployment stops the robot."""

from __future__ import annotations

import os
import select
import termios
import threading
import tty
from collections.abc import Callable

KEYS = {b"q": "q", b"\x1b": "Esc", b" ": "space"}


class StopKey(threading.Thread):
    """Watches file descriptor `fd` (the terminal: put in cbreak mode while watched) until `done`."""

    def __init__(self, fd: int, on_key: Callable[[str], None], done: threading.Event) -> None:
        super().__init__(name="stop-key", daemon=True)
        self.fd, self.on_key, self.done = fd, on_key, done
        self._saved = None
        if os.isatty(fd):
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def run(self) -> None:
        try:
            while not self.done.is_set():
                ready, _, _ = select.select([self.fd], [], [], 0.05)
                if not ready:
                    continue
                key = os.read(self.fd, 1)
                if not key:  # end of input: no key can come
                    return
                if key in KEYS:
                    self.on_key(KEYS[key])
                    return
        finally:
            if self._saved is not None:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
