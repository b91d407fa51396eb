"""The two pads, live, through the recorder's own serial reader (`touchwild.capture.pad_reader`).

Each pad's reader thread decodes its port, checks continuity and writes every frame to the
deployment's session folder (`tactile_left.csv` / `tactile_right.csv`, the raw format, through
the recorder's crash-safe appender) and, through :class:`PadTap`, to a :class:`Stream` that the
loop reads the newest frame from, stamped with its host arrival time minus the pad latency. A
pad unplugged mid-run is what the recorder handles: the reader logs the disconnect in
`capture_log.jsonl` and reopens the port; meanwhile the stream goes stale and the safety monitor
stops the robot. :func:`emulated_ports` serves pads on pseudo-terminals (the recorder's emulator),
reading a simulated world's pads, so `--robot sim` goes through the same serial path.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from touchwild.capture.capture_log import CaptureLog
from touchwild.capture.csv_appender import TactileCsvAppender
from touchwild.capture.emulator import EmulatorConfig, PadEmulator
from touchwild.capture.pad_reader import PadReader, PadReaderConfig
from touchwild.capture.recorder import PAD_IDS
from touchwild.formats.session import CAPTURE_LOG_FILE, PAD_FILES
from touchwild.pipeline.deploy.streams import Stream

SIDES = ("left", "right")


class PadTap(TactileCsvAppender):
    """The recorder's appender, which also hands each frame to a stream."""

    def __init__(self, path: Path, stream: Stream, latency_ns: int) -> None:
        super().__init__(path, fsync=True)
        self.stream, self.latency_ns = stream, latency_ns

    def append(self, rows: list[tuple[int, int, int, np.ndarray]]) -> None:
        super().append(rows)
        for host_time_ns, _, _, values in rows:  # values (12, 32) counts
            self.stream.push(host_time_ns - self.latency_ns, values)


class Pads:
    """Both pads' readers, writing into `session_dir`; `streams[side]` holds the newest frames."""

    def __init__(self, session_dir: Path, ports: dict[str, str], latency_ms: float):
        self.stop = threading.Event()
        self.log = CaptureLog(Path(session_dir) / CAPTURE_LOG_FILE)
        self.streams = {side: Stream(f"pad {side} ({ports[side]})") for side in SIDES}
        self.ports = ports
        self.writers, self.readers = {}, {}
        for side in SIDES:
            path = Path(session_dir) / PAD_FILES[side]
            self.writers[side] = PadTap(path, self.streams[side], int(round(latency_ms * 1e6)))
            config = PadReaderConfig(side, ports[side], expected_pad_id=PAD_IDS[side])
            self.readers[side] = PadReader(config, self.writers[side], self.log, self.stop)

    def start(self) -> None:
        self.log.event("start", ports=self.ports)
        for reader in self.readers.values():
            reader.start()

    def state(self, side: str) -> str:
        """A word on the pad's link for a message: connected, or why not."""
        reader = self.readers[side]
        if reader.error is not None:
            return f"its reader failed ({reader.error!r})"
        if reader.connected:
            return "connected"
        if reader.link.connects == 0:
            return f"port {self.ports[side]} never opened (is the pad plugged in, the path right?)"
        return f"port {self.ports[side]} disconnected ({reader.link.disconnects} disconnects)"

    def close(self) -> None:
        self.stop.set()
        for reader in self.readers.values():
            if reader.is_alive():
                reader.join(timeout=5.0)
        for writer in self.writers.values():
            writer.close()
        self.log.event("stop", counters={side: r.counters() for side, r in self.readers.items()})
        self.log.close()


def emulated_ports(
    folder: Path, read: Callable[[str], np.ndarray], stop: threading.Event, rate_hz: float = 23.0
) -> dict[str, str]:
    """Two emulated pads on pseudo-terminals linked in `folder`, each streaming `read(side)` (12, 32)
    counts at the pads' rate until `stop`; returns each side's port."""
    ports = {}
    for side in SIDES:
        link = Path(folder) / f"pad-{side}"
        config = EmulatorConfig(pad_id=PAD_IDS[side], rate_hz=rate_hz)
        emulator = PadEmulator(config, link, pattern=lambda index, t_s, rng, side=side: read(side))
        threading.Thread(target=emulator.run, args=(stop,), name=f"emulator-{side}", daemon=True).start()
        if not emulator.linked.wait(5.0):
            raise RuntimeError(f"the emulated {side} pad did not come up at {link}")
        ports[side] = str(link)
    return ports
