"""Tasks with a mechanism or a partner: insert a peg, open a hinged lid, take an object handed over."""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.experts import Plan
from touchwild.sim.world.gripper import PAD_CENTER_Z_M
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import axis_angle, quat_mul, yaw
from touchwild.sim.world.tasks.base import (
    Scene,
    Task,
    free_body,
    squeeze_width,
    start_command,
    top_down_pick,
    wrist_z_for,
)

RIGID = 'solref="0.004 1" solimp="0.95 0.99 0.001"'


class PegTask(Task):
    """Pick an upright square peg and insert it into a square hole with millimetre clearance."""

    name = "peg_insert"
    description = "pick a peg and insert it into a tight hole"
    WALL_HEIGHT_M = 0.025

    def build(self, rng: np.random.Generator) -> Scene:
        half, half_h = rng.uniform(0.008, 0.011), rng.uniform(0.042, 0.05)
        clearance = rng.uniform(0.0015, 0.003)
        peg_xy = np.array([rng.uniform(-0.1, -0.04), rng.uniform(0.0, 0.1)])
        hole_xy = np.array([rng.uniform(0.04, 0.1), rng.uniform(0.0, 0.1)])
        if rng.random() < 0.5:
            peg_xy[0], hole_xy[0] = -peg_xy[0], -hole_xy[0]
        inner, wall, h = half + clearance, 0.012, self.WALL_HEIGHT_M / 2
        walls = "".join(
            f'<geom type="box" pos="{vec(p)} {h}" size="{vec(s)} {h}" rgba="0.55 0.55 0.6 1" {RIGID}/>'
            for p, s in (
                ((0, inner + wall / 2), (inner + wall, wall / 2)),
                ((0, -inner - wall / 2), (inner + wall, wall / 2)),
                ((inner + wall / 2, 0), (wall / 2, inner)),
                ((-inner - wall / 2, 0), (wall / 2, inner)),
            )
        )
        hole = f'<body name="hole" pos="{hole_xy[0]:.4f} {hole_xy[1]:.4f} 0">{walls}</body>'
        peg = (
            f'<geom type="box" size="{half:.4f} {half:.4f} {half_h:.4f}" rgba="0.85 0.55 0.2 1" '
            f'density="600" friction="0.8 0.02 0.001" {RIGID}/>'
        )
        return Scene(
            Part(bodies=[hole, free_body("object", (*peg_xy, half_h + 0.001), 0.0, peg)]),
            start_command(rng),
            "object",
            sizes={"half": half, "half_height": half_h, "clearance": clearance},
            extras={"hole_xy": hole_xy},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        half, half_h = scene.sizes["half"], scene.sizes["half_height"]
        grasp_h = 2 * half_h - rng.uniform(0.022, 0.03)  # near the top: the peg must stick out
        plan = top_down_pick(world, scene, rng, "object", 2 * half, grasp_h, 0.0, rng.uniform(5, 9), 0.06)
        grasp_z = wrist_z_for(grasp_h)
        error = rng.normal(0, 0.0008, 2)  # the hand is not perfectly aligned: the walls guide it
        hole = np.append(scene.extras["hole_xy"] + error, 0.0)
        above = hole + [0, 0, grasp_z + self.WALL_HEIGHT_M + 0.02]
        depth = rng.uniform(0.012, 0.02)
        return (
            plan.to(rng.uniform(1.0, 1.4), "transport", pos_m=above, quat_wxyz=yaw(0.0))
            .to(rng.uniform(0.9, 1.3), "insert", pos_m=hole + [0, 0, grasp_z + depth])
            .hold(0.3, "insert")
            .to(0.4, "release", width_m=2 * half + 0.02)
            .to(0.7, "retreat", pos_m=above + [0, 0, 0.03])
        )

    def success(self, world, scene: Scene) -> bool:
        peg = world.body_pos("object")
        bottom = peg[2] - scene.sizes["half_height"]
        return bool(
            np.linalg.norm(peg[:2] - scene.extras["hole_xy"]) < scene.sizes["clearance"] + 0.002
            and bottom < self.WALL_HEIGHT_M - 0.005
        )

    def state(self, world, scene: Scene) -> dict[str, float]:
        peg = world.body_pos("object")
        return {"insertion_m": self.WALL_HEIGHT_M - (peg[2] - scene.sizes["half_height"])}


class LidTask(Task):
    """Pinch the knob of a hinged lid and swing the lid open along its arc (a stiff hinge keeps it there)."""

    name = "open_lid"
    description = "pinch a lid's knob and open the lid about its hinge"

    def build(self, rng: np.random.Generator) -> Scene:
        hx, hy, hz = rng.uniform(0.06, 0.09), rng.uniform(0.05, 0.07), rng.uniform(0.03, 0.045)
        knob = np.array([rng.uniform(0.007, 0.011), 0.008, rng.uniform(0.02, 0.025)])
        box_xy = np.array([rng.uniform(-0.06, 0.06), rng.uniform(0.05, 0.12)])
        colour = vec((*rng.uniform(0.2, 0.9, 3), 1))
        damping = rng.uniform(0.02, 0.08)
        body = f"""<body name="box" pos="{box_xy[0]:.4f} {box_xy[1]:.4f} {hz:.4f}">
  <geom type="box" size="{hx:.4f} {hy:.4f} {hz:.4f}" rgba="{colour}" {RIGID}/>
  <body name="lid" pos="0 {hy:.4f} {hz:.4f}">
    <joint name="lid_hinge" type="hinge" axis="-1 0 0" range="0 2.0" damping="{damping:.3f}"
           frictionloss="{rng.uniform(0.03, 0.06):.3f}"/>
    <geom type="box" pos="0 {-hy:.4f} 0.004" size="{hx:.4f} {hy:.4f} 0.004" rgba="{colour}"
          density="400" {RIGID}/>
    <geom name="knob" type="box" pos="0 {-2 * hy + 0.012:.4f} {0.008 + knob[2]:.4f}" size="{vec(knob)}"
          rgba="0.15 0.15 0.15 1" density="600" friction="1.2 0.02 0.001" {RIGID}/>
  </body>
</body>"""
        hinge = np.array([box_xy[0], box_xy[1] + hy, 2 * hz])
        knob_pos = hinge + [0, -2 * hy + 0.012, 0.008 + knob[2]]
        return Scene(
            Part(bodies=[body]),
            start_command(rng, tuple(box_xy - [0, 0.05])),
            "lid",
            sizes={"knob_width": 2 * knob[0], "lid_top_m": 2 * hz + 0.008},
            extras={"hinge": hinge, "knob": knob_pos},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        hinge, knob = scene.extras["hinge"], scene.extras["knob"]
        width = scene.sizes["knob_width"]
        # the fingertips reach 35 mm below the pad centre: keep them off the lid
        grasp_h = scene.sizes["lid_top_m"] + rng.uniform(0.038, 0.045)
        wrist = np.array([knob[0], knob[1], wrist_z_for(grasp_h)])
        plan = (
            Plan(scene.start)
            .to(
                rng.uniform(0.9, 1.3),
                "approach",
                pos_m=wrist + [0, 0, 0.06],
                quat_wxyz=yaw(0.0),
                width_m=width + 0.025,
            )
            .to(rng.uniform(0.6, 0.9), "descend", pos_m=wrist)
            .to(0.5, "grasp", width_m=squeeze_width(width, rng.uniform(5, 9)))
        )
        target = rng.uniform(1.0, 1.5)
        lever = wrist - hinge  # the wrist turns with the lid about the hinge axis (-x)
        for angle in np.linspace(0, target, 6)[1:]:
            turn = axis_angle((-1, 0, 0), angle)
            rot = _rot_x(-angle)
            plan.to(
                rng.uniform(0.35, 0.5), "open", pos_m=hinge + rot @ lever, quat_wxyz=quat_mul(turn, yaw(0.0))
            )
        return plan.hold(0.3, "open").to(0.4, "release", width_m=width + 0.025)

    def success(self, world, scene: Scene) -> bool:
        return world.joint_qpos("lid_hinge") > 0.8

    def state(self, world, scene: Scene) -> dict[str, float]:
        return {"lid_angle_rad": world.joint_qpos("lid_hinge")}


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


class HandOverTask(Task):
    """Take an object from a partner's pinch; the partner lets go once the pads hold it."""

    name = "hand_over"
    description = "take an object held out by another hand"
    RELEASE_AFTER_S = 0.4  # the partner feels the pull this long before letting go

    def build(self, rng: np.random.Generator) -> Scene:
        half = np.array([rng.uniform(0.014, 0.022), rng.uniform(0.03, 0.045), rng.uniform(0.025, 0.035)])
        pos = np.array([rng.uniform(-0.06, 0.06), rng.uniform(0.02, 0.1), rng.uniform(0.12, 0.18)])
        reach = half[1] + 0.006 - 0.0005  # the partner's fingertips press 0.5 mm in
        helper = "".join(
            f'<body name="helper_{side}" mocap="true" pos="{vec(pos + [0, sign * reach, 0])}">'
            f'<geom type="box" size="0.012 0.006 0.015" rgba="0.85 0.65 0.55 1" '
            f'friction="1.5 0.02 0.001" solref="0.01 1"/></body>'
            for side, sign in (("a", 1), ("b", -1))
        )
        geom = (
            f'<geom type="box" size="{vec(half)}" rgba="{vec((*rng.uniform(0.1, 0.9, 3), 1))}" '
            f'density="400" {RIGID}/>'
        )
        return Scene(
            Part(bodies=[helper, free_body("object", pos, 0.0, geom)]),
            start_command(rng),
            "object",
            sizes={"width": 2 * half[0], "half_y": half[1]},
            extras={"held_since": None, "released": False, "pos": pos},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        pos = scene.extras["pos"]
        wrist = pos + [
            rng.uniform(-0.004, 0.004),
            rng.uniform(-0.01, 0.01),
            -PAD_CENTER_Z_M + rng.uniform(-0.01, 0.01),
        ]
        width = scene.sizes["width"]
        return (
            Plan(scene.start)
            .to(
                rng.uniform(0.9, 1.3),
                "approach",
                pos_m=wrist + [0, -0.02, 0.06],
                quat_wxyz=yaw(0.0),
                width_m=width + 0.03,
            )
            .to(rng.uniform(0.6, 0.9), "descend", pos_m=wrist)
            .to(0.5, "grasp", width_m=squeeze_width(width, rng.uniform(4, 8)))
            .hold(rng.uniform(0.8, 1.2), "grasp")
            .to(rng.uniform(0.8, 1.2), "transport", pos_m=wrist + [rng.uniform(-0.08, 0.08), -0.08, 0.05])
        )

    def update(self, world, scene: Scene, t_s: float) -> None:
        if scene.extras["released"]:
            return
        holding = world.in_grasp("object") and sum(world.pad_load(p).normal_n.sum() for p in (0, 1)) > 2.0
        since = scene.extras["held_since"] if holding else None
        scene.extras["held_since"] = (t_s if since is None else since) if holding else None
        if holding and t_s - scene.extras["held_since"] > self.RELEASE_AFTER_S:
            scene.extras["released"] = True
            for side, sign in (("a", 1), ("b", -1)):
                world.data.mocap_pos[world.mocap_index(f"helper_{side}")] += [0, sign * 0.04, 0]

    def success(self, world, scene: Scene) -> bool:
        return bool(scene.extras["released"] and world.in_grasp("object"))

    def state(self, world, scene: Scene) -> dict[str, float]:
        return {"released": float(scene.extras["released"])}


TASKS = (PegTask(), LidTask(), HandOverTask())
