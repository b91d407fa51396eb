"""Taxel patterns the pad emulator streams: each maps (frame index, time) to (12, 32) counts."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from touchwild.formats.pads import ADC_MAX, PAD_COLS, PAD_ROWS, PAD_SHAPE, PAD_TAXELS

Pattern = Callable[[int, float, np.random.Generator], np.ndarray]  # -> (12, 32) uint16

_R, _C = np.mgrid[0:PAD_ROWS, 0:PAD_COLS]  # (12, 32) each


def press(index: int, t_s: float, rng: np.random.Generator) -> np.ndarray:
    """A resting baseline with ADC noise and a contact blob that slides and pulses (period 2 s)."""
    baseline = 40 + 3 * _R + rng.normal(0, 2.0, PAD_SHAPE)
    centre_r = 5.5 + 3 * np.sin(2 * np.pi * t_s / 5)
    centre_c = 15.5 + 10 * np.sin(2 * np.pi * t_s / 7)
    force = max(0.0, np.sin(np.pi * t_s / 2)) ** 2
    blob = 800 * force * np.exp(-((_R - centre_r) ** 2 / 6 + (_C - centre_c) ** 2 / 12))
    return np.clip(np.rint(baseline + blob), 0, ADC_MAX).astype(np.uint16)


def ramp(index: int, t_s: float, rng: np.random.Generator) -> np.ndarray:
    """Deterministic: taxel k of frame i reads (8 k + i) mod 1024 (tests recompute it)."""
    return ((np.arange(PAD_TAXELS) * 8 + index) % (ADC_MAX + 1)).astype(np.uint16).reshape(PAD_SHAPE)


def random(index: int, t_s: float, rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, ADC_MAX + 1, PAD_SHAPE, dtype=np.uint16)


def zeros(index: int, t_s: float, rng: np.random.Generator) -> np.ndarray:
    """What a shorted connector gives: every taxel reads 0."""
    return np.zeros(PAD_SHAPE, np.uint16)


PATTERNS: dict[str, Pattern] = {"press": press, "ramp": ramp, "random": random, "zeros": zeros}
