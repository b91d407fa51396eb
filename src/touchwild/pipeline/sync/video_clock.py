"""Fit the camera clock to the host clock from every QR code of a lead-in (see docs/sync.md).

Model: a frame with container time t (s) was exposed (mid-exposure) at host time

    h(t) = offset_ns + (1 + drift) * t * 1e9.

Code c encodes host time e_c; it is lit on the screen from s_c = lit(e_c) until the next code is
lit. A frame that shows code c has its mid-exposure inside [s_c, s_{c+1}], so for each code

    h(first sighting) >= s_c    and    h(last sighting) <= s_{c+1}   (when c+1 was read too).

These interval constraints bound the offset. Two display models give s_c:
- continuous: s_c = e_c + L, with L = `qr_display_latency_ms` (mean delay drawn -> lit);
- refresh lattice: the display lights a code at its first refresh after it is drawn,
  s_c = (L - R/2) + p + R * ceil((e_c - p) / R), refresh period R from a list of candidate
  rates, phase p unknown (searched on a grid). Where the code timer and the refresh beat
  (30 Hz codes on 144 Hz), only the right (R, p) keeps all constraints satisfiable and the
  feasible offsets shrink to a fraction of a frame; where they do not (30 Hz on 60 Hz), the
  phase cannot be told from the offset and the continuous model is used.
The drift comes from a ridge fit of code midpoints (prior `drift_prior_ppm`: a lead-in of a
second or two cannot measure tens of ppm); the offset is the centre of the trimmed feasible
interval, and the uncertainty half its width.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from touchwild.pipeline.sync.qr_scan import CodeSighting


class ClockFitError(ValueError):
    """Too few codes to fit a clock."""


@dataclass(frozen=True)
class VideoClockParams:
    code_period_ms: float = 1000.0 / 30.0  # nominal QR timer period; larger gaps mean a code was missed
    trim_fraction: float = 0.03  # share of the tightest bounds on each side ignored (misreads)
    drift_prior_ppm: float = 50.0  # std of the camera drift prior
    refresh_hz_candidates: tuple[float, ...] = (60.0, 75.0, 90.0, 120.0, 144.0, 165.0, 240.0)
    phase_step_ms: float = 0.05  # grid of the refresh phase search
    consistency_tol_ms: float = 0.3  # a model is consistent when its feasible interval is wider than -tol
    lattice_max_arc: float = 0.2  # consistent phases must span at most this share of a refresh
    lattice_min_gain: float = 0.6  # a lattice model must shrink the feasible width to this share
    min_codes: int = 2


@dataclass
class VideoClockFit:
    offset_ns: int  # host time of container time 0
    drift_ppm: float
    display_model: str  # "continuous" or "refresh <Hz> Hz"
    display_phase_ms: float | None
    feasible_width_ms: float  # width of the trimmed feasible offset interval (negative: inconsistent)
    uncertainty_ms: float  # half the feasible width (at the lead-in)
    drift_sd_ppm: float
    codes_used: int
    consistent: bool
    violation_ms_median: float
    violation_ms_p99: float
    violations_over_1ms: int
    codes: dict[str, list] = field(default_factory=dict)  # per code, for figures

    def host_time_ns(self, time_s: np.ndarray) -> np.ndarray:
        """(F,) int64 host time of container times `time_s` (F,) seconds."""
        return clock_host_time_ns(self.offset_ns, self.drift_ppm, time_s)


@dataclass(frozen=True)
class _Bounds:
    e: np.ndarray  # (C,) encoded ns relative to e0, float
    t_first: np.ndarray  # (C,) s
    t_last: np.ndarray  # (C,) s
    next_index: np.ndarray  # (C,) index of the next consecutive code, -1 when it was not read


def fit_video_clock(sightings: list[CodeSighting], display_latency_ms: float, params: VideoClockParams = VideoClockParams()) -> VideoClockFit:
    """Fit offset and drift from a lead-in's code sightings (sorted or not)."""
    codes = sorted(sightings, key=lambda s: s.encoded_ns)
    if len(codes) < params.min_codes:
        raise ClockFitError(f"{len(codes)} clock code(s) read; at least {params.min_codes} are needed")
    e0 = codes[0].encoded_ns
    e = np.array([c.encoded_ns - e0 for c in codes], np.float64)  # (C,)
    gap = np.diff(e) < 1.5 * params.code_period_ms * 1e6
    nxt = np.where(np.append(gap, False), np.arange(1, len(e) + 1), -1)
    b = _Bounds(e, np.array([c.first_time_s for c in codes]), np.array([c.last_time_s for c in codes]), nxt)
    latency_ns = display_latency_ms * 1e6
    drift, drift_sd = _ridge_drift(b, latency_ns, params)
    scale = 1.0 + drift
    lit = (e + latency_ns)[None]  # (1, C) continuous model
    best = _interval(b, lit, scale, params)
    model, phase_ms = "continuous", None
    lo, hi = best[0][0], best[1][0]
    width_cont = hi - lo
    for rate in params.refresh_hz_candidates:
        cand = _lattice(b, latency_ns, rate, scale, params)
        if cand is None:
            continue
        c_lo, c_hi, c_phase = cand
        better = (c_hi - c_lo) <= params.lattice_min_gain * width_cont or width_cont < -params.consistency_tol_ms * 1e6
        if better and (model == "continuous" or c_hi - c_lo < hi - lo):
            lo, hi, model, phase_ms = c_lo, c_hi, f"refresh {rate:g} Hz", c_phase / 1e6
    offset_rel = (lo + hi) / 2.0
    lit_final = _lit(b, latency_ns, model, phase_ms)
    return _report(b, e0, offset_rel, scale, drift, drift_sd, lit_final, model, phase_ms, hi - lo, params)


def _ridge_drift(b: _Bounds, latency_ns: float, params: VideoClockParams) -> tuple[float, float]:
    """Drift from code midpoints vs frame midpoints, with a zero-mean prior; (drift, sd)."""
    has = b.next_index >= 0
    if has.sum() < 2:
        return 0.0, params.drift_prior_ppm * 1e-6
    y = (b.e[has] + b.e[b.next_index[has]]) / 2.0 + latency_ns  # (K,) lit-interval centres, ns
    u = (b.t_first[has] + b.t_last[has]) / 2.0 * 1e9  # (K,) ns on the camera clock
    z = y - u
    noise_ns = params.code_period_ms * 1e6 / np.sqrt(12.0)
    prior = (noise_ns / (params.drift_prior_ppm * 1e-6)) ** 2 if params.drift_prior_ppm > 0 else np.inf
    if not np.isfinite(prior):
        return 0.0, 0.0
    normal = np.array([[len(u), u.sum()], [u.sum(), (u * u).sum() + prior]])
    _, drift = np.linalg.solve(normal, np.array([z.sum(), (u * z).sum()]))
    sd = noise_ns * np.sqrt(np.linalg.inv(normal)[1, 1])
    return float(drift), float(sd)


def _interval(b: _Bounds, lit: np.ndarray, scale: float, params: VideoClockParams) -> tuple[np.ndarray, np.ndarray]:
    """Trimmed feasible offset interval for each row of `lit` (G, C): (lo (G,), hi (G,))."""
    lower = lit - scale * b.t_first * 1e9  # (G, C): offset >= these
    has = b.next_index >= 0
    if has.any():
        upper = lit[:, b.next_index[has]] - scale * b.t_last[has] * 1e9  # (G, K): offset <= these
    else:  # one code (or none consecutive): it was lit for about one timer period
        upper = lit + params.code_period_ms * 1e6 - scale * b.t_last * 1e9
    k_lo = int(params.trim_fraction * lower.shape[1])
    k_hi = int(params.trim_fraction * upper.shape[1])
    lo = -np.sort(-lower, axis=1)[:, k_lo]
    hi = np.sort(upper, axis=1)[:, k_hi]
    return lo, hi


def _lattice_lit(b: _Bounds, latency_ns: float, rate_hz: float, phase_ns: np.ndarray) -> np.ndarray:
    period = 1e9 / rate_hz
    p = np.asarray(phase_ns, np.float64)[:, None]  # (G, 1)
    return latency_ns - period / 2.0 + p + period * np.ceil((b.e[None] - p) / period)  # (G, C)


def _lattice(b: _Bounds, latency_ns: float, rate_hz: float, scale: float, params: VideoClockParams):
    """Best offset interval under a refresh lattice, or None when the phase is not identified."""
    period = 1e9 / rate_hz
    phases = np.arange(0.0, period, params.phase_step_ms * 1e6)  # (G,)
    lo, hi = _interval(b, _lattice_lit(b, latency_ns, rate_hz, phases), scale, params)
    ok = hi - lo >= -params.consistency_tol_ms * 1e6
    if not ok.any() or _arc(phases[ok], period) > params.lattice_max_arc * period:
        return None
    # the feasible (phase, offset) region: its offset extent, and its centre
    weight = np.maximum(hi[ok] - lo[ok], params.phase_step_ms * 1e6)
    centre = float(np.sum(weight * (lo[ok] + hi[ok]) / 2.0) / weight.sum())
    half = (hi[ok].max() - lo[ok].min()) / 2.0
    phase = _circular_mean(phases[ok], period)
    return centre - half, centre + half, phase


def _arc(points: np.ndarray, period: float) -> float:
    """Length of the shortest arc of a circle of `period` holding all `points`."""
    p = np.sort(np.mod(points, period))
    gaps = np.diff(np.append(p, p[0] + period))
    return float(period - gaps.max())


def _circular_mean(points: np.ndarray, period: float) -> float:
    angle = np.angle(np.mean(np.exp(2j * np.pi * points / period)))
    return float(np.mod(angle / (2 * np.pi) * period, period))


def _lit(b: _Bounds, latency_ns: float, model: str, phase_ms: float | None) -> np.ndarray:
    if model == "continuous":
        return b.e + latency_ns
    rate = float(model.split()[1])
    return _lattice_lit(b, latency_ns, rate, np.array([phase_ms * 1e6]))[0]


def _report(b, e0, offset_rel, scale, drift, drift_sd, lit, model, phase_ms, width_ns, params) -> VideoClockFit:
    h_first = offset_rel + scale * b.t_first * 1e9  # (C,)
    h_last = offset_rel + scale * b.t_last * 1e9
    lit_end = np.where(b.next_index >= 0, lit[np.maximum(b.next_index, 0)], np.nan)  # (C,)
    early = np.maximum(lit - h_first, 0.0)
    late = np.where(np.isnan(lit_end), 0.0, np.maximum(h_last - np.nan_to_num(lit_end), 0.0))
    violation_ms = np.maximum(early, late) / 1e6  # (C,)
    width_ms = width_ns / 1e6
    return VideoClockFit(
        offset_ns=int(round(e0 + offset_rel)),
        drift_ppm=drift * 1e6,
        display_model=model,
        display_phase_ms=phase_ms,
        feasible_width_ms=float(width_ms),
        uncertainty_ms=float(abs(width_ms) / 2.0),
        drift_sd_ppm=drift_sd * 1e6,
        codes_used=len(b.e),
        consistent=bool(width_ms >= -params.consistency_tol_ms),
        violation_ms_median=float(np.median(violation_ms)),
        violation_ms_p99=float(np.percentile(violation_ms, 99)),
        violations_over_1ms=int((violation_ms > 1.0).sum()),
        codes={
            "encoded_ns": [int(e0 + x) for x in b.e],
            "lit_ms": ((lit - offset_rel) / 1e6).round(3).tolist(),  # relative to the fitted h(0)
            "lit_end_ms": [None if np.isnan(x) else round(float(x), 3) for x in (lit_end - offset_rel) / 1e6],
            "first_ms": ((h_first - offset_rel) / 1e6).round(3).tolist(),
            "last_ms": ((h_last - offset_rel) / 1e6).round(3).tolist(),
        },
    )


def clock_host_time_ns(offset_ns: int, drift_ppm: float, time_s: np.ndarray) -> np.ndarray:
    """(F,) int64 host time of container times (F,) s under a fitted clock (as stored in clock.json)."""
    t = np.asarray(time_s, np.float64)
    return int(offset_ns) + np.rint(t * 1e9 * (1.0 + float(drift_ppm) * 1e-6)).astype(np.int64)
