"""Shared pieces of the two in-hand reorientation tasks (test tube, pencil).

Both hold a rod (collision: a sphere chain along its local +z, bottom end at z = 0), turn it in
the grasp by pressing its lower end against a fixture's vertical face, then insert it into a
square socket. The in-hand angle ``theta`` is the angle of the rod's bottom direction from the
fingers' direction (wrist -z), positive toward wrist +y; 0 is parallel to the gripper.
"""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.downstream.grasp import (
    GraspLock,
    Pivot,
    descends,
    fixture_force,
    geom_ids,
    mj,
    relative_pose,
)
from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.gripper import WRIST_BODY
from touchwild.sim.world.poses import rotate, yaw

CONTACT_ON_N = 0.3  # a press against the face starts above this
CONTACT_OFF_N = 0.05  # and ends once it stays below this for CONTACT_GAP_S
CONTACT_GAP_S = 0.4


def in_hand_angle(world, body: str) -> float:
    """theta (rad) of the rod ``body`` in the hand now."""
    _, quat = relative_pose(world, body)
    bottom = -rotate(quat, (0.0, 0.0, 1.0))
    return float(np.arctan2(bottom[1], -bottom[2]))


def fixtures(world, scene, body: str) -> set[int]:
    """Every geom that is neither the gripper's nor the rod's (cached per episode)."""
    if "fixture_geoms" not in scene.extras:
        model = world.model
        wrist, rod = world.body_id(WRIST_BODY), world.body_id(body)
        scene.extras["fixture_geoms"] = {
            g
            for g in range(model.ngeom)
            if not descends(model, int(model.geom_bodyid[g]), wrist)
            and not descends(model, int(model.geom_bodyid[g]), rod)
        }
    return scene.extras["fixture_geoms"]


def grip_pivot(world, body: str) -> np.ndarray:
    """The point on the rod's axis nearest the pads' contact centroid, in the wrist frame."""
    points = [_pad_points_world(world, pad) for pad in (0, 1)]
    points = np.concatenate(points) if any(len(p) for p in points) else np.zeros((0, 3))
    pos, quat = relative_pose(world, body)
    axis = rotate(quat, (0.0, 0.0, 1.0))
    if not len(points):
        return pos
    wq = world.body_quat(WRIST_BODY)
    centre = rotate(wq * np.array([1.0, -1.0, -1.0, -1.0]), points.mean(axis=0) - world.body_pos(WRIST_BODY))
    return pos + axis * float(np.dot(centre - pos, axis))


def _pad_points_world(world, pad: int) -> np.ndarray:
    """(K, 3) world positions of the pad's contacts (same order as ``pad_load``)."""
    geom = world.pad_geoms[pad]
    n = world.data.ncon
    idx = np.flatnonzero((world.data.contact.geom1[:n] == geom) | (world.data.contact.geom2[:n] == geom))
    return world.data.contact.pos[idx].reshape(-1, 3)


class RodTracker:
    """Lock, pivot and press-episode bookkeeping for a held rod (state in ``scene.extras``)."""

    def __init__(self, body: str, face_geom: str, lock: GraspLock, pivot: Pivot = Pivot()):
        self.body, self.face_geom, self.lock, self.pivot = body, face_geom, lock, pivot

    def step(self, world, scene, t_s: float) -> None:
        ex = scene.extras
        was = self.lock.engaged(world)
        held = self.lock.update(world, ex)
        if held and not was:
            ex["pivot_wrist"] = grip_pivot(world, self.body)
            ex["released_at_s"] = None
            _release_stand(world, scene)
        if not held and was:
            ex["released_at_s"] = t_s
        if held:
            self.pivot.step(world, self.lock, fixtures(world, scene, self.body), ex["pivot_wrist"])
        self._episodes(world, scene, t_s)

    def _episodes(self, world, scene, t_s: float) -> None:
        """Count separate presses against the face: the paper's 'single reorientation'."""
        ex = scene.extras
        force = fixture_force(world, self.body, geom_ids(world, [self.face_geom]))
        if not ex.get("pressing") and force > CONTACT_ON_N:
            ex["pressing"], ex["presses"] = True, ex.get("presses", 0) + 1
            ex["quiet_since"] = None
        elif ex.get("pressing"):
            if force < CONTACT_OFF_N:
                ex["quiet_since"] = ex.get("quiet_since") or t_s
                if t_s - ex["quiet_since"] >= CONTACT_GAP_S:
                    ex["pressing"] = False
                    ex["press_ended"] = ex.get("presses", 0)
            else:
                ex["quiet_since"] = None


def _release_stand(world, scene) -> None:
    """Let go of the weld that kept the rod in its starting place (the hand has it now)."""
    eq = mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_EQUALITY, scene.extras.get("stand", ""))
    if eq >= 0:
        world.data.eq_active[eq] = 0


def reorient_path(
    plan: Plan,
    rng: np.random.Generator,
    scene_extras: dict,
    pivot_wrist: np.ndarray,
    psi: float,
    face_point: np.ndarray,
    normal: np.ndarray,
    arm_m: float,
    radius_m: float,
    contact_z: float,
    theta0: float,
    theta_goal: float,
) -> Plan:
    """Wrist keyframes that press the rod's bottom on a vertical face and sweep it to ``theta_goal``.

    The rod's bottom (``arm_m`` below the pivot along the rod) is kept a little into the face
    at height ``contact_z`` while theta falls, so the face's reaction turns the rod in the grasp.
    ``face_point``: a point of the face where the rod should touch; ``normal``: horizontal unit
    vector into the face. ``psi`` turns the wrist's +y onto ``normal`` (theta > 0 leans the rod
    toward it) or against it (theta < 0 leans the rod toward the face then).
    """
    quat = yaw(psi)
    lean = float(np.sign(np.dot(rotate(quat, (0.0, 1.0, 0.0)), normal)))
    scene_extras["reorient_goal"] = {"theta": theta_goal, "lean": lean, "arm": arm_m, "normal": normal}
    push = rng.uniform(0.001, 0.002)
    base = np.array([face_point[0], face_point[1], 0.0])

    def wrist_at(theta: float, gap: float) -> np.ndarray:
        pivot = base - normal * (radius_m + gap + arm_m * lean * np.sin(theta))
        pivot[2] = contact_z + arm_m * np.cos(theta)
        return pivot - rotate(quat, pivot_wrist)

    away = wrist_at(theta0, 0.02)
    plan.to(rng.uniform(1.2, 1.6), "transport", pos_m=away + [0, 0, 0.04], quat_wxyz=quat)
    plan.to(rng.uniform(0.6, 0.8), "approach", pos_m=away)
    plan.to(rng.uniform(0.5, 0.7), "press", pos_m=wrist_at(theta0, -push))
    for theta in np.linspace(theta0, theta_goal, 5)[1:]:
        plan.to(rng.uniform(0.45, 0.6), "reorient", pos_m=wrist_at(theta, -push))
    plan.hold(rng.uniform(0.6, 0.8), "reorient_hold")
    return plan.to(0.4, "retreat", pos_m=wrist_at(theta_goal, 0.006))


def reorient_feedback(world, scene, command: Command, phase: str, body: str) -> Command:
    """The expert's privileged correction while it holds the press: push on until the rod's
    in-hand angle reaches the goal (the pivot point it planned with is only approximately the
    grip's), as a person watching the pencil's tilt through their fingertips would."""
    ex = scene.extras
    goal = ex.get("reorient_goal")
    if phase != "reorient_hold" or goal is None:
        ex["reorient_push_m"] = 0.0
        return command
    theta, lean = in_hand_angle(world, body), goal["lean"]
    error = lean * (np.sin(theta) - np.sin(goal["theta"]))  # > 0: not turned far enough yet
    ex["reorient_push_m"] = float(np.clip(goal["arm"] * error, 0.0, 0.006))
    return Command(command.pos_m + goal["normal"] * ex["reorient_push_m"], command.quat_wxyz, command.width_m)


INSERT_PHASES = ("align", "insert")  # where the expert aims the rod's end over its socket (align_over)


def insert_path(plan: Plan, rng: np.random.Generator, over: np.ndarray, down_m: float) -> Plan:
    """Lift the rod to ``over``'s height, carry it to 0-15 mm beside ``over`` (a miss on purpose,
    in a drawn direction), hold there while ``align_over`` puts its end over the socket, then lower
    it ``down_m`` in 1.6-2.2 s, still aiming: the correction comes before the descent (as a person
    lines a pencil up before pushing it in), not during a fast one."""
    plan = plan.to(rng.uniform(0.5, 0.7), "lift", pos_m=[*plan.last.pos_m[:2], over[2]])
    heading = rng.uniform(0.0, 2 * np.pi)
    miss = rng.uniform(0.0, 0.015) * np.array([np.cos(heading), np.sin(heading), 0.0])
    return (
        plan.to(rng.uniform(0.7, 0.9), "transport", pos_m=over + miss)
        .hold(rng.uniform(0.4, 0.6), "align")
        .to(rng.uniform(1.6, 2.2), "insert", pos_m=over - [0, 0, down_m])
    )


def align_over(world, command: Command, body: str, target_xy: np.ndarray) -> Command:
    """The expert's privileged aim while inserting: put the rod's bottom end (where the hand
    holds it now, not where the plan assumed) over ``target_xy``."""
    in_hand = world.body_pos(body)[:2] - world.body_pos(WRIST_BODY)[:2]  # world-frame offset, metres
    return Command(np.array([*(target_xy - in_hand), command.pos_m[2]]), command.quat_wxyz, command.width_m)
