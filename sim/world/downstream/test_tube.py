"""Test Tube Collection: grasp a partly buried tube, reorient it ~70 deg on the rack, insert it.

Scene (randomised as the paper's appendix lists): the gripper's start pose; a box of static
clutter in which the tube lies inclined, its bottom on the floor among the clutter and its cork
end on the near wall, protruding; the tube's length, radius, place and heading; the cork's
colour (dark to pale wood); the rack's place, heading, height and slot clearance (0.6-1.2 mm).
The tube is glass-clear (alpha 0.15-0.3), so the camera sees mostly its cork.

Stages (paper columns): Grasp (the tube held and lifted clear of the box), Reorient (the first
press against the rack's front face ends with the tube within 8 deg of parallel to the fingers;
a wrong first press is not undone by a second one), Insert (let go in the slot and resting in it,
fully down and upright), Whole Task.

Physics simplified: the tube is wedged in place (a weld to the world) until the hand holds it;
the held tube is locked to the hand (``grasp.GraspLock``) and turns in the grasp only by the
friction-limited pivot law (``grasp.Pivot``) under the rack's push. Its contact shape is a chain
of spheres, so the pads feel its line at its true in-hand angle.
"""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.downstream.base import DownstreamTask
from touchwild.sim.world.downstream.grasp import GraspLock
from touchwild.sim.world.downstream.inhand import (
    INSERT_PHASES,
    RodTracker,
    align_over,
    in_hand_angle,
    insert_path,
    reorient_feedback,
    reorient_path,
)
from touchwild.sim.world.downstream.shapes import RIGID, colour, socket, sphere_chain
from touchwild.sim.world.experts import Plan
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import axis_angle, rotate, yaw
from touchwild.sim.world.tasks.base import Scene, squeeze_width, start_command

FLOOR_Z = 0.004
WALL_M = 0.006
REORIENT_TOL_RAD = np.radians(8.0)
SETTLE_S = 0.6


class TestTubeTask(DownstreamTask):
    name = "test_tube_collection"
    description = "grasp a test tube from a cluttered box, reorient it on the rack's edge, insert it"
    stages = ("Grasp", "Reorient", "Insert")
    hidden_variable = "in_hand_angle_deg"
    demo_duration_s = 19.0
    max_duration_s = 30.0
    lock = GraspLock("tube", on_n=1.0, off_n=0.4)
    oracle_values = ("in_hand_angle_deg", "held", "presses")
    oracle_goals = (("tube", "slot"),)

    def build(self, rng: np.random.Generator) -> Scene:
        length, radius = rng.uniform(0.1, 0.12), rng.uniform(0.0075, 0.009)
        wall_h = rng.uniform(0.028, 0.036)
        box_yaw = rng.uniform(-0.5, 0.5)
        box_xy = np.array([rng.uniform(-0.08, 0.0), rng.uniform(0.02, 0.08)])
        # tube: bottom sphere on the floor, top sphere on the near wall's top
        span = length - 2 * radius
        rise = wall_h - FLOOR_Z
        beta = float(np.arcsin(rise / span))
        run = span * np.cos(beta)
        half = np.array([0.07, 0.5 * run + 0.03])
        wall_y = -half[1] + WALL_M / 2  # near wall centre, box frame
        top_local = np.array([rng.uniform(-0.02, 0.02), wall_y, wall_h + radius])
        bottom_local = top_local + [0.0, run, -rise]
        box_q = yaw(box_yaw)
        to_world = lambda p: np.append(box_xy, 0.0) + rotate(box_q, p)
        direction = rotate(box_q, np.array([0.0, -run, rise]) / span)  # bottom -> cork
        bottom = to_world(bottom_local) - radius * direction  # the rod's local origin: its bottom end
        tube_q = _quat_from_z(direction)
        cork_rgb = rng.uniform(0.25, 0.95) * np.array([1.0, rng.uniform(0.6, 0.8), rng.uniform(0.3, 0.5)])
        glass = f"0.85 0.92 0.97 {rng.uniform(0.15, 0.3):.2f}"
        tube = (
            f'<body name="tube" pos="{vec(bottom)}" quat="{vec(tube_q)}"><freejoint name="tube_free"/>'
            f'<geom type="cylinder" fromto="0 0 {radius:.4f} 0 0 {length - 0.012:.4f}" size="{radius:.4f}" '
            f'rgba="{glass}" contype="0" conaffinity="0" mass="0"/>'
            f'<geom type="sphere" pos="0 0 {radius:.4f}" size="{radius:.4f}" rgba="{glass}" contype="0" '
            f'conaffinity="0" mass="0"/>'
            f'<geom name="cork" type="cylinder" fromto="0 0 {length - 0.014:.4f} 0 0 {length:.4f}" '
            f'size="{radius + 0.0006:.4f}" rgba="{vec(np.clip(cork_rgb, 0, 1))} 1" '
            'contype="0" conaffinity="0" mass="0"/>'
            f"{sphere_chain(length, radius, 0.006, 900, friction=0.9)}</body>"
        )
        grasp_s = rng.uniform(0.04, 0.05)  # grasp point from the cork end, along the tube
        box = self._box(rng, box_xy, box_yaw, half, wall_h, top_local, bottom_local, radius, grasp_s / span)
        rack, slot, face_point, normal = self._rack(rng, radius, box_xy)
        part = Part(
            bodies=[box, tube, rack],
            equality=[self.lock.equality(), '<weld name="tube_stand" body1="tube" solref="0.004 1"/>'],
        )
        start = start_command(rng, tuple(box_xy + [0.0, -0.05]))
        grasp = bottom + direction * (length - grasp_s)
        return Scene(
            part,
            start,
            "tube",
            sizes={"length": length, "radius": radius, "beta": beta, "arm": length - grasp_s - radius},
            extras={
                "grasp": grasp,
                "heading": float(np.arctan2(-direction[1], -direction[0])),
                "slot": slot,
                "face_point": face_point,
                "normal": normal,
                "stand": "tube_stand",
                "wall_h": wall_h,
            },
        )

    def _box(self, rng, box_xy, box_yaw, half, wall_h, top, bottom, radius, grasp_frac) -> str:
        hz = wall_h / 2
        walls = [
            ((0, -half[1] + WALL_M / 2), (half[0], WALL_M / 2)),
            ((0, half[1] - WALL_M / 2), (half[0], WALL_M / 2)),
            ((-half[0] + WALL_M / 2, 0), (WALL_M / 2, half[1])),
            ((half[0] - WALL_M / 2, 0), (WALL_M / 2, half[1])),
        ]
        tint = colour(rng, 0.3, 0.7)
        geoms = [
            f'<geom type="box" pos="0 0 {FLOOR_Z / 2}" size="{vec(half)} {FLOOR_Z / 2}" '
            f'rgba="{tint}" {RIGID}/>'
        ]
        geoms += [
            f'<geom type="box" pos="{vec(p)} {hz:.4f}" size="{vec(s)} {hz:.4f}" rgba="{tint}" {RIGID}/>'
            for p, s in walls
        ]
        axis = (bottom - top)[:2] / np.linalg.norm((bottom - top)[:2])
        # clutter beside the tube's buried half, clear of the fingers
        for _ in range(int(rng.integers(5, 9))):
            size = rng.uniform(0.006, 0.012)
            run = float(np.linalg.norm((bottom - top)[:2]))
            along = rng.uniform(grasp_frac + (0.0125 + size + 0.004) / run, 1.0)
            centre = top[:2] + along * (bottom - top)[:2]
            offset = (radius + size + rng.uniform(0.001, 0.01)) * rng.choice([-1, 1])
            xy = centre + offset * np.array([-axis[1], axis[0]])
            if np.any(np.abs(xy) > half - WALL_M - size):
                continue
            kind = rng.choice(["sphere", "box", "cylinder"])
            dims = (
                f"{size:.4f}"
                if kind == "sphere"
                else f"{size:.4f} {size:.4f}"
                if kind == "cylinder"
                else f"{size:.4f} {size * 0.8:.4f} {size:.4f}"
            )
            geoms.append(
                f'<geom type="{kind}" pos="{vec(xy)} {FLOOR_Z + size:.4f}" size="{dims}" '
                f'euler="0 0 {rng.uniform(0, 3):.2f}" rgba="{colour(rng)}" {RIGID}/>'
            )
        return f'<body name="box" pos="{vec(box_xy)} 0" quat="{vec(yaw(box_yaw))}">{"".join(geoms)}</body>'

    def _rack(self, rng, radius, box_xy):
        height = rng.uniform(0.06, 0.08)
        depth = rng.uniform(0.045, 0.05)
        clearance = rng.uniform(0.0006, 0.0012)
        rack_yaw = rng.uniform(-0.4, 0.4)
        centre = np.array([box_xy[0] + rng.uniform(0.17, 0.22), rng.uniform(0.05, 0.12)])
        q = yaw(rack_yaw)
        slot_y = 0.012 + radius
        inner = radius + clearance
        front = (
            f'<geom name="rack_face" type="box" pos="0 0.004 {height / 2:.4f}" '
            f'size="0.07 0.004 {height / 2:.4f}" '
            f'rgba="0.92 0.92 0.95 1" friction="0.05 0.01 0.001" {RIGID}/>'
        )
        base_h = (height - depth - 0.006) / 2
        block = (
            f'<geom type="box" pos="0 {slot_y:.4f} {base_h:.4f}" '
            f'size="0.07 {inner + 0.006:.4f} {base_h:.4f}" '
            f'rgba="0.92 0.92 0.95 1" {RIGID}/>'
        )
        holes = "".join(
            f'<geom type="box" pos="{dx:.3f} {slot_y:.4f} {height + 0.0005:.4f}" '
            f'size="{inner:.4f} {inner:.4f} 0.0005" '
            f'rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>'
            for dx in (-0.04, 0.04)
        )
        body = (
            f'<body name="rack" pos="{vec(centre)} 0" quat="{vec(q)}">{front}{block}{holes}'
            f'<body name="slot" pos="0 {slot_y:.4f} {height:.4f}">'
            f"{socket('slot', inner, depth, 0.006, '0.92 0.92 0.95 1')}</body></body>"
        )
        slot = np.append(centre, 0.0) + rotate(q, (0.0, slot_y, height))
        face_point = np.append(centre, 0.0) + rotate(q, (0.0, 0.0, height))
        normal = rotate(q, (0.0, 1.0, 0.0))
        return (
            body,
            {"xy": slot[:2], "top_z": height, "depth": depth, "clearance": clearance},
            face_point,
            normal,
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        s, ex = scene.sizes, scene.extras
        radius, arm = s["radius"], s["arm"]
        grasp, heading = ex["grasp"], ex["heading"]
        psi = heading - np.pi / 2  # the wrist's +y along the tube, toward its bottom
        wrist_z = max(FLOOR_Z + 0.124, grasp[2] + 0.085)
        pivot = np.array([0.0, 0.0, grasp[2] - wrist_z])
        theta0 = np.pi / 2 - s["beta"]
        at = np.array([grasp[0], grasp[1], wrist_z])
        plan = (
            Plan(scene.start)
            .to(
                rng.uniform(1.0, 1.4),
                "approach",
                pos_m=at + [0, 0, rng.uniform(0.06, 0.09)],
                quat_wxyz=yaw(psi),
                width_m=2 * radius + rng.uniform(0.026, 0.032),
            )
            .to(rng.uniform(0.7, 1.0), "descend", pos_m=at)
            .to(rng.uniform(0.4, 0.6), "grasp", width_m=squeeze_width(2 * radius, rng.uniform(6, 9)))
            .hold(rng.uniform(0.2, 0.4), "grasp")
            .to(rng.uniform(0.8, 1.1), "lift", pos_m=at + [0, 0, rng.uniform(0.08, 0.1)])
        )
        face_point, normal, slot = ex["face_point"], ex["normal"], ex["slot"]
        psi_rack = float(np.arctan2(normal[1], normal[0])) - np.pi / 2
        contact_z = slot["top_z"] - rng.uniform(0.008, 0.012)
        plan = reorient_path(
            plan,
            rng,
            scene.extras,
            pivot,
            psi_rack,
            face_point,
            normal,
            arm,
            radius,
            contact_z,
            theta0,
            -np.radians(rng.uniform(0.0, 1.0)),
        )
        quat = yaw(psi_rack)
        bottom_over = slot["top_z"] + rng.uniform(0.012, 0.018)
        over = np.append(slot["xy"], bottom_over + arm + radius) - rotate(quat, pivot)
        over[:2] += rng.normal(0, 0.0003, 2)
        depth = min(rng.uniform(0.02, 0.028), arm - 0.02)
        return (
            insert_path(plan, rng, over, bottom_over - slot["top_z"] + depth)
            .hold(0.2, "insert")
            .to(0.4, "release", width_m=2 * radius + 0.02)
            .to(0.7, "retreat", pos_m=over + [0, 0, 0.04])
        )

    def refine(self, world, scene: Scene, command, phase: str):
        if phase in INSERT_PHASES and self.lock.engaged(world):
            return align_over(world, command, "tube", scene.extras["slot"]["xy"])
        return reorient_feedback(world, scene, command, phase, "tube")

    def track(self, world, scene: Scene, t_s: float) -> None:
        ex = scene.extras
        RodTracker("tube", "rack_face", self.lock).step(world, scene, t_s)
        held = self.lock.engaged(world)
        if held and self.decided(scene, "Grasp") is None:
            lowest = min(world.body_pos("tube")[2], self._cork_z(world, scene))
            if lowest > ex["wall_h"] + 0.005:
                self.decide(scene, "Grasp", True)
        if ex.get("press_ended") == 1 and self.decided(scene, "Reorient") is None:
            self.decide(scene, "Reorient", abs(in_hand_angle(world, "tube")) <= REORIENT_TOL_RAD)
        released = ex.get("released_at_s")
        if released is not None and not held and t_s - released >= SETTLE_S:
            if self.inserted(world, scene):
                self.decide(scene, "Insert", True)
                self.fail_rest(scene, "done")
            else:
                self.fail_rest(scene, "dropped")

    def _cork_z(self, world, scene) -> float:
        return float(
            world.body_pos("tube")[2] + rotate(world.body_quat("tube"), (0, 0, scene.sizes["length"]))[2]
        )

    def inserted(self, world, scene: Scene) -> bool:
        slot = scene.extras["slot"]
        bottom = world.body_pos("tube")
        axis = rotate(world.body_quat("tube"), (0.0, 0.0, 1.0))
        at_top = bottom + axis * (slot["top_z"] - bottom[2]) / max(axis[2], 1e-3)
        return bool(
            axis[2] > np.cos(np.radians(10))
            and np.linalg.norm(at_top[:2] - slot["xy"]) < 0.004
            and bottom[2] < slot["top_z"] - slot["depth"] + 0.008
        )

    def oracle_points(self, world, scene: Scene) -> dict[str, np.ndarray]:
        slot, s = scene.extras["slot"], scene.sizes
        bottom, axis = world.body_pos("tube"), rotate(world.body_quat("tube"), (0.0, 0.0, 1.0))
        return {
            "tube": bottom,
            "grasp": bottom + axis * (s["arm"] + s["radius"]),  # where the expert takes it
            "face": scene.extras["face_point"],
            "slot": np.append(slot["xy"], slot["top_z"]),
        }

    def oracle_axes(self, world, scene: Scene) -> dict[str, np.ndarray]:
        return {"tube": rotate(world.body_quat("tube"), (0.0, 0.0, 1.0)), "face": scene.extras["normal"]}

    def task_state(self, world, scene: Scene) -> dict[str, float]:
        held = self.lock.engaged(world)
        return {
            "in_hand_angle_deg": float(np.degrees(in_hand_angle(world, "tube"))) if held else 0.0,
            "held": float(held),
            "presses": float(scene.extras.get("presses", 0)),
        }


def _quat_from_z(direction: np.ndarray) -> np.ndarray:
    """A quaternion turning local +z onto ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    d = direction / np.linalg.norm(direction)
    axis = np.cross(z, d)
    if np.linalg.norm(axis) < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if d[2] > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    return axis_angle(axis, float(np.arccos(np.clip(np.dot(z, d), -1, 1))))
