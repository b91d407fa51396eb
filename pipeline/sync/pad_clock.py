"""Put a pad's frames on the host clock through the pad's own clock (see docs/sync.md).

A frame sampled at host time s arrives at a = s + latency with latency >= latency_min, and the
pad stamps it with its own clock d (µs): s = alpha + beta * d (beta absorbs the pad's drift).
So every point (d, a) lies on or above the line alpha + beta * d + latency_min, and USB jitter
and spikes only push points up. The fit is the lower envelope: the line under all points that
maximises its value at the mean device time (the LP  min sum(a - line) s.t. line <= a), which
is the edge of the lower convex hull spanning the mean. A pad reset (device time or seq going
backwards) starts a new segment, fitted on its own. The minimum latency is not observable from
the data; it is a parameter (`min_latency_ms`, default 0).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field

import numpy as np
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.formats.tactile_csv import TactileLog


class PadClockParams(Params):
    min_latency_ms: float = Field(
        0.0, ge=0, le=1000
    )  # fixed part of arrival - sample the envelope cannot see
    spike_ms: float = Field(5.0, gt=0)  # a frame arriving this much above the envelope counts as a spike
    glitch_ms: float = Field(20.0, gt=0)  # a frame this far below the robust line has a corrupted device time


@dataclass
class PadSegment:
    """One power cycle of a pad: rows [start, stop) of the log."""

    start: int
    stop: int
    intercept_ns: float  # envelope at device time `device_ref_us`
    slope_ns_per_us: float
    device_ref_us: int
    drift_ppm: float  # pad clock rate - 1, ppm (device µs per host µs)
    latency_ms_median: float  # arrival - envelope
    latency_ms_p99: float
    latency_ms_max: float
    spikes: int
    drops: int  # seq gaps inside the segment
    glitches: int  # frames left out of the envelope (device time implausible)


@dataclass
class PadClockFit:
    side: str
    rows: int
    min_latency_ms: float
    segments: list[PadSegment] = field(default_factory=list)
    sample_time_ns: np.ndarray = field(
        default_factory=lambda: np.zeros(0, np.int64)
    )  # (N,) host time of each row
    latency_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) arrival - envelope

    @property
    def resets(self) -> int:
        return max(len(self.segments) - 1, 0)

    @property
    def drops(self) -> int:
        return sum(s.drops for s in self.segments)

    def summary(self) -> dict:
        lat = self.latency_ms
        return {
            "side": self.side,
            "rows": self.rows,
            "resets": self.resets,
            "drops": self.drops,
            "min_latency_ms": self.min_latency_ms,
            "latency_ms_median": float(np.median(lat)) if len(lat) else None,
            "latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None,
            "spikes": sum(s.spikes for s in self.segments),
            "segments": [asdict(s) for s in self.segments],
        }


def split_segments(device_time_us: np.ndarray, seq: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) row ranges between pad resets: seq going backwards, or device time going
    below both of the two frames before it (one frame with a corrupt, too large device time is
    a glitch, not a reset)."""
    n = len(device_time_us)
    if n == 0:
        return []
    dev = np.asarray(device_time_us)
    below_prev = dev[1:] <= dev[:-1]  # (N-1,)
    below_two = below_prev.copy()
    below_two[1:] &= dev[2:] <= dev[:-2]
    back = (np.diff(seq) <= 0) | below_two
    cuts = np.flatnonzero(back) + 1
    edges = [0, *cuts.tolist(), n]
    return list(itertools.pairwise(edges))


def lower_envelope(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(intercept, slope) of the line under all points (x sorted increasing) that is highest at mean x."""
    hull: list[int] = []
    for i in range(len(x)):
        while len(hull) >= 2:
            o, a = hull[-2], hull[-1]
            cross = (x[a] - x[o]) * (y[i] - y[o]) - (y[a] - y[o]) * (x[i] - x[o])
            if cross <= 0:  # a lies on or above the chord o -> i: not on the lower hull
                hull.pop()
            else:
                break
        hull.append(i)
    if len(hull) == 1:
        return float(y[hull[0]]), float("nan")
    xm = float(np.mean(x))
    hx = x[hull]
    k = int(np.clip(np.searchsorted(hx, xm, side="right") - 1, 0, len(hull) - 2))
    i, j = hull[k], hull[k + 1]
    slope = (y[j] - y[i]) / (x[j] - x[i])
    return float(y[i] - slope * x[i]), float(slope)


def fit_pad_clock(log: TactileLog, side: str, params: PadClockParams = PadClockParams()) -> PadClockFit:
    """Fit each segment's envelope; sample times = envelope - min latency."""
    n = len(log)
    fit = PadClockFit(
        side, n, params.min_latency_ms, sample_time_ns=np.zeros(n, np.int64), latency_ms=np.zeros(n)
    )
    for start, stop in split_segments(log.device_time_us, log.seq):
        dev = log.device_time_us[start:stop]
        arr = log.host_time_ns[start:stop]
        ref_us, ref_ns = int(dev[0]), int(arr[0])
        x = (dev - ref_us).astype(np.float64)  # (n,) µs
        y = (arr - ref_ns).astype(np.float64)  # (n,) ns
        usable = _plausible(x, y, params.glitch_ms * 1e6)  # (n,) bool
        order = np.flatnonzero(usable)[np.argsort(x[usable], kind="stable")]
        intercept, slope = lower_envelope(x[order], y[order])
        if not np.isfinite(slope):  # one frame: 1 µs of pad clock = 1000 ns, through the point
            slope = 1000.0
        line = intercept + slope * x  # (n,)
        latency = (y - line) / 1e6  # (n,) ms, >= 0
        fit.sample_time_ns[start:stop] = ref_ns + np.rint(line - params.min_latency_ms * 1e6).astype(np.int64)
        fit.latency_ms[start:stop] = latency
        gaps = np.diff(log.seq[start:stop]) - 1
        fit.segments.append(
            PadSegment(
                start=start,
                stop=stop,
                intercept_ns=float(ref_ns + intercept),
                slope_ns_per_us=slope,
                device_ref_us=ref_us,
                drift_ppm=(1000.0 / slope - 1.0) * 1e6,
                latency_ms_median=float(np.median(latency)),
                latency_ms_p99=float(np.percentile(latency, 99)),
                latency_ms_max=float(latency.max()),
                spikes=int((latency > params.spike_ms).sum()),
                drops=int(gaps[gaps > 0].sum()),
                glitches=int((~usable).sum()),
            )
        )
    return fit


def _plausible(x: np.ndarray, y: np.ndarray, glitch_ns: float) -> np.ndarray:
    """(n,) bool: not far below a robust line (through the medians of the first and last thirds)."""
    third = len(x) // 3
    if third < 2:
        return np.ones(len(x), bool)
    run = float(np.median(x[-third:]) - np.median(x[:third]))
    slope = float(np.median(y[-third:]) - np.median(y[:third])) / run if run > 0 else 1000.0
    residual = y - slope * x
    return residual >= np.median(residual) - glitch_ns
