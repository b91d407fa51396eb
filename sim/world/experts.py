"""Scripted experts: keyframe plans played back with minimum-jerk timing.

A task's expert reads the privileged initial state (object poses and sizes), draws its own
variations from the demo's random generator (approach heights, grasp offsets, forces, speeds)
and writes them as a :class:`Plan`. The plan is a function of time, so the same expert drives
a recorded demo and a closed-loop rollout alike.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from touchwild.sim.world.poses import slerp


@dataclass(frozen=True)
class Command:
    """What the hand asks for: wrist target pose (world) and finger width."""

    pos_m: np.ndarray  # (3,)
    quat_wxyz: np.ndarray  # (4,)
    width_m: float


@dataclass(frozen=True)
class Waypoint:
    duration_s: float  # time to get here from the previous waypoint
    command: Command
    phase: str


def min_jerk(s: float) -> float:
    """Minimum-jerk profile on [0, 1]: zero velocity and acceleration at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


class Plan:
    """A sequence of waypoints from a start command; ``command(t)`` interpolates them."""

    def __init__(self, start: Command):
        self.start = start
        self.waypoints: list[Waypoint] = []

    @property
    def last(self) -> Command:
        return self.waypoints[-1].command if self.waypoints else self.start

    @property
    def duration_s(self) -> float:
        return float(sum(w.duration_s for w in self.waypoints))

    def to(
        self, duration_s: float, phase: str, pos_m=None, quat_wxyz=None, width_m: float | None = None
    ) -> Plan:
        """Move to a new command in ``duration_s``; unspecified parts stay where they were."""
        last = self.last
        command = Command(
            pos_m=last.pos_m if pos_m is None else np.asarray(pos_m, dtype=float),
            quat_wxyz=last.quat_wxyz if quat_wxyz is None else np.asarray(quat_wxyz, dtype=float),
            width_m=last.width_m if width_m is None else float(width_m),
        )
        self.waypoints.append(Waypoint(float(duration_s), command, phase))
        return self

    def hold(self, duration_s: float, phase: str) -> Plan:
        return self.to(duration_s, phase)

    def scaled(self, factor: float) -> Plan:
        """The same path with every segment's duration multiplied by ``factor``."""
        out = Plan(self.start)
        out.waypoints = [replace(w, duration_s=w.duration_s * factor) for w in self.waypoints]
        return out

    def _locate(self, t_s: float) -> tuple[int, float]:
        elapsed = 0.0
        for i, w in enumerate(self.waypoints):
            if t_s < elapsed + w.duration_s:
                return i, (t_s - elapsed) / w.duration_s
            elapsed += w.duration_s
        return len(self.waypoints) - 1, 1.0

    def phase(self, t_s: float) -> str:
        return self.waypoints[self._locate(t_s)[0]].phase if self.waypoints else "hold"

    def command(self, t_s: float) -> Command:
        if not self.waypoints:
            return self.start
        i, s = self._locate(t_s)
        a = self.waypoints[i - 1].command if i > 0 else self.start
        b = self.waypoints[i].command
        k = min_jerk(s)
        return Command(
            pos_m=a.pos_m + k * (b.pos_m - a.pos_m),
            quat_wxyz=slerp(a.quat_wxyz, b.quat_wxyz, k),
            width_m=a.width_m + k * (b.width_m - a.width_m),
        )


def fit_to_duration(plan: Plan, duration_s: float, rng: np.random.Generator) -> Plan:
    """Start at once and end 0.3 s before the demo does (the recorder holds the start still
    through the QR lead-in, before time 0: ``touchwild.sim.qr_screen.LeadIn``).

    A plan too long for the demo is sped up, a short one is slowed by up to 25% (drawn) and then
    held, so demos of one task differ in tempo too.
    """
    room_s = max(duration_s - 0.3, 0.1)
    factor = float(rng.uniform(0.9, 1.25))
    if plan.duration_s * factor > room_s:
        factor = room_s / plan.duration_s
    return plan.scaled(factor)
