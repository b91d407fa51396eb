"""A piezoresistive taxel pad: contact forces in, 10-bit ADC counts out (plain numpy).

Chain, per pad frame:
1. footprint: each contact's normal force is spread over the 12x32 grid (2 mm pitch) by a
   Gaussian whose width grows with the force (a soft skin's contact patch grows as it is pressed);
   the grid sums the force each taxel carries, newtons.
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

import numpy as np

from touchwild.sim.world.gripper import PAD_COLS, PAD_PITCH_M, PAD_ROWS

ADC_MAX = 1023
_erf = np.vectorize(erf)  # 44 values per contact: no need for scipy


@dataclass(frozen=True)
class TactileConfig:
    footprint_sigma_m: float = 0.0012  # contact patch spread at vanishing force
    footprint_growth_m2_per_n: float = 4e-7  # sigma^2 grows by this per newton
    half_response_n: float = 0.5  # taxel force (on 4 mm^2) that gives half of the span
    hill_exponent: float = 1.3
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


def force_map(yz_m: np.ndarray, normal_n: np.ndarray,
              cfg: TactileConfig = TactileConfig()) -> np.ndarray:
    """Spread contact forces over the grid: (K, 2), (K,) -> (12, 32) newtons per taxel.

    The Gaussian is integrated over each 2 mm cell (error functions), so a contact's force is
    conserved while its patch lies on the pad and falls off the edge when it does not.
    """
    rows, cols = taxel_centres_m()
    out = np.zeros((PAD_ROWS, PAD_COLS))
    half = PAD_PITCH_M / 2
    for (y, z), f in zip(yz_m, normal_n):
        if f <= 0:
            continue
        sigma = sqrt(cfg.footprint_sigma_m ** 2 + cfg.footprint_growth_m2_per_n * f)
        scale = sqrt(2) * sigma
        wy = 0.5 * (_erf((rows - y + half) / scale) - _erf((rows - y - half) / scale))  # (12,)
        wz = 0.5 * (_erf((cols - z + half) / scale) - _erf((cols - z - half) / scale))  # (32,)
        out += f * np.outer(wy, wz)
    return out


class TactileSensor:
    """One pad with its own gain and offset maps (from ``sensor_id``)."""

    def __init__(self, sensor_id: str, cfg: TactileConfig = TactileConfig()):
        self.sensor_id = sensor_id
        self.cfg = cfg
        rng = np.random.default_rng(sensor_seed(sensor_id))
        electrodes = (rng.normal(0, cfg.electrode_sigma, (PAD_ROWS, 1))
                      + rng.normal(0, cfg.electrode_sigma, (1, PAD_COLS)))
        self.gain = np.exp(rng.normal(0, cfg.gain_sigma, (PAD_ROWS, PAD_COLS)) + electrodes)  # (12, 32)
        self.baseline = np.clip(rng.normal(cfg.baseline_counts, cfg.baseline_sigma_counts,
                                           (PAD_ROWS, PAD_COLS)), 5, 80)  # (12, 32) counts

    def response(self, forces_n: np.ndarray) -> np.ndarray:
        """Noise-free signal above baseline: (12, 32) newtons -> (12, 32) counts (float)."""
        c = self.cfg
        f = np.maximum(forces_n, 0.0) ** c.hill_exponent
        hill = f / (f + c.half_response_n ** c.hill_exponent)
        signal = self.gain * hill * c.span_fraction * (ADC_MAX - self.baseline)
        padded = np.pad(signal, 1)
        neighbours = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
        electrode = (signal.mean(axis=1, keepdims=True) + signal.mean(axis=0, keepdims=True))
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
