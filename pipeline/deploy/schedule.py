"""Latency matching (UMI's deployment): a chunk timed from its observation's capture time.

Row i of a chunk predicted from an observation captured at t_obs is where the camera should be
at t_obs + (i + 1) / rate, as the env's ``step_chunk`` runs it (row 0 over the step after the
observation), led by the env's ``action_lead_s`` (``lead_chunk``). Rows due before
now + the robot's action latency can no longer be reached in time: they are dropped, and the
rest are scheduled on the robot's clock. A robot follows its plan through a
:class:`WaypointSchedule`: position linear and rotation slerped between waypoints, the last held.
"""

from __future__ import annotations

import bisect
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from touchwild.formats.actions import apply_action, lead_chunk
from touchwild.pipeline.deploy.robot import Waypoint
from touchwild.sim.world.poses import slerp


@dataclass(frozen=True)
class Plan:
    waypoints: list[Waypoint]  # the rows kept, in time order
    row_times_ns: np.ndarray  # (Ta,) int64 when each row is due
    dropped: int  # leading rows already past


def plan_chunk(
    chunk: np.ndarray,
    anchor_pose: np.ndarray,
    obs_time_ns: int,
    now_ns: int,
    rate_hz: float,
    lead_s: float = 0.0,
    action_latency_ns: int = 0,
) -> Plan:
    """(Ta, 10) chunk relative to `anchor_pose` (7,), observed at `obs_time_ns` -> the waypoints still
    reachable when sent at `now_ns` to a robot that acts `action_latency_ns` after a command."""
    led = lead_chunk(np.asarray(chunk, dtype=float), lead_s * rate_hz)  # (Ta, 10)
    period_ns = 1e9 / rate_hz
    times = obs_time_ns + np.rint(period_ns * np.arange(1, len(led) + 1)).astype(np.int64)  # (Ta,)
    due = now_ns + action_latency_ns
    dropped = int(np.sum(times < due))
    waypoints = []
    for row, time_ns in zip(led[dropped:], times[dropped:]):
        pose, width = apply_action(anchor_pose, row)
        waypoints.append(Waypoint(int(time_ns), pose, width))
    return Plan(waypoints, times, dropped)


def interpolate(a: Waypoint, b: Waypoint, time_ns: int) -> tuple[np.ndarray, float]:
    """The pose (7,) and width between waypoints `a` and `b` at `time_ns` (clamped to [a, b])."""
    span = max(b.time_ns - a.time_ns, 1)
    s = min(max((time_ns - a.time_ns) / span, 0.0), 1.0)
    xyz = a.pose[:3] + s * (b.pose[:3] - a.pose[:3])
    wxyz = slerp(a.pose[[6, 3, 4, 5]], b.pose[[6, 3, 4, 5]], s)
    return np.concatenate([xyz, wxyz[[1, 2, 3, 0]]]), a.width_m + s * (b.width_m - a.width_m)


class WaypointSchedule:
    """A robot's plan, shared between the loop (``replace``) and its servo thread (``at``)."""

    def __init__(self) -> None:
        self._waypoints: list[Waypoint] = []
        self._lock = threading.Lock()

    def replace(self, waypoints: Sequence[Waypoint]) -> None:
        """Keep the plan before the first new waypoint, then the new ones."""
        with self._lock:
            if waypoints:
                first = waypoints[0].time_ns
                self._waypoints = [w for w in self._waypoints if w.time_ns < first] + list(waypoints)

    def clear(self) -> None:
        with self._lock:
            self._waypoints = []

    def at(self, time_ns: int) -> tuple[np.ndarray, float] | None:
        """The target at `time_ns`: interpolated between the waypoints around it, the last one held
        after the plan; None before its first waypoint or with no plan."""
        with self._lock:
            points = self._waypoints
            if not points or time_ns < points[0].time_ns:
                return None
            if time_ns >= points[-1].time_ns:
                return points[-1].pose.copy(), points[-1].width_m
            after = bisect.bisect_right([w.time_ns for w in points], time_ns)  # 1 <= after < len
            return interpolate(points[after - 1], points[after], time_ns)
