"""In-hand mechanics the downstream tasks share: a grasp lock and friction-limited pivoting.

Simplification (stated in each task's docstring): MuJoCo's soft pinch grasp of a thin object
creeps and pivots unpredictably, so a held object is *locked*: once both pads press it with at
least ``on_n`` newtons it is welded to the wrist at its pose of that moment, and the weld lets go
when either pad's force falls under ``off_n`` (opening the fingers drops it). The pads still
touch the object's real geoms, so what they feel follows from the scene: where the object lies
between them, how hard the fingers squeeze and what the object's own joints push back.

In-hand rotation about the grasp axis (the finger-opening axis x through the grasp point) is the
one slip the lock allows: the torque that contacts with fixture geoms (a rack's face, a
sharpener's side) exert about that axis turns the object once it exceeds what the grip holds,
``hold_m * grip force`` (a torsional friction with an effective radius), at a rate proportional
to the excess (a quasi-static stick-slip law).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.sim.world.gripper import WRIST_BODY
from touchwild.sim.world.poses import axis_angle, quat_mul, rotate


def mj():
    """The mujoco module, imported on first use: importing the world's task registry (and so this
    package) must not import mujoco before the world has chosen its GL backend."""
    import mujoco

    return mujoco


def descends(model, body: int, root: int) -> bool:  # model: mujoco.MjModel
    """Whether ``body`` is ``root`` or one of its sub-bodies."""
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


def pad_forces_on(world, body: str) -> tuple[float, float]:
    """Normal force (N) each pad (left, right) exerts on ``body`` and its sub-bodies."""
    model, data = world.model, world.data
    root = world.body_id(body)
    force6 = np.zeros(6)
    out = [0.0, 0.0]
    for i in range(data.ncon):
        g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
        for pad, geom in enumerate(world.pad_geoms):
            other = g2 if g1 == geom else g1 if g2 == geom else -1
            if other >= 0 and descends(model, int(model.geom_bodyid[other]), root):
                mj().mj_contactForce(model, data, i, force6)
                out[pad] += max(float(force6[0]), 0.0)
    return out[0], out[1]


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def relative_pose(world, body: str) -> tuple[np.ndarray, np.ndarray]:
    """Pose of ``body`` in the wrist frame: position (3,), quaternion wxyz (4,)."""
    wp, wq = world.body_pos(WRIST_BODY), world.body_quat(WRIST_BODY)
    bp, bq = world.body_pos(body), world.body_quat(body)
    return rotate(_conj(wq), bp - wp), quat_mul(_conj(wq), bq)


@dataclass(frozen=True)
class GraspLock:
    """The weld that holds ``body`` in the hand while both pads press it."""

    body: str
    on_n: float = 1.0
    off_n: float = 0.4
    release_s: float = 0.08  # the grip must stay under ``off_n`` this long (contacts flicker)
    solref: str = "0.004 1"

    @property
    def name(self) -> str:
        return f"lock_{self.body}"

    def equality(self) -> str:
        """The MJCF weld (inactive until engaged), for the task's ``Part.equality``."""
        return (
            f'<weld name="{self.name}" body1="{WRIST_BODY}" body2="{self.body}" active="false" '
            f'solref="{self.solref}"/>'
        )

    def _eq(self, world) -> int:
        return mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_EQUALITY, self.name)

    def engaged(self, world) -> bool:
        return bool(world.data.eq_active[self._eq(world)])

    def engage(self, world) -> None:
        """Weld the body at its present pose in the hand."""
        eq = self._eq(world)
        pos, quat = relative_pose(world, self.body)
        world.model.eq_data[eq, 0:3] = 0.0
        world.model.eq_data[eq, 3:6] = pos
        world.model.eq_data[eq, 6:10] = quat
        world.model.eq_data[eq, 10] = 1.0
        world.data.eq_active[eq] = 1

    def release(self, world) -> None:
        world.data.eq_active[self._eq(world)] = 0

    def update(self, world, extras: dict) -> bool:
        """Engage or release from the pads' forces now; returns whether it holds."""
        grip = min(pad_forces_on(world, self.body))
        key = f"{self.name}_weak_since"
        if self.engaged(world):
            if grip >= self.off_n:
                extras[key] = None
            elif extras.get(key) is None:
                extras[key] = world.time_s
            elif world.time_s - extras[key] >= self.release_s:
                self.release(world)
                extras[key] = None
        elif grip >= self.on_n:
            self.engage(world)
        return self.engaged(world)

    def turn(self, world, angle_rad: float, pivot_wrist: np.ndarray) -> None:
        """Rotate the held pose by ``angle_rad`` about the wrist's x axis through ``pivot_wrist``."""
        eq = self._eq(world)
        turn = axis_angle((1.0, 0.0, 0.0), angle_rad)
        pos = world.model.eq_data[eq, 3:6].copy()
        quat = world.model.eq_data[eq, 6:10].copy()
        world.model.eq_data[eq, 3:6] = pivot_wrist + rotate(turn, pos - pivot_wrist)
        world.model.eq_data[eq, 6:10] = quat_mul(turn, quat)


@dataclass(frozen=True)
class Pivot:
    """Friction-limited in-hand rotation of a locked object pushed by fixture contacts."""

    hold_m: float = 0.0025  # holding torque per newton of grip (effective torsional radius)
    rate_rad_per_nm: float = 0.6  # rotation per control tick per N*m of excess torque
    max_step_rad: float = 0.015  # per control tick

    def step(self, world, lock: GraspLock, fixtures: set[int], pivot_wrist: np.ndarray) -> float:
        """Turn the held object if the fixtures' torque beats the grip; returns the turn (rad)."""
        if not lock.engaged(world):
            return 0.0
        wp, wq = world.body_pos(WRIST_BODY), world.body_quat(WRIST_BODY)
        pivot = wp + rotate(wq, pivot_wrist)
        axis = rotate(wq, (1.0, 0.0, 0.0))
        torque = fixture_torque(world, lock.body, fixtures, pivot, axis)
        grip = min(pad_forces_on(world, lock.body))
        excess = abs(torque) - self.hold_m * grip
        if excess <= 0:
            return 0.0
        angle = float(np.sign(torque) * min(self.rate_rad_per_nm * excess, self.max_step_rad))
        lock.turn(world, angle, pivot_wrist)
        return angle


def fixture_contacts(world, body: str, fixtures: set[int]):
    """Yield (contact index, sign) of every contact between ``body`` (or its children) and a fixture
    geom; ``sign`` turns the contact-frame force into the force on ``body``."""
    model, data = world.model, world.data
    root = world.body_id(body)
    for i in range(data.ncon):
        g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
        if g1 in fixtures and descends(model, int(model.geom_bodyid[g2]), root):
            yield i, 1.0  # the force acts on geom2 along the frame
        elif g2 in fixtures and descends(model, int(model.geom_bodyid[g1]), root):
            yield i, -1.0


def fixture_torque(world, body: str, fixtures: set[int], point: np.ndarray, axis: np.ndarray) -> float:
    """Torque (N*m) about ``axis`` through ``point`` that fixture geoms exert on ``body``."""
    data = world.data
    force6 = np.zeros(6)
    total = 0.0
    for i, sign in fixture_contacts(world, body, fixtures):
        mj().mj_contactForce(world.model, data, i, force6)
        frame = data.contact.frame[i].reshape(3, 3)
        force = sign * (frame.T @ force6[:3])
        total += float(np.dot(np.cross(data.contact.pos[i] - point, force), axis))
    return total


def fixture_force(world, body: str, fixtures: set[int]) -> float:
    """Total normal force (N) between ``body`` and the fixture geoms."""
    force6 = np.zeros(6)
    total = 0.0
    for i, _ in fixture_contacts(world, body, fixtures):
        mj().mj_contactForce(world.model, world.data, i, force6)
        total += max(float(force6[0]), 0.0)
    return total


def geom_ids(world, names) -> set[int]:
    return {mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_GEOM, n) for n in names}
