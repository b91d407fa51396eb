"""Fit the camera clock to the host clock from every QR code of a lead-in (see docs/sync.md).

Model: a frame with container time t (s) was exposed (mid-exposure) at host time

    h(t) = offset_ns + (1 + drift) * t * 1e9.

Code c encodes host time e_c; it is lit on the screen from s_c = lit(e_c) until the next code is
lit. A frame that shows code c has its mid-exposure inside [s_c, s_{c+1}], so for each code

    h(first sighting) >= s_c    and    h(last sighting) <= s_{c+1}   (when c+1 was read too).

These interval constraints bound the offset, with s_c = e_c + L and L = `qr_display_latency_ms`
(the mean delay from drawn to lit). The display lights a code at its next refresh, so a code's
true lit time differs from e_c + L by up to half a refresh (and, where the code timer and the
refresh do not beat, e.g. 30 Hz codes on 60 Hz, by a constant that no lead-in can reveal).
The drift comes from a ridge fit of code midpoints (prior `drift_prior_ppm`: a lead-in of a
second or two cannot measure tens of ppm); the offset is the centre of the trimmed feasible
interval, and the uncertainty half its width. `code_rate_ppm` is the same slope without the
prior: how much faster than the container's times the codes advance (a wrong frame rate).

`fit_switch_times` fits the same clock to the code switches seen in blended frames instead,
where every code waits the same for its refresh (30 Hz codes on 60 Hz; docs/sync.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.pipeline.sync.qr_scan import CodeSighting


class ClockFitError(ValueError):
    """Too few codes to fit a clock."""


class VideoClockParams(Params):
    code_period_ms: float = Field(
        1000.0 / 30.0, gt=0, le=1000
    )  # nominal QR timer period; larger gaps: a code missed
    trim_fraction: float = Field(
        0.03, ge=0, lt=0.5
    )  # share of the tightest bounds on each side ignored (misreads)
    drift_prior_ppm: float = Field(50.0, gt=0, le=1e7)  # std of the camera drift prior (1e6: no prior)
    consistency_tol_ms: float = Field(0.3, ge=0)  # consistent when the feasible interval is wider than -tol
    min_codes: int = Field(2, ge=2)
    switch_fit: bool = (
        True  # fit the switching times seen in blended frames where the lattice is not identified
    )
    switch_min_events: int = Field(4, ge=2)  # at least this many switches (after outliers) for a switch fit
    switch_noise_ms: float = Field(
        0.5, gt=0
    )  # expected scatter of a switch time (timer lateness, share error)
    switch_huber_ms: float = Field(1.0, gt=0)  # Huber threshold of the robust fit
    switch_outlier_ms: float = Field(
        4.0, gt=0
    )  # residuals beyond this are dropped (a code lit one refresh late)
    switch_max_rms_ms: float = Field(1.0, gt=0)  # more robust scatter: the lit delay varies per code, no fit
    switch_max_from_interval_ms: float = Field(1.0, ge=0)  # beyond half the feasible width + this: rejected


@dataclass
class VideoClockFit:
    offset_ns: int  # host time of container time 0
    drift_ppm: float
    feasible_width_ms: float  # width of the trimmed feasible offset interval (negative: inconsistent)
    uncertainty_ms: float  # half the feasible width (at the lead-in)
    drift_sd_ppm: float
    codes_used: int
    consistent: bool
    violation_ms_median: float
    violation_ms_p99: float
    violations_over_1ms: int
    code_rate_ppm: float | None = None  # codes' rate / container time's - 1, no prior (None: too few codes)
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


def fit_video_clock(
    sightings: list[CodeSighting], display_latency_ms: float, params: VideoClockParams = VideoClockParams()
) -> VideoClockFit:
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
    lit = b.e + latency_ns  # (C,)
    lo, hi = _interval(b, lit, scale, params)
    fit = _report(b, e0, (lo + hi) / 2.0, scale, drift, drift_sd, lit, hi - lo, params)
    fit.code_rate_ppm = _free_rate_ppm(b, latency_ns)
    return fit


def _midpoints(b: _Bounds, latency_ns: float) -> tuple[np.ndarray, np.ndarray]:
    """(K,) lit-interval centres (host ns) and (K,) sighting centres (camera ns) of the codes whose
    successor was read."""
    has = b.next_index >= 0
    y = (b.e[has] + b.e[b.next_index[has]]) / 2.0 + latency_ns
    u = (b.t_first[has] + b.t_last[has]) / 2.0 * 1e9
    return y, u


def _free_rate_ppm(b: _Bounds, latency_ns: float) -> float | None:
    """Least-squares slope of lit centres on sighting centres, minus 1, in ppm (no drift prior)."""
    y, u = _midpoints(b, latency_ns)
    if len(u) < 2 or np.ptp(u) == 0:
        return None
    return float((np.polyfit(u, y, 1)[0] - 1.0) * 1e6)


def _ridge_drift(b: _Bounds, latency_ns: float, params: VideoClockParams) -> tuple[float, float]:
    """Drift from code midpoints vs frame midpoints, with a zero-mean prior; (drift, sd)."""
    y, u = _midpoints(b, latency_ns)
    if len(u) < 2:
        return 0.0, params.drift_prior_ppm * 1e-6
    z = y - u
    noise_ns = params.code_period_ms * 1e6 / np.sqrt(12.0)
    prior = (noise_ns / (params.drift_prior_ppm * 1e-6)) ** 2 if params.drift_prior_ppm > 0 else np.inf
    if not np.isfinite(prior):
        return 0.0, 0.0
    normal = np.array([[len(u), u.sum()], [u.sum(), (u * u).sum() + prior]])
    _, drift = np.linalg.solve(normal, np.array([z.sum(), (u * z).sum()]))
    sd = noise_ns * np.sqrt(np.linalg.inv(normal)[1, 1])
    return float(drift), float(sd)


def _interval(b: _Bounds, lit: np.ndarray, scale: float, params: VideoClockParams) -> tuple[float, float]:
    """Trimmed feasible offset interval (lo, hi) given each code's lit time `lit` (C,)."""
    lower = lit - scale * b.t_first * 1e9  # (C,): offset >= these
    has = b.next_index >= 0
    if has.any():
        upper = lit[b.next_index[has]] - scale * b.t_last[has] * 1e9  # (K,): offset <= these
    else:  # no two consecutive codes read: each was lit for about one timer period
        upper = lit + params.code_period_ms * 1e6 - scale * b.t_last * 1e9
    lo = -np.sort(-lower)[int(params.trim_fraction * len(lower))]
    hi = np.sort(upper)[int(params.trim_fraction * len(upper))]
    return float(lo), float(hi)


def _report(b, e0, offset_rel, scale, drift, drift_sd, lit, width_ns, params) -> VideoClockFit:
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


@dataclass
class SwitchFit:
    """Offset and drift fitted to the switching times of blended frames (`fit_switch_times`)."""

    offset_ns: int
    drift_ppm: float
    drift_sd_ppm: float
    exposure_ms: float
    switches: int  # used
    outliers: int  # dropped (beyond `switch_outlier_ms`)
    rms_ms: float  # robust scatter of the used switches (1.4826 MAD)
    uncertainty_ms: float  # posterior sd of the offset at the lead-in


def fit_switch_times(
    encoded_ns: np.ndarray,
    time_s: np.ndarray,
    k: np.ndarray,
    display_latency_ms: float,
    frame_period_ms: float,
    params: VideoClockParams = VideoClockParams(),
) -> SwitchFit:
    """Fit h(t) = offset + (1 + drift) t to code switches seen in blended frames.

    Switch j (code encoded at e_j became lit) lies at camera time t_j + x k_j (t_j the frame's
    mid-exposure, x the unknown exposure, k_j = 1/2 - the new code's share) and at host time
    e_j + L, so  e_j + L - t_j = offset + drift t_j + x k_j  (drift x k is negligible). Linear
    in (offset, drift, x), solved by Huber IRLS with priors drift ~ N(0, drift_prior_ppm²) and
    x ~ N(T/2, (T/4)²) (T the frame period); residuals beyond `switch_outlier_ms` (a code lit a
    refresh later because the timer fired late) are dropped. Valid where every code waits the
    same time for its refresh (30 Hz codes on a 60 Hz display), so the robust scatter must stay
    under `switch_max_rms_ms`. Raises ClockFitError (with the reason) when it cannot be used.
    """
    e = np.asarray(encoded_ns, np.int64)  # (B,)
    if len(e) < params.switch_min_events:
        raise ClockFitError(
            f"{len(e)} switches seen in blended frames; at least {params.switch_min_events} are needed"
        )
    e0 = int(e.min())
    t = np.asarray(time_s, np.float64) * 1e9  # (B,) camera ns
    kk = np.asarray(k, np.float64)  # (B,)
    y = (e - e0).astype(np.float64) + display_latency_ms * 1e6 - t  # (B,) ns
    tc = float(t.mean())
    design = np.stack([np.ones_like(t), t - tc, kk], axis=1)  # (B, 3)
    period_ns, noise_ns = frame_period_ms * 1e6, params.switch_noise_ms * 1e6
    prior_mean = np.array([0.0, 0.0, period_ns / 2])
    drift_var = (params.drift_prior_ppm * 1e-6) ** 2
    prior = np.diag(
        [0.0, noise_ns**2 / drift_var if drift_var > 0 else 1e30, (noise_ns / (period_ns / 4)) ** 2]
    )
    r = y - design @ prior_mean
    keep = np.abs(r - np.median(r)) <= params.switch_outlier_ms * 1e6  # (B,)
    r = r - np.median(r[keep])
    huber_ns, theta, normal = params.switch_huber_ms * 1e6, prior_mean, prior
    for _ in range(20):
        if keep.sum() < params.switch_min_events:  # too few left to solve for (offset, drift, x)
            break
        w = np.where(keep, np.minimum(1.0, huber_ns / np.maximum(np.abs(r), 1e-9)), 0.0)  # (B,)
        normal = design.T @ (design * w[:, None]) + prior  # (3, 3)
        theta_new = np.linalg.solve(normal, design.T @ (w * y) + prior @ prior_mean)
        r = y - design @ theta_new
        keep = np.abs(r) <= params.switch_outlier_ms * 1e6
        done = np.allclose(theta_new, theta, atol=1.0)
        theta = theta_new
        if done:
            break
    used = int(keep.sum())
    rms_ms = float(1.4826 * np.median(np.abs(r[keep]))) / 1e6 if used else float("inf")
    offset_c, drift, exposure = (float(v) for v in theta)
    if used < params.switch_min_events:
        raise ClockFitError(
            f"{used} switches agree within {params.switch_outlier_ms} ms; "
            f"at least {params.switch_min_events} are needed"
        )
    if rms_ms > params.switch_max_rms_ms:
        raise ClockFitError(
            f"switch times scatter by {rms_ms:.2f} ms (> {params.switch_max_rms_ms}): "
            "the display's delay varies per code"
        )
    if not 0.0 < exposure < period_ns:
        raise ClockFitError(
            f"fitted exposure {exposure / 1e6:.2f} ms is outside (0, {frame_period_ms:.2f}) ms"
        )
    cov = max(rms_ms * 1e6, 0.1 * noise_ns) ** 2 * np.linalg.inv(
        normal
    )  # (3, 3) ns², in units of the fit's scatter
    return SwitchFit(
        offset_ns=int(round(e0 + offset_c - drift * tc)),
        drift_ppm=drift * 1e6,
        drift_sd_ppm=float(np.sqrt(cov[1, 1])) * 1e6,
        exposure_ms=exposure / 1e6,
        switches=used,
        outliers=len(e) - used,
        rms_ms=rms_ms,
        uncertainty_ms=float(np.sqrt(cov[0, 0])) / 1e6,
    )


def clock_host_time_ns(offset_ns: int, drift_ppm: float, time_s: np.ndarray) -> np.ndarray:
    """(F,) int64 host time of container times (F,) s under a fitted clock (as stored in clock.json)."""
    t = np.asarray(time_s, np.float64)
    return int(offset_ns) + np.rint(t * 1e9 * (1.0 + float(drift_ppm) * 1e-6)).astype(np.int64)
