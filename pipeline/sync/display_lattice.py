"""Time every code exactly where the display's refresh lattice can be identified (docs/sync.md).

A display lights a code at its first refresh after the code is drawn:

    s_c = (L - R/2) + p + R * ceil((e_c - p) / R)        (R refresh period, p its phase)

so with (R, p) known every code's lit time is known, not only its mean (e_c + L). Blended
frames give exact switching times in camera time, h + x (1/2 - w), with unknown exposure x.
For each candidate rate and phase: fit (offset, x) to the blends by least squares, then count
how far every decoded frame's exposure falls outside its code's lit interval (a pure frame's
whole exposure lies inside it; a blend's share of its code bounds it). The candidate with the
least violation wins if it is clearly better than every candidate with another offset;
otherwise (30 Hz codes on 60 Hz: the phase and the offset trade off) there is no answer.

The search also says whether the blends point to a constant refresh wait (`constant_wait`): a
rate that is a multiple of the code rate (60, 90, 120, 240 Hz for 30 Hz codes) explains the
frames at least as well as any other, or every blend sits at the same phase of its exposure.
Then every code waits the same time for its refresh and the switch times themselves time the
codes (`video_clock.fit_switch_times`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.pipeline.sync.qr_blend import FrameShare


class LatticeParams(Params):
    refresh_hz_candidates: tuple[Annotated[float, Field(gt=0, le=1000)], ...] = Field(
        (60.0, 75.0, 90.0, 120.0, 144.0, 165.0, 240.0), min_length=1
    )
    phase_step_ms: float = Field(0.1, gt=0, le=10)
    min_share: float = Field(0.05, gt=0, lt=1)  # a neighbour's share above this makes a frame a blend
    min_blends: int = Field(4, ge=1)
    max_blend_rms_ms: float = Field(0.5, gt=0)  # blends must fit the lattice this well
    min_margin_ms: float = Field(1.0, ge=0)  # total violation by which the best must beat any other offset
    distinct_offset_ms: float = Field(1.0, gt=0)  # candidates whose offsets differ by more are rivals


@dataclass(frozen=True)
class LatticeFit:
    offset_ns: int
    refresh_hz: float
    phase_ns: int  # relative to the first code's encoded time
    exposure_ms: float
    blends: int
    blend_rms_ms: float
    violation_ms: float  # total, over every decoded frame
    margin_ms: float  # how much more the best rival violates


@dataclass(frozen=True)
class LatticeSearch:
    fit: LatticeFit | None  # None: not identified
    constant_wait: bool  # the blends favour a display whose every code waits the same for its refresh


def fit_lattice(
    shares: list[FrameShare],
    display_latency_ms: float,
    drift_ppm: float,
    frame_period_ms: float,
    code_period_ms: float = 1000.0 / 30.0,
    params: LatticeParams = LatticeParams(),
) -> LatticeSearch:
    """The identified lattice and the offset it gives (or none), and whether the wait looks constant."""
    if not shares:
        return LatticeSearch(None, False)
    e0 = min(f.encoded_ns for f in shares)
    scale = 1.0 + drift_ppm * 1e-6
    code, t_b, k = switch_events(shares, e0, scale, params.min_share, code_period_ms)  # (B,) each
    if len(code) < params.min_blends:
        return LatticeSearch(None, False)
    if np.std(k) < 0.02:  # every switch at one phase of the exposure: nothing to tell lattices apart
        return LatticeSearch(None, True)
    own = np.array([f.encoded_ns - e0 for f in shares], np.float64)  # (F,)
    nxt = np.array([np.nan if f.next_ns is None else f.next_ns - e0 for f in shares])  # (F,)
    t_f = np.array([f.time_s for f in shares]) * 1e9 * scale  # (F,)
    w_p = np.array([f.prev_share for f in shares])
    w_n = np.array([f.next_share for f in shares])
    has = ~np.isnan(nxt)
    latency_ns = display_latency_ms * 1e6
    found = []  # (violation, rms, rate, phase, offset, exposure)
    for rate in params.refresh_hz_candidates:
        period = 1e9 / rate
        phases = np.arange(0.0, period, params.phase_step_ms * 1e6)  # (G,)

        # B023: lit is only called within this iteration, on this rate's period and phases
        def lit(e):  # (G, n) lit times of codes e (n,) under each phase
            return (
                latency_ns
                - period / 2  # noqa: B023
                + phases[:, None]  # noqa: B023
                + period * np.ceil((e[None] - phases[:, None]) / period)  # noqa: B023
            )

        y = lit(code) - t_b[None]  # (G, B) = offset + x k
        km, ym = k.mean(), y.mean(axis=1, keepdims=True)
        x = ((y - ym) * (k - km)).sum(axis=1) / ((k - km) ** 2).sum()  # (G,)
        offset = ym[:, 0] - x * km
        rms = np.sqrt(np.mean((y - offset[:, None] - x[:, None] * k) ** 2, axis=1))
        h = offset[:, None] + t_f[None]  # (G, F) mid-exposures
        early = np.maximum(lit(own) - (h - x[:, None] / 2 + w_p * x[:, None]), 0.0).sum(axis=1)
        late = np.maximum(h[:, has] + x[:, None] / 2 - w_n[has] * x[:, None] - lit(nxt[has]), 0.0).sum(axis=1)
        ok = (rms <= params.max_blend_rms_ms * 1e6) & (x > 0) & (x < frame_period_ms * 1e6)
        found += [(early[g] + late[g], rms[g], rate, phases[g], offset[g], x[g]) for g in np.flatnonzero(ok)]
    if not found:
        return LatticeSearch(None, False)
    multiple = [
        abs(c[2] * code_period_ms / 1000.0 - round(c[2] * code_period_ms / 1000.0)) < 1e-3 for c in found
    ]
    best_multiple = min((c[0] for c, m in zip(found, multiple) if m), default=np.inf)
    constant_wait = bool(
        best_multiple <= min((c[0] for c, m in zip(found, multiple) if not m), default=np.inf)
    )
    found.sort(key=lambda c: (c[0], c[1]))
    best = found[0]
    rivals = [c[0] for c in found if abs(c[4] - best[4]) > params.distinct_offset_ms * 1e6]
    margin = (min(rivals) - best[0]) if rivals else float("inf")
    if margin < params.min_margin_ms * 1e6:
        return LatticeSearch(None, constant_wait)
    violation, rms, rate, phase, offset, exposure = best
    return LatticeSearch(
        LatticeFit(
            int(round(e0 + offset)),
            rate,
            int(round(phase)),
            exposure / 1e6,
            len(code),
            rms / 1e6,
            violation / 1e6,
            margin / 1e6,
        ),
        constant_wait,
    )


def switch_events(
    shares: list[FrameShare], e0: int, scale: float, min_share: float, code_period_ms: float = 1000.0 / 30.0
):
    """Switches seen in blended frames: (encoded ns of the code lit at the switch, rel. e0 (B,),
    the frame's mid-exposure camera ns times `scale` (B,), k (B,)); the switch is at mid-exposure + x k.

    A switch whose encoded - camera time is more than 3/4 of a code period from the median is
    dropped (a neighbour misread: no exposure or refresh wait moves a switch that far)."""
    code, t, k = [], [], []
    for f in shares:
        if f.next_ns is not None and min_share < f.next_share < 1 - min_share:
            code.append(f.next_ns - e0), t.append(f.time_s), k.append(0.5 - f.next_share)
        if f.prev_ns is not None and min_share < f.prev_share < 1 - min_share:
            code.append(f.encoded_ns - e0), t.append(f.time_s), k.append(f.prev_share - 0.5)
    code, t, k = np.array(code, np.float64), np.array(t) * 1e9 * scale, np.array(k)
    lag = code - t  # (B,)
    keep = np.abs(lag - np.median(lag)) <= 0.75 * code_period_ms * 1e6 if len(lag) else np.zeros(0, bool)
    return code[keep], t[keep], k[keep]
