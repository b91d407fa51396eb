"""Success rates with 95 % Wilson score intervals (well-behaved at 0/n and n/n, unlike the normal one)."""

from __future__ import annotations

import math
from dataclasses import dataclass

Z95 = 1.959963984540054  # the two-sided 95 % normal quantile


@dataclass(frozen=True)
class Rate:
    successes: int
    n: int
    low: float  # 95 % Wilson interval
    high: float

    @property
    def value(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    def as_dict(self) -> dict:
        return {
            "successes": self.successes,
            "n": self.n,
            "rate": self.value,
            "low": self.low,
            "high": self.high,
        }


def wilson(successes: int, n: int, z: float = Z95) -> Rate:
    """The Wilson score interval of `successes` out of `n` trials."""
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in 0..n, got {successes} of {n}")
    if n == 0:
        return Rate(0, 0, 0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return Rate(successes, n, max(0.0, centre - half), min(1.0, centre + half))
