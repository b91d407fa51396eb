"""A piezoresistive taxel pad: contact forces in, 10-bit ADC counts out (plain numpy).

Chain, per pad frame:
1. footprint: contacts are spread over the 12x32 grid (2 mm pitch): a flat contact fills the
   hull of its points, a line contact its segment, a point contact a Gaussian whose width grows
   with the force (a soft skin's patch grows as it is pressed); each taxel sums the newtons it
   carries (see ``force_map``).
2. response: the film's conductance rises nonlinearly and saturates, a Hill curve
   ``f^n / (f^n + f50^n)`` of the taxel force, scaled by the taxel's own gain and the span.
3. crosstalk: a passive matrix leaks into its 4-neighbours and, through the shared row and
   column electrodes, faintly into whole rows and columns.
4. ADC: the unloaded baseline offset is added, Gaussian read noise, rounding to 0..1023
   (``read(forces, rng=None)`` leaves the noise to the caller, as the recorder does).

Gain and offset maps are drawn from a hash of the sensor id, so one id always gives the same
pad and two ids differ as two manufactured pads do; noise comes from the demo's generator.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from math import erf, sqrt

import cv2
import numpy as np

from touchwild.formats.pads import ADC_MAX, PAD_COLS, PAD_ROWS, PAD_SHAPE
from touchwild.sim.world.gripper import PAD_PITCH_M

_erf = np.vectorize(erf)  # 44 values per contact: no need for scipy


@dataclass(frozen=True)
class TactileConfig:
    footprint_sigma_m: float = 0.0012  # contact patch spread at vanishing force
    footprint_growth_m2_per_n: float = 4e-7  # sigma^2 grows by this per newton
    half_response_n: float = 0.12  # taxel force (on 4 mm^2: 30 kPa) that gives half of the span
    hill_exponent: float = 1.2
    span_fraction: float = 0.9  # a unit-gain taxel tops out here: the ADC clips only hot taxels
    gain_sigma: float = 0.12  # log-normal spread of taxel gain
    electrode_sigma: float = 0.06  # shared per-row and per-column gain factors
    baseline_counts: float = 28.0
    baseline_sigma_counts: float = 6.0
    neighbour_crosstalk: float = 0.06
    electrode_crosstalk: float = 0.015
    noise_counts: float = 1.2


def sensor_seed(sensor_id: str) -> int:
    """A stable 64-bit seed from a sensor id (same on every machine and Python run)."""
    return int.from_bytes(hashlib.sha256(sensor_id.encode("utf-8")).digest()[:8], "little")


def taxel_centres_m() -> tuple[np.ndarray, np.ndarray]:
    """Pad-frame (y, z) of the taxel centres: rows along y, columns along z, metres."""
    rows = (np.arange(PAD_ROWS) - (PAD_ROWS - 1) / 2) * PAD_PITCH_M  # (12,)
    cols = (np.arange(PAD_COLS) - (PAD_COLS - 1) / 2) * PAD_PITCH_M  # (32,)
    return rows, cols


def force_map(
    yz_m: np.ndarray,
    normal_n: np.ndarray,
    groups: np.ndarray | None = None,
    cfg: TactileConfig = TactileConfig(),
) -> np.ndarray:
    """Spread contact forces over the grid: (K, 2), (K,) -> (12, 32) newtons per taxel.

    ``groups`` (K,) says which contacts belong to one touching geom (all one group if None).
    MuJoCo reports a flat contact as the corners of the overlap, a line contact as its two ends:
    a group of three or more points is filled as its convex hull, with the pressure planar
    through the points' forces; a group of two as the segment between them; a single point as a
    Gaussian whose width grows with the force (a soft skin's patch). Hulls and segments are
    blurred by the skin's spread. Force is conserved while it lies on the pad and falls off its
    edges otherwise.
    """
    groups = np.zeros(len(normal_n), int) if groups is None else np.asarray(groups)
    out = np.zeros(PAD_SHAPE)
    for g in np.unique(groups):
        sel = (groups == g) & (np.asarray(normal_n) > 0)
        points, forces = np.asarray(yz_m)[sel], np.asarray(normal_n, dtype=float)[sel]
        if len(forces) == 1:
            out += _gaussian(points[0], forces[0], cfg)
        elif len(forces) > 1:
            out += _extended(points, forces, cfg)
    return out


def _gaussian(point: np.ndarray, force: float, cfg: TactileConfig) -> np.ndarray:
    """A point contact: the Gaussian integrated over each 2 mm cell (error functions)."""
    rows, cols = taxel_centres_m()
    half = PAD_PITCH_M / 2
    sigma = sqrt(cfg.footprint_sigma_m**2 + cfg.footprint_growth_m2_per_n * force)
    scale = sqrt(2) * sigma
    y, z = point
    wy = 0.5 * (_erf((rows - y + half) / scale) - _erf((rows - y - half) / scale))  # (12,)
    wz = 0.5 * (_erf((cols - z + half) / scale) - _erf((cols - z - half) / scale))  # (32,)
    return force * np.outer(wy, wz)


FINE = 4  # raster cells per taxel side for patches (0.5 mm)


def _fine_centres() -> tuple[np.ndarray, np.ndarray]:
    cell = PAD_PITCH_M / FINE
    ys = (np.arange(PAD_ROWS * FINE) + 0.5) * cell - PAD_ROWS * PAD_PITCH_M / 2  # (48,)
    zs = (np.arange(PAD_COLS * FINE) + 0.5) * cell - PAD_COLS * PAD_PITCH_M / 2  # (128,)
    return ys, zs


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull, counter-clockwise (monotone chain): (K, 2) -> (H, 2)."""
    pts = sorted(map(tuple, points))

    def half(seq):
        chain: list[tuple[float, float]] = []
        for p in seq:
            while len(chain) >= 2 and _turn(chain[-2], chain[-1], p) <= 0:
                chain.pop()
            chain.append(p)
        return chain[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def _turn(o, a, b) -> float:
    """z of (a - o) x (b - o): positive for a left turn."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _extended(points: np.ndarray, forces: np.ndarray, cfg: TactileConfig) -> np.ndarray:
    """A flat or line contact rastered at 0.5 mm, blurred by the skin, pooled to taxels."""
    ys, zs = _fine_centres()
    cell = PAD_PITCH_M / FINE
    yy, zz = np.meshgrid(ys, zs, indexing="ij")  # (48, 128)
    hull = _hull(points) if len(points) >= 3 else points
    layer = np.zeros_like(yy)
    if len(hull) >= 3:
        edges = np.roll(hull, -1, axis=0) - hull  # (H, 2)
        inside = np.ones_like(yy, bool)
        for start, edge in zip(hull, edges):
            inside &= edge[0] * (zz - start[1]) - edge[1] * (yy - start[0]) >= 0
        if inside.any():
            design = np.column_stack([np.ones(len(points)), points])  # (K, 3): planar pressure
            coef = np.linalg.lstsq(design, forces, rcond=None)[0]
            pressure = np.clip(coef[0] + coef[1] * yy + coef[2] * zz, 0.05 * forces.mean(), None)
            layer = np.where(inside, pressure, 0.0)
    if not layer.any():  # two points, or a hull thinner than a raster cell: the segment
        ends = points[np.argsort(points @ (points[-1] - points[0]))[[0, -1]]]
        share = np.linspace(0, 1, max(int(np.linalg.norm(ends[1] - ends[0]) / (cell / 2)), 2))
        for s in share:
            _splat(layer, ends[0] + s * (ends[1] - ends[0]), 1.0)
    if not layer.any():
        return _gaussian(points.mean(axis=0), float(forces.sum()), cfg)
    layer *= forces.sum() / layer.sum()
    blurred = cv2.GaussianBlur(layer, (0, 0), cfg.footprint_sigma_m / cell, borderType=cv2.BORDER_CONSTANT)
    return blurred.reshape(PAD_ROWS, FINE, PAD_COLS, FINE).sum(axis=(1, 3))


def _splat(layer: np.ndarray, point: np.ndarray, weight: float) -> None:
    """Add ``weight`` at a pad point, shared bilinearly among the four nearest raster cells."""
    cell = PAD_PITCH_M / FINE
    u = (point[0] + PAD_ROWS * PAD_PITCH_M / 2) / cell - 0.5
    v = (point[1] + PAD_COLS * PAD_PITCH_M / 2) / cell - 0.5
    i, j = int(np.floor(u)), int(np.floor(v))
    for di, wi in ((0, 1 - (u - i)), (1, u - i)):
        for dj, wj in ((0, 1 - (v - j)), (1, v - j)):
            if 0 <= i + di < layer.shape[0] and 0 <= j + dj < layer.shape[1]:
                layer[i + di, j + dj] += weight * wi * wj


class TactileSensor:
    """One pad with its own gain and offset maps (from ``sensor_id``)."""

    def __init__(self, sensor_id: str, cfg: TactileConfig = TactileConfig()):
        self.sensor_id = sensor_id
        self.cfg = cfg
        rng = np.random.default_rng(sensor_seed(sensor_id))
        electrodes = rng.normal(0, cfg.electrode_sigma, (PAD_ROWS, 1)) + rng.normal(
            0, cfg.electrode_sigma, (1, PAD_COLS)
        )
        self.gain = np.exp(rng.normal(0, cfg.gain_sigma, PAD_SHAPE) + electrodes)  # (12, 32)
        self.baseline = np.clip(
            rng.normal(cfg.baseline_counts, cfg.baseline_sigma_counts, PAD_SHAPE), 5, 80
        )  # (12, 32) counts

    def response(self, forces_n: np.ndarray) -> np.ndarray:
        """Noise-free signal above baseline: (12, 32) newtons -> (12, 32) counts (float)."""
        c = self.cfg
        f = np.maximum(forces_n, 0.0) ** c.hill_exponent
        hill = f / (f + c.half_response_n**c.hill_exponent)
        signal = self.gain * hill * c.span_fraction * (ADC_MAX - self.baseline)
        padded = np.pad(signal, 1)
        neighbours = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
        electrode = signal.mean(axis=1, keepdims=True) + signal.mean(axis=0, keepdims=True)
        return signal + c.neighbour_crosstalk * neighbours + c.electrode_crosstalk * electrode

    def read(self, forces_n: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """One ADC frame: (12, 32) newtons -> (12, 32) uint16 counts in 0..1023.

        ``rng=None`` gives the noise-free reading (the session recorder adds the read noise
        itself, as it owns every per-sample random draw of a recording).
        """
        level = self.baseline + self.response(forces_n)
        if rng is not None:
            level = level + rng.normal(0, self.cfg.noise_counts, forces_n.shape)
        return np.clip(np.rint(level), 0, ADC_MAX).astype(np.uint16)
