"""Per-pad continuity: sequence gaps (drops), duplicates, pad resets, device clock unwrap.

The pad sends a 32-bit microsecond clock that wraps every 71.6 minutes; the tracker turns it
into an int64 that goes forward for as long as the pad stays powered, across reconnects.
Between two frames it adds the forward difference of the 32-bit values, plus whole wraps when
the host clock says more than one wrap passed (a long unplug). After a pad reset (the board
restarted) the pad's clock restarts too, and so does the unwrapped value: the CSV keeps the
pad's own clock, and seq and device time both going back mark the new power cycle for the clock
fit (as the simulator writes it).

A sequence number going back is a reset only if the pad's clock restarted too: its device time
is no more than the host time since the previous frame (plus `RESET_SLACK_US` for host stamping
jitter): a pad that booted after that frame cannot have been running longer. The protocol has no
boot marker; this is the test that a re-sent old chunk (old seq, old device time, arriving now)
fails: such frames are STALE, counted and not written again.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import Enum

WRAP_US = 1 << 32
RESET_SLACK_US = 250_000  # host stamps lag the pad by USB polling and scheduling, well under this


class Verdict(Enum):
    OK = "ok"  # next in sequence (or the first frame)
    GAP = "gap"  # frames missing before this one; counted in drops
    DUPLICATE = "duplicate"  # same seq as the last frame: not written again
    RESET = "reset"  # seq and the pad's clock went back to near their start: the pad restarted
    STALE = "stale"  # seq went back but the pad's clock did not restart: an old frame re-sent


@dataclass
class ContinuityStats:
    drops: int = 0  # frames missing, from sequence gaps
    gaps: int = 0  # how many separate gaps
    duplicates: int = 0
    resets: int = 0
    stale: int = 0  # old frames received again (seq back without a restart): not written

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass(frozen=True)
class Step:
    verdict: Verdict
    device_time_us: int  # unwrapped, int64
    missing: int = 0  # frames missing before this one (GAP)


class PadContinuity:
    """Feed frames in arrival order: ``step(seq, device_time_us32, host_time_ns)``."""

    def __init__(self) -> None:
        self.stats = ContinuityStats()
        self._seq: int | None = None
        self._raw_us = 0  # last 32-bit device time
        self._unwrapped_us = 0
        self._host_ns = 0

    def step(self, seq: int, device_time_us: int, host_time_ns: int) -> Step:
        if self._seq is None:
            return self._accept(Verdict.OK, seq, device_time_us, host_time_ns, device_time_us)
        if seq == self._seq:
            self.stats.duplicates += 1
            return Step(Verdict.DUPLICATE, self._unwrapped_us)
        elapsed_us = max(0, (host_time_ns - self._host_ns) // 1000)
        if seq < self._seq:
            if device_time_us <= elapsed_us + RESET_SLACK_US:  # booted since the previous frame
                self.stats.resets += 1
                return self._accept(Verdict.RESET, seq, device_time_us, host_time_ns, device_time_us)
            self.stats.stale += 1
            return Step(Verdict.STALE, self._unwrapped_us)
        delta = (device_time_us - self._raw_us) % WRAP_US
        wraps = max(0, round((elapsed_us - delta) / WRAP_US))
        unwrapped = self._unwrapped_us + delta + wraps * WRAP_US
        missing = seq - self._seq - 1
        if missing:
            self.stats.drops += missing
            self.stats.gaps += 1
            return self._accept(Verdict.GAP, seq, device_time_us, host_time_ns, unwrapped, missing)
        return self._accept(Verdict.OK, seq, device_time_us, host_time_ns, unwrapped)

    def _accept(
        self, verdict: Verdict, seq: int, raw_us: int, host_ns: int, unwrapped: int, missing: int = 0
    ) -> Step:
        self._seq, self._raw_us, self._host_ns, self._unwrapped_us = seq, raw_us, host_ns, unwrapped
        return Step(verdict, unwrapped, missing)
