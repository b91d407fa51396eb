"""Pencil Insertion: reorient an inclined pencil on the sharpener's side, insert it in the hole.

Scene (randomised as the paper's appendix lists): the gripper's start pose; the pencil's length,
radius, colour, incline in the grasp (10-30 deg either way) and where along it the fingers hold
it (low: near its top, so its upper part is hidden between the fingers); the sharpener's place,
heading and height; the hole's clearance (0.8-2 mm). Stages: Reorient (the first press against
the sharpener's side ends with the pencil within 5 deg of parallel to the fingers), Insert (the
tip at least 12 mm down the hole, upright), Whole Task.

Physics simplified as for the test tube: the pencil starts locked in the grasp
(``grasp.GraspLock``) and turns only by the friction-limited pivot law (``grasp.Pivot``) under
the sharpener's push; its contact shape is a chain of spheres, so the pads feel its line.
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
from touchwild.sim.world.downstream.shapes import RIGID, colour, sphere_chain
from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.gripper import PAD_CENTER_Z_M
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import axis_angle, quat_mul, rotate, yaw
from touchwild.sim.world.tasks.base import Scene, squeeze_width

REORIENT_TOL_RAD = np.radians(5.0)
INSERT_DEPTH_M = 0.012


class PencilTask(DownstreamTask):
    name = "pencil_insertion"
    description = "reorient an inclined pencil against the sharpener's side and insert it"
    stages = ("Reorient", "Insert")
    hidden_variable = "in_hand_angle_deg"
    demo_duration_s = 13.0
    max_duration_s = 24.0
    lock = GraspLock("pencil", on_n=1.0, off_n=0.4)
    oracle_values = ("in_hand_angle_deg", "held", "presses")
    oracle_goals = (("pencil", "hole"),)

    def build(self, rng: np.random.Generator) -> Scene:
        length, radius = rng.uniform(0.12, 0.15), rng.uniform(0.0035, 0.0042)
        theta0 = float(rng.choice([-1, 1]) * rng.uniform(np.radians(10), np.radians(30)))
        above = rng.uniform(0.012, 0.025)  # pencil above the grasp point: hidden by the fingers
        grip_z = PAD_CENTER_Z_M + rng.uniform(0.0, 0.015)  # grasp point on the pad, wrist frame
        psi = rng.uniform(-0.5, 0.5)
        wrist = np.array(
            [rng.uniform(-0.1, -0.04), rng.uniform(-0.06, 0.0), rng.uniform(0.27, 0.31)]
        )  # tip clear of the table
        quat = yaw(psi)
        grip_w = np.array([0.0, rng.uniform(-0.004, 0.004), grip_z])  # wrist frame
        bottom_dir = np.array([0.0, np.sin(theta0), -np.cos(theta0)])  # wrist frame
        arm = length - above
        origin = wrist + rotate(quat, grip_w + bottom_dir * arm)  # the pencil's bottom (tip) end
        pencil_q = quat_mul(quat, axis_angle((1, 0, 0), theta0))  # local +z: tip -> top
        body = (
            f'<body name="pencil" pos="{vec(origin)}" quat="{vec(pencil_q)}"><freejoint name="pencil_free"/>'
            f'<geom type="cylinder" fromto="0 0 0.012 0 0 {length:.4f}" size="{radius:.4f}" '
            f'rgba="{colour(rng, 0.5, 0.95)}" '
            f'contype="0" conaffinity="0" mass="0"/>'
            f'<geom type="cylinder" fromto="0 0 0.0 0 0 0.012" size="{radius * 0.6:.4f}" '
            'rgba="0.85 0.7 0.5 1" '
            f'contype="0" conaffinity="0" mass="0"/>'
            f"{sphere_chain(length, radius, 0.004, 700, friction=0.8)}</body>"
        )
        sharp, hole, face_point, normal = self._sharpener(rng, radius, wrist)
        start = Command(wrist, quat, squeeze_width(2 * radius, rng.uniform(6, 9)))
        part = Part(
            bodies=[body, sharp],
            equality=[self.lock.equality(), '<weld name="pencil_stand" body1="pencil" solref="0.004 1"/>'],
        )
        return Scene(
            part,
            start,
            "pencil",
            start_width_m=2 * radius,
            sizes={"length": length, "radius": radius, "arm": arm - radius, "theta0": theta0},
            extras={
                "hole": hole,
                "face_point": face_point,
                "normal": normal,
                "stand": "pencil_stand",
                "grip_w": grip_w,
            },
        )

    def _sharpener(self, rng, radius, wrist):
        height = rng.uniform(0.04, 0.06)
        half = np.array([rng.uniform(0.025, 0.035), rng.uniform(0.02, 0.03)])
        q_yaw = rng.uniform(-0.5, 0.5)
        centre = np.array([wrist[0] + rng.uniform(0.14, 0.2), rng.uniform(0.06, 0.12)])
        clearance = rng.uniform(0.0008, 0.002)
        inner, depth = radius + clearance, 0.025
        tint = colour(rng, 0.2, 0.9)
        wall_t = half[1] - inner  # the side whose face the pencil is pressed on: local -y
        geoms = (
            f'<geom name="sharpener_face" type="box" pos="0 {-half[1] + wall_t / 2:.4f} {height / 2:.4f}" '
            f'size="{half[0]:.4f} {wall_t / 2:.4f} {height / 2:.4f}" rgba="{tint}" '
            f'friction="0.1 0.01 0.001" {RIGID}/>'
            f'<geom type="box" pos="0 {half[1] - wall_t / 2:.4f} {height / 2:.4f}" '
            f'size="{half[0]:.4f} {wall_t / 2:.4f} {height / 2:.4f}" '
            f'rgba="{tint}" {RIGID}/>'
            f'<geom type="box" pos="0 0 {(height - depth) / 2:.4f}" '
            f'size="{half[0]:.4f} {inner:.4f} {(height - depth) / 2:.4f}" '
            f'rgba="{tint}" {RIGID}/>'
        )
        for sign in (-1, 1):
            geoms += (
                f'<geom type="box" pos="{sign * (half[0] + inner) / 2:.4f} 0 {height - depth / 2:.4f}" '
                f'size="{(half[0] - inner) / 2:.4f} {inner:.4f} {depth / 2:.4f}" rgba="{tint}" {RIGID}/>'
            )
        body = f'<body name="sharpener" pos="{vec(centre)} 0" quat="{vec(yaw(q_yaw))}">{geoms}</body>'
        q = yaw(q_yaw)
        hole = {"xy": centre, "top_z": height, "depth": depth, "clearance": clearance}
        face_point = np.append(centre, 0.0) + rotate(q, (0.0, -half[1], height))
        normal = rotate(q, (0.0, 1.0, 0.0))
        return body, hole, face_point, normal

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        s, ex = scene.sizes, scene.extras
        theta0, normal = s["theta0"], ex["normal"]
        lean = 1.0 if theta0 > 0 else -1.0  # press from the side the pencil leans to
        psi = float(np.arctan2(normal[1], normal[0])) - np.pi / 2 + (0.0 if lean > 0 else np.pi)
        contact_z = ex["hole"]["top_z"] - rng.uniform(0.008, 0.014)
        plan = Plan(scene.start).hold(rng.uniform(0.2, 0.5), "hold")
        plan = reorient_path(
            plan,
            rng,
            scene.extras,
            ex["grip_w"],
            psi,
            ex["face_point"],
            normal,
            s["arm"],
            s["radius"],
            contact_z,
            theta0,
            -lean * np.radians(rng.uniform(0.0, 1.0)),
        )
        return self._insert(plan, rng, scene, ex["grip_w"], psi)

    def _insert(self, plan: Plan, rng, scene: Scene, pivot: np.ndarray, psi: float) -> Plan:
        s, hole = scene.sizes, scene.extras["hole"]
        quat = yaw(psi)
        tip_over = hole["top_z"] + rng.uniform(0.01, 0.015)
        over = np.append(hole["xy"], tip_over + s["arm"] + s["radius"]) - rotate(quat, pivot)
        depth = rng.uniform(INSERT_DEPTH_M + 0.004, 0.02)
        down = tip_over - hole["top_z"] + depth
        return insert_path(plan, rng, over, down).hold(rng.uniform(0.3, 0.5), "insert")

    def refine(self, world, scene: Scene, command, phase: str):
        if phase in INSERT_PHASES and self.lock.engaged(world):
            return align_over(world, command, "pencil", scene.extras["hole"]["xy"])
        return reorient_feedback(world, scene, command, phase, "pencil")

    def track(self, world, scene: Scene, t_s: float) -> None:
        ex = scene.extras
        RodTracker("pencil", "sharpener_face", self.lock).step(world, scene, t_s)
        if ex.get("press_ended") == 1 and self.decided(scene, "Reorient") is None:
            self.decide(scene, "Reorient", abs(in_hand_angle(world, "pencil")) <= REORIENT_TOL_RAD)
        if ex.get("released_at_s") is not None and not self.lock.engaged(world):
            self.fail_rest(scene, "dropped")
        if self.inserted(world, scene):
            self.decide(scene, "Insert", True)
            self.fail_rest(scene, "done")

    def inserted(self, world, scene: Scene) -> bool:
        hole = scene.extras["hole"]
        tip = world.body_pos("pencil")
        axis = rotate(world.body_quat("pencil"), (0.0, 0.0, 1.0))
        return bool(
            axis[2] > np.cos(np.radians(8))
            and np.linalg.norm(tip[:2] - hole["xy"]) < hole["clearance"] + 0.002
            and tip[2] < hole["top_z"] - INSERT_DEPTH_M
        )

    def oracle_points(self, world, scene: Scene) -> dict[str, np.ndarray]:
        hole = scene.extras["hole"]
        return {
            "pencil": world.body_pos("pencil"),
            "face": scene.extras["face_point"],
            "hole": np.append(hole["xy"], hole["top_z"]),
        }

    def oracle_axes(self, world, scene: Scene) -> dict[str, np.ndarray]:
        return {"pencil": rotate(world.body_quat("pencil"), (0.0, 0.0, 1.0)), "face": scene.extras["normal"]}

    def task_state(self, world, scene: Scene) -> dict[str, float]:
        held = self.lock.engaged(world)
        return {
            "in_hand_angle_deg": float(np.degrees(in_hand_angle(world, "pencil"))) if held else 0.0,
            "held": float(held),
            "presses": float(scene.extras.get("presses", 0)),
        }
