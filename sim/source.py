"""What the session recorder needs from a world: the contract between recorder and sources.

The recorder (``touchwild.sim.recorder``) owns time: it decides when the camera exposes and
when each pad samples (each on its own drifting clock), overlays the QR lead-in, adds blur,
writes the raw session format and ``ground_truth/``. A source only simulates the scene.
Both the procedural OpenCV source and the MuJoCo world implement this protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class DemoSpec:
    """One demonstration to simulate."""

    task: str
    environment: str
    seed: int
    duration_s: float  # the task; a recorded video adds its lead-in before (sim.recorder)
    sensor_ids: tuple[str, str] = ("pad-L0", "pad-R0")  # (left, right)


class DemoSource(Protocol):
    """A simulated demonstration, advanced monotonically in true (host) time."""

    duration_s: float  # the task; a recorded video adds its lead-in before (sim.recorder)

    def advance(self, t_s: float) -> None:
        """Move the world to true time ``t_s`` seconds since the demo start (non-decreasing)."""

    def render(self) -> np.ndarray:
        """The wrist camera's view of the current state: (H, W, 3) uint8 BGR."""

    def tactile_counts(self) -> np.ndarray:
        """Both pads' raw readings now: (2, 12, 32) uint16 ADC counts, left then right."""

    def pose(self) -> np.ndarray:
        """Camera pose in the world now: (7,) float64 x, y, z [m], qx, qy, qz, qw."""

    def gripper_width(self) -> float:
        """The gripper's own width reading now, metres (trajectory.csv's ``gripper_width``).

        A real gripper's sensor reads the finger bases: squeezing an object, they close past the
        pads by the compliant fingers' give (the MuJoCo world: ``World.finger_base_width``, the
        servo setpoint; the procedural source closes ``squeeze_m`` past the object).
        """

    def state(self) -> dict[str, float]:
        """Privileged task state now (contact force, in-hand angle, ...) for ``ground_truth/``."""


class SourceFactory(Protocol):
    def __call__(self, spec: DemoSpec) -> DemoSource: ...
