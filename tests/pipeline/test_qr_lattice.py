"""Refresh lattice from blended frames: exact offset on a 144 Hz display, no answer (but a constant
wait) on 60 Hz."""

import numpy as np
import pytest

from touchwild.pipeline.sync.display_lattice import fit_lattice, switch_events
from touchwild.pipeline.sync.qr_blend import FrameCode, FrameShare, blend_shares, canonical_corners

T0 = 1_767_225_600 * 10**9
FPS = 59.94


def _shares(refresh_hz, exposure_ms, offset_ns, seconds=1.5, seed=0):
    """Exact shares of a simulated lead-in: 30 Hz codes drawn a little late, lit at the next refresh."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 30) + 4
    drawn = T0 + np.rint(np.arange(n) * 1e9 / 30 + rng.exponential(0.5e6, n)).astype(np.int64)
    period = 1e9 / refresh_hz
    phase = T0 + 2_345_678
    lit = phase + np.rint(np.ceil((drawn - phase) / period) * period + 8e6).astype(np.int64)  # latency 8 ms
    latency_ms = 8.0 + 500 / refresh_hz  # mean delay drawn -> lit
    half = exposure_ms * 1e6 / 2
    out = []
    for k in range(int(seconds * FPS)):
        t = k / FPS
        mid = offset_ns + t * 1e9
        start, end = mid - half, mid + half
        c = int(np.searchsorted(lit, mid, side="right") - 1)  # dominant: the code lit at mid-exposure
        if not 1 <= c < n - 1:
            continue
        prev_share = max(0.0, min(lit[c], end) - start) / (end - start)
        next_share = max(0.0, end - max(lit[c + 1], start)) / (end - start)
        out.append((k, t, int(drawn[c]), int(drawn[c - 1]), int(drawn[c + 1]), prev_share, next_share))
    from touchwild.pipeline.sync.qr_blend import FrameShare

    return [FrameShare(k, t, e, p, nx, ps, ns, 1.0) for k, t, e, p, nx, ps, ns in out], latency_ms


def test_lattice_recovers_the_offset_on_144_hz():
    offset = T0 + 21_000_000
    shares, latency_ms = _shares(144.0, 11.0, offset)
    search = fit_lattice(shares, latency_ms, 0.0, 1000 / FPS)
    fit = search.fit
    assert fit is not None and fit.refresh_hz == 144.0 and not search.constant_wait
    assert abs(fit.offset_ns - offset) < 0.5e6 and fit.exposure_ms == pytest.approx(11.0, abs=0.5)


def test_lattice_refuses_when_phase_and_offset_trade_off():
    shares, latency_ms = _shares(60.0, 11.0, T0 + 21_000_000, seed=1)
    assert sum(s.next_share > 0.05 for s in shares) >= 4  # blends are there, the lattice still cannot be told
    search = fit_lattice(shares, latency_ms, 0.0, 1000 / FPS)
    assert search.fit is None and search.constant_wait  # 60 Hz = 2 x 30 Hz: every code waits the same


def test_blend_shares_from_rendered_patches():
    """Two module patterns blended 70/30: the share of the next code is read back."""
    rng = np.random.default_rng(0)
    a, b = (np.kron(rng.integers(0, 2, (21, 21)) * 2.0 - 1, np.ones((4, 4))) for _ in range(2))  # (84, 84) ±1
    norm = lambda p: ((p - p.mean()) / p.std()).astype(np.float32)
    frames = [
        FrameCode(0, 0.0, T0, norm(a)),
        FrameCode(1, 0.0167, T0, norm(0.7 * a + 0.3 * b)),
        FrameCode(2, 0.0334, T0 + 33_333_333, norm(b)),
    ]
    shares = blend_shares(frames, 33.333)
    assert shares[1].next_share == pytest.approx(0.3, abs=0.03) and shares[0].next_share < 0.03


def test_canonical_corner_order():
    pts = np.array([[10, 90], [90, 90], [90, 10], [10, 10]], np.float32)  # any order in
    assert canonical_corners(pts).tolist() == [[10, 10], [90, 10], [90, 90], [10, 90]]


def test_switch_events_drop_a_misread_neighbour():
    shares, _ = _shares(60.0, 11.0, T0 + 21_000_000, seed=1)
    e0 = min(f.encoded_ns for f in shares)
    code, _t, k = switch_events(shares, e0, 1.0, 0.05)
    first = shares[0]  # its "next" misread as a code two periods later, seen at an even share
    bad = FrameShare(
        first.index, first.time_s, first.encoded_ns, None, first.encoded_ns + 3 * 33_333_333, 0.0, 0.5, 1.0
    )
    code2, _t2, k2 = switch_events([bad] + shares, e0, 1.0, 0.05)
    assert len(code) >= 4 and np.array_equal(code2, code) and np.array_equal(k2, k)
