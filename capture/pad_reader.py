"""One pad's reading thread: serial port -> decoder -> continuity -> CSV, with reconnects.

The port is opened by path (a udev name such as /dev/touchwild-pad-left survives replugs);
when it vanishes or errors the reader flushes the partial frame, logs the disconnect and
retries the path until the pad is back. Each read takes what the port holds (at least one
byte), so a frame's host stamp is the time its last byte was read, not a timeout later.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import serial

from touchwild.capture.capture_log import CaptureLog
from touchwild.capture.continuity import PadContinuity, Verdict
from touchwild.capture.csv_appender import TactileCsvAppender
from touchwild.capture.decoder import FrameDecoder, Received


@dataclass(frozen=True)
class PadReaderConfig:
    side: str  # "left" or "right"
    port: str
    baud: int = 2_000_000
    expected_pad_id: int | None = None
    read_timeout_s: float = 0.1
    reconnect_interval_s: float = 0.2


@dataclass
class LinkStats:
    connects: int = 0
    disconnects: int = 0
    pad_id_mismatches: int = 0
    partial_bytes: int = 0  # of unfinished frames, dropped at a disconnect or at the stop


class PadReader(threading.Thread):
    """Reads one pad until ``stop`` is set; counters are readable while it runs."""

    def __init__(
        self, config: PadReaderConfig, writer: TactileCsvAppender, log: CaptureLog, stop: threading.Event
    ) -> None:
        super().__init__(name=f"pad-{config.side}", daemon=True)
        self.config, self.writer, self.log, self.stop = config, writer, log, stop
        self.decoder = FrameDecoder()
        self.continuity = PadContinuity()
        self.link = LinkStats()
        self.connected = False
        self.error: BaseException | None = None
        self._logged_waiting = False

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                port = self._open()
                if port is not None:
                    self._read(port)
        except BaseException as error:  # reported by the recorder, which then stops
            self.error = error
            self.log.event("reader_crash", self.config.side, error=repr(error))

    def _open(self) -> serial.Serial | None:
        cfg = self.config
        try:
            port = serial.Serial(cfg.port, cfg.baud, timeout=cfg.read_timeout_s, exclusive=True)
        except (serial.SerialException, OSError) as error:
            if not self._logged_waiting:
                self._logged_waiting = True
                self.log.event("waiting_for_port", cfg.side, port=cfg.port, error=str(error))
            self.stop.wait(cfg.reconnect_interval_s)
            return None
        self.link.connects += 1
        self.connected = True
        self._logged_waiting = False
        self.log.event("connect", cfg.side, port=cfg.port, connects=self.link.connects)
        return port

    def _read(self, port: serial.Serial) -> None:
        error = None
        try:
            while not self.stop.is_set():
                data = port.read(port.in_waiting or 1)
                if data:
                    before = self._rejections()
                    self._handle(self.decoder.feed(data, time.time_ns()))
                    self._log_rejections(before)
        except (serial.SerialException, OSError) as exc:
            error = exc
        finally:
            self.connected = False
            port.close()
        partial = self.decoder.flush()  # an unfinished frame cannot complete on a new connection
        self.link.partial_bytes += partial
        if error is not None:
            self.link.disconnects += 1
            self.log.event("disconnect", self.config.side, error=str(error), partial_bytes=partial)
        elif partial:
            self.log.event("partial_frame_at_stop", self.config.side, partial_bytes=partial)

    def _handle(self, received: list[Received]) -> None:
        rows = []
        side = self.config.side
        for item in received:
            f = item.frame
            step = self.continuity.step(f.seq, f.device_time_us, item.host_time_ns)
            if step.verdict is Verdict.DUPLICATE:
                self.log.event("duplicate", side, seq=f.seq)
                continue
            if step.verdict is Verdict.STALE:  # an old frame again: already written (or lost) once
                self.log.event("stale_frame", side, seq=f.seq, device_time_us=f.device_time_us)
                continue
            if step.verdict is Verdict.GAP:
                self.log.event("gap", side, seq=f.seq, missing=step.missing)
            elif step.verdict is Verdict.RESET:
                self.log.event("pad_reset", side, seq=f.seq, device_time_us=step.device_time_us)
            if self.config.expected_pad_id is not None and f.pad_id != self.config.expected_pad_id:
                self.link.pad_id_mismatches += 1
                if self.link.pad_id_mismatches == 1:
                    self.log.event(
                        "pad_id_mismatch",
                        side,
                        got=f.pad_id,
                        expected=self.config.expected_pad_id,
                        remedy="the cables may be swapped: check --left/--right or the udev names",
                    )
            rows.append((item.host_time_ns, step.device_time_us, f.seq, f.values))
        self.writer.append(rows)

    def _rejections(self) -> tuple[int, int, int]:
        s = self.decoder.stats
        return s.crc_errors, s.version_errors, s.false_syncs

    def _log_rejections(self, before: tuple[int, int, int]) -> None:
        after = self._rejections()
        if after != before:
            crc, version, false_sync = (a - b for a, b in zip(after, before))
            self.log.event(
                "rejected", self.config.side, crc_errors=crc, version_errors=version, false_syncs=false_sync
            )

    def counters(self) -> dict[str, int]:
        return {
            **self.decoder.stats.as_dict(),
            **self.continuity.stats.as_dict(),
            **vars(self.link),
            "rows_written": self.writer.rows_written,
        }
