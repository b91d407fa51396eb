"""Streaming frame decoder: resync on the sync word, length bound, CRC, version check.

Bytes arrive in chunks, each stamped with the host clock when it was read; a frame takes
the stamp of the chunk that carried its last byte, even when a false sync made the
decoder wait for more data before it could accept the frame.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

from touchwild.capture import protocol as p


@dataclass
class DecoderStats:
    """What the decoder saw; every byte is in a good frame, a rejected frame or skipped."""

    bytes_in: int = 0
    frames: int = 0
    crc_errors: int = 0  # a version-1 header whose CRC failed
    version_errors: int = 0  # CRC valid, but a version or layout this decoder does not read
    false_syncs: int = 0  # a sync word whose header was implausible or whose CRC failed
    skipped_bytes: int = 0  # bytes outside accepted or version-rejected frames

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass(frozen=True)
class Received:
    """A good frame and the host clock (Unix epoch ns) when its last byte was read."""

    host_time_ns: int
    frame: p.Frame


class FrameDecoder:
    """Feed it byte chunks; it returns the good frames and counts everything else."""

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # absolute stream offset of self._buf[0]
        self._chunks: deque[tuple[int, int]] = deque()  # (absolute end offset, host_time_ns)

    @property
    def pending_bytes(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes, host_time_ns: int) -> list[Received]:
        if not data:
            return []
        self.stats.bytes_in += len(data)
        self._buf += data
        self._chunks.append((self._base + len(self._buf), host_time_ns))
        out: list[Received] = []
        pos = self._scan(out)
        del self._buf[:pos]
        self._base += pos
        return out

    def flush(self) -> int:
        """Discard a partial frame at a disconnect; returns how many bytes were dropped."""
        dropped = len(self._buf)
        self.stats.skipped_bytes += dropped
        self._base += dropped
        self._buf.clear()
        self._chunks.clear()
        return dropped

    def _scan(self, out: list[Received]) -> int:
        buf, stats = self._buf, self.stats
        pos, n = 0, len(buf)
        while True:
            i = buf.find(p.SYNC, pos)
            if i < 0:  # keep a trailing first sync byte: its partner may come next
                keep = 1 if n and buf[n - 1] == p.SYNC[0] else 0
                stats.skipped_bytes += max(0, n - keep - pos)
                return max(pos, n - keep)
            stats.skipped_bytes += i - pos
            pos = i
            if n - pos < p.HEADER_LEN:
                return pos
            _, version, pad_id, length, seq, t_us = p.HEADER.unpack_from(buf, pos)
            if length > p.MAX_PAYLOAD_LEN:
                pos = self._reject_sync(pos)
                continue
            end = pos + p.HEADER_LEN + length + p.CRC_LEN
            if end > n:
                return pos
            crc = int.from_bytes(buf[end - 2 : end], "little")
            if p.crc16(buf[pos + 2 : end - 2]) != crc:
                if version == p.VERSION and length == p.PAYLOAD_LEN:
                    stats.crc_errors += 1
                    stats.skipped_bytes += 1
                    pos += 1
                else:
                    pos = self._reject_sync(pos)
                continue
            if version != p.VERSION or length != p.PAYLOAD_LEN:
                stats.version_errors += 1
                pos = end
                continue
            values = p.unpack_values(buf[pos + p.HEADER_LEN : end - 2])
            stats.frames += 1
            out.append(Received(self._stamp(self._base + end), p.Frame(pad_id, seq, t_us, values)))
            pos = end

    def _reject_sync(self, pos: int) -> int:
        self.stats.false_syncs += 1
        self.stats.skipped_bytes += 1
        return pos + 1

    def _stamp(self, abs_end: int) -> int:
        while self._chunks[0][0] < abs_end:
            self._chunks.popleft()
        return self._chunks[0][1]
