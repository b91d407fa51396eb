"""The robot interface of a deployment: pose and width out, pose, width and time in.

Poses are the camera's (7,) x, y, z, qx, qy, qz, qw in the robot's base frame, OpenCV axes, as the
dataset's ``pose``; an arm adapter converts its flange or TCP pose with its fixed camera mount.
Times are host-clock Unix nanoseconds, the clock of the pads' ``host_time_ns``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class RobotState:
    time_ns: int  # when the robot measured it, host clock
    pose: np.ndarray  # (7,) camera pose
    width_m: float  # the gripper's own width reading
    target_pose: np.ndarray  # (7,) the setpoint being executed
    target_width_m: float


@dataclass(frozen=True)
class Waypoint:
    time_ns: int  # when the robot should be there, host clock
    pose: np.ndarray  # (7,) camera pose
    width_m: float


class Robot(Protocol):
    def read(self) -> RobotState:
        """The newest measured state."""

    def send(self, waypoints: Sequence[Waypoint]) -> None:
        """Follow `waypoints` (increasing times) from the first one's time on, replacing later plans."""

    def hold(self) -> None:
        """Stop where the robot is: drop every plan, keep the current setpoint."""

    def end_reason(self) -> str | None:
        """Why the episode ended by itself (a simulated task's end), or None while it goes on."""

    def report(self) -> dict:
        """What the robot says of its episode, for the summary (a simulated task's stages, its lag)."""

    def close(self) -> None: ...
