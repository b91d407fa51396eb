"""The live status line: per pad, frame rate over the last interval and the bad-input counters."""

from __future__ import annotations


class StatusLine:
    """Turns successive counter snapshots {side: counters} into one line of text."""

    def __init__(self) -> None:
        self._last: dict[str, tuple[float, int]] = {}

    def format(self, now_s: float, counters: dict[str, dict[str, int]], connected: dict[str, bool]) -> str:
        parts = []
        for side, c in counters.items():
            t0, rows0 = self._last.get(side, (now_s, c["rows_written"]))
            rate_hz = (c["rows_written"] - rows0) / (now_s - t0) if now_s > t0 else 0.0
            self._last[side] = (now_s, c["rows_written"])
            link = "up" if connected[side] else "DOWN"
            parts.append(
                f"{side[0].upper()} {link} {rate_hz:5.1f} Hz {c['rows_written']} rows "
                f"drop {c['drops']} crc {c['crc_errors']} ver {c['version_errors']} "
                f"skip {c['skipped_bytes']} B reconn {max(0, c['connects'] - 1)}"
            )
        return " | ".join(parts)
