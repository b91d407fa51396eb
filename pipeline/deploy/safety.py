"""What stops a deployment, and the one place a stop is decided (first stop wins).

Limits (`config.SafetyLimits`): workspace bounds and a speed limit per control step on every
planned target, a gripper force limit on the pads' calibrated readings, stale observations (the
newest camera, pad or robot sample older than its bound), the policy's training range on the
proprioception it is given, and the stop key. Each :class:`Stop` names its limit and says what
was seen against what is allowed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from touchwild.formats.actions import pose_to_mat
from touchwild.formats.preprocess import PadCalibration
from touchwild.pipeline.deploy.config import SafetyLimits
from touchwild.pipeline.deploy.robot import Waypoint
from touchwild.pipeline.deploy.streams import Stream

PROPRIO_NAMES = ("x", "y", "z", *(f"rot6d[{i}]" for i in range(6)), "gripper_width")  # pose (9) + width
# the narrowest training half-range the range check takes (10,): 1 cm, 0.05 of rot6d, 5 mm of width. A
# dimension the demos barely varied (rot6d[0] in [0.9999, 1.0]) would stop on noise at a share of its own
MIN_HALF_RANGE = np.array([0.01] * 3 + [0.05] * 6 + [0.005])


@dataclass(frozen=True)
class Stop:
    limit: (
        str  # workspace, speed, gripper_force, stale_camera, stale_pad, stale_robot, observation_range, ...
    )
    message: str

    def as_dict(self) -> dict:
        return {"limit": self.limit, "message": self.message}


class Stops:
    """The first stop of an episode, from any thread; `event` wakes whoever waits on it (a stop,
    or the robot's own end of the episode)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.first: Stop | None = None
        self._lock = threading.Lock()

    def fire(self, stop: Stop) -> None:
        with self._lock:
            if self.first is None:
                self.first = stop
        self.event.set()


def _stale(stream: Stream, now_ns: int, limit_ms: float, limit: str, state: str = "") -> Stop | None:
    age_ns = stream.age_ns(now_ns)
    if age_ns is None or age_ns <= limit_ms * 1e6:
        return None
    why = "; ".join(part for part in (state, stream.note) if part)
    return Stop(
        limit,
        f"{stream.name}: the newest sample is {age_ns / 1e6:.0f} ms old (limit {limit_ms:.0f} ms)"
        + (f"; {why}" if why else ""),
    )


class SafetyMonitor:
    def __init__(self, limits: SafetyLimits, calibrations: tuple[PadCalibration, PadCalibration]):
        self.limits, self.calibrations = limits, calibrations

    def streams(
        self,
        now_ns: int,
        camera: Stream,
        pads: dict[str, Stream],
        robot: Stream,
        pad_state: Callable[[str], str],
    ) -> Stop | None:
        """Stale camera, pads or robot; the gripper's force from the pads' newest frames."""
        lim = self.limits
        checks = [
            lambda: _stale(camera, now_ns, lim.max_camera_age_ms, "stale_camera"),
            *(
                lambda s=s: _stale(pads[s], now_ns, lim.max_pad_age_ms, "stale_pad", pad_state(s))
                for s in pads
            ),
            lambda: _stale(robot, now_ns, lim.max_robot_age_ms, "stale_robot"),
            lambda: self.force(pads),
        ]
        for check in checks:
            stop = check()
            if stop is not None:
                return stop
        return None

    def force(self, pads: dict[str, Stream]) -> Stop | None:
        for stream, calibration in zip(pads.values(), self.calibrations):
            newest = stream.newest()
            if newest is None:
                continue
            load = float(calibration.apply(newest.value).mean())  # mean calibrated taxel, [0, 1]
            if load > self.limits.max_pad_load:
                return Stop(
                    "gripper_force",
                    f"{stream.name}: mean load {load:.2f} over the limit {self.limits.max_pad_load:.2f} "
                    "(calibrated taxels, 1 = saturated)",
                )
        return None

    def plan(
        self, waypoints: Sequence[Waypoint], from_pose: np.ndarray, from_ns: int, period_ns: int
    ) -> Stop | None:
        """Every target inside the workspace, and no faster than the speed limit's distance a control
        step from the one before it (the first: from the robot's setpoint `from_pose` (7,) at
        `from_ns`, over however many steps lie between them, at least one)."""
        lim = self.limits
        low, high = np.array(lim.workspace_min_m), np.array(lim.workspace_max_m)
        previous, previous_ns = pose_to_mat(from_pose), from_ns
        for k, w in enumerate(waypoints):
            xyz = w.pose[:3]
            if np.any(xyz < low) or np.any(xyz > high):
                return Stop(
                    "workspace",
                    f"target {k} at {np.round(xyz, 3).tolist()} m is outside the workspace "
                    f"{list(lim.workspace_min_m)} .. {list(lim.workspace_max_m)} m",
                )
            target = pose_to_mat(w.pose)
            steps = max((w.time_ns - previous_ns) / period_ns, 1.0)
            step_m = float(np.linalg.norm(target[:3, 3] - previous[:3, 3])) / steps
            cos = (np.trace(previous[:3, :3].T @ target[:3, :3]) - 1) / 2
            step_deg = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))) / steps
            if step_m > lim.max_step_m or step_deg > lim.max_step_deg:
                return Stop(
                    "speed",
                    f"target {k} moves {step_m * 1000:.0f} mm and {step_deg:.1f} deg a control step "
                    f"(limits {lim.max_step_m * 1000:.0f} mm, {lim.max_step_deg:.0f} deg)",
                )
            previous, previous_ns = target, w.time_ns
        return None

    def observation(self, proprio: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> Stop | None:
        """`proprio` (To, 10) (pose in the current frame and width) against the policy's training
        range: its normaliser's offset and scale (10,) map the range to [-1, 1], each half-range
        widened to `MIN_HALF_RANGE` at least."""
        normalised = (proprio - offset) / np.maximum(scale, MIN_HALF_RANGE)  # (To, 10)
        bound = 1.0 + 2 * self.limits.range_margin
        outside = np.argwhere(np.abs(normalised) > bound)
        if not len(outside):
            return None
        step, dim = (int(i) for i in outside[0])
        low, high = offset[dim] - scale[dim], offset[dim] + scale[dim]
        return Stop(
            "observation_range",
            f"observation step {step}: {PROPRIO_NAMES[dim]} = {proprio[step, dim]:.4f} is outside the "
            f"policy's training range [{low:.4f}, {high:.4f}] by more than {self.limits.range_margin:.0%} "
            "of it; the policy was not trained here: move the robot back into the demos' range",
        )
