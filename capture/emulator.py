"""Pad emulator: streams frames as the firmware does over a pseudo-terminal.

The slave side of a pty plays the pad's serial port, reached through a stable symlink
(``link``), as a udev name would be. Like the firmware, the emulator scans on a fixed
schedule whether or not anyone listens, and only sends while a host holds the port open
(the pty master's hang-up flag stands in for USB DTR), so frames made meanwhile are seq gaps.
Faults are drawn from one seeded generator: noise bursts between frames, a flipped payload
bit, partial frames, frames of a newer protocol version, dropped frames, and disconnects (the
pty is destroyed and a new one linked after a pause).

Destroying a pty discards what its reader has not read yet. A caller that must account for
every byte (a test) passes `drained`: before each unplug the emulator waits until
`drained(bytes_sent)` says the host has read everything sent so far, instead of trusting that a
quiet pause was long enough for a reader that may be stalled (fsync, a loaded machine).
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from touchwild.capture import protocol as p
from touchwild.capture.patterns import PATTERNS, Pattern

QUIET_BEFORE_DISCONNECT_S = 0.3  # let the reader drain what is in flight before the pty goes
DRAIN_TIMEOUT_S = 30.0  # the longest an unplug waits for `drained` (a host that stopped reading)


@dataclass(frozen=True)
class EmulatorConfig:
    pad_id: int = 0
    rate_hz: float = 23.0  # 0: as fast as the wire (baud) allows
    pattern: str = "press"
    drift_ppm: float = 0.0  # the pad clock runs this much fast (+) or slow (-)
    start_device_us: int = 0  # e.g. 2**32 - 10**6 to exercise the 32-bit wrap
    baud: int = 0  # 0: no wire pacing; else bytes leave at baud / 10 per second (8N1)
    tx_queue_frames: int = 4  # frames the link buffers (~2 KB, as a USB-serial bridge), absorbing our jitter
    noise_prob: float = 0.0  # chance of a burst of random bytes before a frame
    noise_max_bytes: int = 64
    corrupt_prob: float = 0.0  # chance of one flipped payload bit
    drop_prob: float = 0.0  # chance a frame is made but never sent
    truncate_prob: float = 0.0  # chance only the first part of a frame goes out (a partial frame)
    version_prob: float = 0.0  # chance a frame goes out as protocol version 2 (a newer firmware)
    disconnect_every_s: float = 0.0  # 0: never
    disconnect_for_s: float = 1.0
    reset_on_reconnect: bool = False  # a USB-powered pad restarts (seq and clock from 0)
    host_ready_s: float = 0.05  # after the host opens the port, before frames flow
    send_timeout_s: float = 0.5  # a frame the host does not take within this is torn (host gone)
    seed: int = 0
    duration_s: float | None = None
    max_frames: int | None = None

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"unknown pattern {self.pattern!r}; choose one of {sorted(PATTERNS)}")
        if self.rate_hz <= 0 and self.baud <= 0:
            raise ValueError("rate_hz 0 (as fast as possible) needs a baud to pace the wire")


@dataclass
class EmulatorCounts:
    made: int = 0
    sent_good: int = 0
    corrupted: int = 0
    truncated: int = 0
    truncated_bytes: int = 0  # what the partial frames did send
    truncated_cut_off: int = 0  # partial frames the link lost before enough bytes followed to fail their CRC
    wrong_version: int = 0
    dropped: int = 0
    unsent_no_host: int = 0  # port closed, or the link down (as a pad whose USB is unplugged)
    torn: int = 0  # a frame cut short because the host stopped reading
    noise_bytes: int = 0
    disconnects: int = 0  # scheduled unplugs (the last one, at the end of the run, not counted)
    host_unplugs: int = 0  # every unplug, the last included, while a host held the port: the host saw each
    good: list[tuple[int, int]] = field(default_factory=list)  # (seq, device_time_us) sent intact


class PadEmulator:
    def __init__(
        self,
        config: EmulatorConfig,
        link: Path,
        drained: Callable[[int], bool] | None = None,
        pattern: Pattern | None = None,
    ) -> None:
        self.config, self.link = config, Path(link)
        # what the pad reads: `config.pattern`'s, or a caller's (a simulated world's pad, for deployment)
        self.pattern = pattern or PATTERNS[config.pattern]
        self.drained = drained  # (bytes sent so far) -> has the host read them all? (see module doc)
        self.bytes_sent = 0  # over every connection
        self.counts = EmulatorCounts()
        self.linked = threading.Event()  # set while a pty is linked
        self._fd = -1
        self._ready_since: float | None = None
        self._pending_truncated: list[
            int
        ] = []  # bytes each partial frame still needs before its CRC is checked

    def run(self, stop: threading.Event) -> EmulatorCounts:
        cfg, c = self.config, self.counts
        rng = np.random.default_rng(cfg.seed)
        self._open_link()
        began = clock0 = sched0 = wire_free = time.monotonic()
        k, seq, start_us = 0, 0, cfg.start_device_us
        every = cfg.disconnect_every_s if cfg.disconnect_every_s > 0 else float("inf")
        next_disconnect, down_until = began + every, None
        try:
            while not stop.is_set():
                now = time.monotonic()
                if (cfg.duration_s is not None and now - began >= cfg.duration_s) or (
                    cfg.max_frames is not None and c.made >= cfg.max_frames
                ):
                    time.sleep(QUIET_BEFORE_DISCONNECT_S)  # the host reads what is in flight
                    break
                if down_until is None and now >= next_disconnect:
                    self._close_link()
                    c.disconnects += 1
                    down_until = now + cfg.disconnect_for_s
                elif down_until is not None and now >= down_until:
                    self._open_link()
                    down_until, next_disconnect = None, now + every
                    if cfg.reset_on_reconnect:
                        clock0 = sched0 = now
                        k, seq, start_us = 0, 0, 0
                due = sched0 + k / cfg.rate_hz if cfg.rate_hz > 0 else now
                t = max(due, wire_free)
                if t > now:
                    stop.wait(min(t - now, 0.05))
                    continue
                if cfg.rate_hz > 0 and now - due > 1.0 / cfg.rate_hz:  # fell behind: resync, as the firmware
                    sched0, k = now, 0
                k += 1
                frame_seq, seq = seq, seq + 1
                c.made += 1
                device_us = start_us + round((now - clock0) * 1e6 * (1 + cfg.drift_ppm * 1e-6))
                values = self.pattern(frame_seq, now - clock0, rng)  # (12, 32)
                if cfg.baud > 0:  # the wire idles only when the transmit queue ran dry
                    wire_s = (
                        p.FRAME_LEN * p.WIRE_BITS_PER_BYTE / cfg.baud
                    )  # made frames pace the pad, sent or not
                    wire_free = max(wire_free, now - cfg.tx_queue_frames * wire_s) + wire_s
                quiet = down_until is not None or now >= next_disconnect - QUIET_BEFORE_DISCONNECT_S
                sent = self._emit(
                    frame_seq, device_us, values, rng, ready=not quiet and self._host_ready(now)
                )
                if cfg.baud > 0:
                    wire_free += (sent - p.FRAME_LEN) * p.WIRE_BITS_PER_BYTE / cfg.baud if sent else 0.0
        finally:
            self._close_link()
        return c

    def _emit(
        self, seq: int, device_us: int, values: np.ndarray, rng: np.random.Generator, ready: bool
    ) -> int:
        """Apply the drawn faults to one frame and send it; returns the bytes sent (0: none)."""
        cfg, c = self.config, self.counts
        draw = rng.random(6)  # the same draws whatever happens, so a seed fixes the whole run
        noise = rng.integers(0, 256, int(rng.integers(1, cfg.noise_max_bytes + 1)), dtype=np.uint8)
        flip_at = int(rng.integers(p.HEADER_LEN, p.HEADER_LEN + p.PAYLOAD_LEN))
        cut_at = int(rng.integers(p.HEADER_LEN, p.FRAME_LEN))  # a partial frame keeps its whole header
        if not ready:
            c.unsent_no_host += 1
            return 0
        if draw[0] < cfg.drop_prob:
            c.dropped += 1
            return 0
        kind = "good"
        if draw[4] < cfg.version_prob:
            kind = "version"
            data = bytearray(p.encode_frame(cfg.pad_id, seq, device_us, values, version=2))
        else:
            data = bytearray(p.encode_frame(cfg.pad_id, seq, device_us, values))
            if draw[1] < cfg.corrupt_prob:
                kind = "corrupt"
                data[flip_at] ^= 1 << int(draw[3] * 8)
            elif draw[5] < cfg.truncate_prob:
                kind = "truncated"
                del data[cut_at:]
        if draw[2] < cfg.noise_prob:
            data[:0] = noise.tobytes()
            c.noise_bytes += len(noise)
        if not self._send(bytes(data), cfg.send_timeout_s):
            return 0
        # a partial frame fails its CRC at the receiver once a whole frame's length has arrived from its
        # start on this connection (a following partial frame may not bring enough); else the link cuts it off
        self._pending_truncated = [need - len(data) for need in self._pending_truncated if need > len(data)]
        if kind == "truncated":
            self._pending_truncated.append(p.FRAME_LEN - cut_at)
        if kind == "good":
            c.sent_good += 1
            c.good.append((seq, device_us & 0xFFFFFFFF))
        elif kind == "corrupt":
            c.corrupted += 1
        elif kind == "truncated":
            c.truncated += 1
            c.truncated_bytes += cut_at
        else:
            c.wrong_version += 1
        return len(data)

    def _open_link(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        os.close(slave)  # nobody holds the port now: the master reports a hang-up until a host opens it
        os.set_blocking(master, False)
        self._fd, self._ready_since = master, None
        tmp = self.link.with_name(f".{self.link.name}.tmp")
        tmp.unlink(missing_ok=True)
        os.symlink(name, tmp)
        os.replace(tmp, self.link)
        self.linked.set()

    def _close_link(self) -> None:
        if self._fd >= 0 and self.drained is not None:
            deadline = time.monotonic() + DRAIN_TIMEOUT_S
            while not self.drained(self.bytes_sent) and time.monotonic() < deadline:
                time.sleep(0.005)
        if self._fd >= 0 and self._host_holds_port():  # a host that never opened this pty sees nothing
            self.counts.host_unplugs += 1
        if self._fd >= 0:
            self.counts.truncated_cut_off += len(self._pending_truncated)
            self._pending_truncated = []
            self.linked.clear()
            self.link.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = -1

    def _host_holds_port(self) -> bool:
        poller = select.poll()
        poller.register(self._fd, select.POLLOUT)
        events = poller.poll(0)
        return bool(events) and not events[0][1] & select.POLLHUP

    def _host_ready(self, now: float) -> bool:
        poller = select.poll()
        poller.register(self._fd, select.POLLOUT)
        events = poller.poll(0)
        if not events or events[0][1] & select.POLLHUP:
            self._ready_since = None
            return False
        if self._ready_since is None:
            self._ready_since = now
        return now - self._ready_since >= self.config.host_ready_s

    def _send(self, data: bytes, timeout_s: float = 0.5) -> bool:
        """Write a whole frame; False (and counted) if the host stopped reading part way."""
        view = memoryview(data)
        deadline = time.monotonic() + timeout_s
        while view:
            try:
                written = os.write(self._fd, view)
                self.bytes_sent += written
                view = view[written:]
            except BlockingIOError:
                if time.monotonic() > deadline:
                    self.counts.torn += 1
                    return False
                select.select([], [self._fd], [], 0.01)
            except OSError:  # the host side went away mid-frame
                self.counts.torn += 1
                return False
        return True
