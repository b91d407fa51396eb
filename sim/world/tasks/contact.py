"""Tasks about force rather than pose: squeeze a sponge, wipe the table, push a block."""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import yaw
from touchwild.sim.world.tasks.base import Scene, Task, free_body, start_command, top_down_pick, wrist_z_for

RIGID = 'solref="0.004 1" solimp="0.95 0.99 0.001"'


def _rgba(rng: np.random.Generator) -> str:
    return vec((*rng.uniform(0.1, 0.95, 3), 1.0))


def _yaw_of(quat_wxyz: np.ndarray) -> float:
    return float(2 * np.arctan2(quat_wxyz[3], quat_wxyz[0]))


class SqueezeTask(Task):
    """Squeeze a sponge on the table two or three times, with drawn depths, then let go.

    The sponge is two halves joined by a sprung slide joint (drawn stiffness), so it visibly
    compresses and the pads feel the spring force.
    """

    name = "squeeze_sponge"
    description = "squeeze a soft sponge repeatedly"

    def build(self, rng: np.random.Generator) -> Scene:
        hx, hy, hz = rng.uniform(0.022, 0.03), rng.uniform(0.03, 0.045), rng.uniform(0.015, 0.025)
        stiffness = rng.uniform(300, 900)
        colour = _rgba(rng)
        half = f'size="{hx / 2:.4f} {hy:.4f} {hz:.4f}" rgba="{colour}" density="60"'
        geoms = (
            f'<geom type="box" pos="{-hx / 2:.4f} 0 0" {half} {RIGID}/>'
            f'<body name="sponge_half" pos="{hx / 2:.4f} 0 0">'
            f'<joint name="sponge_spring" type="slide" axis="1 0 0" range="-{0.6 * hx:.4f} 0" '
            f'stiffness="{stiffness:.1f}" damping="3"/>'
            f'<geom type="box" {half} {RIGID}/></body>'
        )
        pos = (rng.uniform(-0.08, 0.08), rng.uniform(0.0, 0.1), hz + 0.001)
        return Scene(
            Part(bodies=[free_body("object", pos, rng.uniform(-0.6, 0.6), geoms)]),
            start_command(rng),
            "object",
            sizes={"width": 2 * hx, "half_height": hz},
            extras={"max_compression_m": 0.0},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        w, hz = scene.sizes["width"], scene.sizes["half_height"]
        pos = world.body_pos("object")
        quat = world.body_quat("object")
        grasp = np.array([pos[0], pos[1], wrist_z_for(hz * rng.uniform(0.8, 1.2))])
        plan = (
            Plan(scene.start)
            .to(
                rng.uniform(0.9, 1.3),
                "approach",
                pos_m=grasp + [0, 0, 0.08],
                quat_wxyz=quat,
                width_m=w + 0.025,
            )
            .to(rng.uniform(0.6, 0.9), "descend", pos_m=grasp)
        )
        for _ in range(int(rng.integers(2, 4))):
            plan.to(rng.uniform(0.4, 0.8), "squeeze", width_m=w - rng.uniform(0.008, 0.022))
            plan.hold(rng.uniform(0.1, 0.4), "squeeze")
            plan.to(rng.uniform(0.3, 0.6), "release", width_m=w - rng.uniform(-0.004, 0.003))
        return plan.to(0.4, "release", width_m=w + 0.025).to(0.8, "retreat", pos_m=grasp + [0, 0, 0.1])

    def update(self, world, scene: Scene, t_s: float) -> None:
        scene.extras["max_compression_m"] = max(
            scene.extras["max_compression_m"], -world.joint_qpos("sponge_spring")
        )

    def success(self, world, scene: Scene) -> bool:
        return scene.extras["max_compression_m"] > 0.004

    def state(self, world, scene: Scene) -> dict[str, float]:
        return {"compression_m": -world.joint_qpos("sponge_spring")}


class WipeTask(Task):
    """Pick up an eraser, press it onto the table and wipe back and forth along a drawn line."""

    name = "wipe_table"
    description = "pick up an eraser, press it on the table and wipe"

    def build(self, rng: np.random.Generator) -> Scene:
        hx, hy, hz = rng.uniform(0.014, 0.022), rng.uniform(0.02, 0.035), 0.032
        pos = (rng.uniform(-0.08, 0.08), rng.uniform(0.0, 0.1), hz + 0.001)
        geom = (
            f'<geom type="box" size="{hx:.4f} {hy:.4f} {hz:.4f}" rgba="{_rgba(rng)}" '
            f'density="250" friction="0.25 0.02 0.001" priority="1" solref="0.01 1"/>'
        )  # felt slides
        return Scene(
            Part(bodies=[free_body("object", pos, rng.uniform(-0.6, 0.6), geom)]),
            start_command(rng),
            "object",
            sizes={"width": 2 * hx, "half_height": hz},
            extras={"wiped_m": 0.0, "last_xy": None},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        hz = scene.sizes["half_height"]
        grasp_h = 2 * hz - rng.uniform(0.018, 0.024)  # near the top: the eraser sticks out below
        yaw_rad = _yaw_of(world.body_quat("object"))
        plan = top_down_pick(
            world,
            scene,
            rng,
            "object",
            scene.sizes["width"],
            grasp_h,
            yaw_rad,
            rng.uniform(7, 11),
            rng.uniform(0.03, 0.05),
        )
        touch_z = wrist_z_for(grasp_h)  # the wrist height at which the eraser meets the table
        scene.extras["press_depth_m"] = rng.uniform(0.001, 0.004)  # a few newtons via the wrist
        press_z = touch_z - scene.extras["press_depth_m"]
        start = world.body_pos("object")[:2]
        # strokes run roughly along the finger opening axis: the pads, not torsional friction,
        # take the drag
        heading = yaw_rad + rng.uniform(-0.3, 0.3)
        half_len = rng.uniform(0.04, 0.07)
        axis = np.array([np.cos(heading), np.sin(heading)])
        a, b = start - half_len * axis * rng.uniform(0, 0.5), start + half_len * axis
        plan.to(rng.uniform(0.6, 0.9), "approach", pos_m=[*a, touch_z + 0.02])
        plan.to(rng.uniform(0.4, 0.6), "press", pos_m=[*a, press_z])
        for k in range(int(rng.integers(2, 4))):
            end = b if k % 2 == 0 else a
            plan.to(rng.uniform(0.7, 1.1), "wipe", pos_m=[*end, press_z + rng.uniform(-0.002, 0.002)])
        return plan.to(0.6, "lift", pos_m=[*plan.last.pos_m[:2], touch_z + 0.05])

    def refine(self, world, scene: Scene, command: Command, phase: str) -> Command:
        """While pressing, hold the eraser's bottom (seen privileged) a set depth into the table."""
        if phase not in ("press", "wipe") or not world.in_grasp("object"):
            return command
        in_hand_m = world.body_pos("wrist")[2] - world.body_pos("object")[2] + scene.sizes["half_height"]
        # bounded: a tilting eraser must not wind the correction up
        z = float(
            np.clip(
                in_hand_m - scene.extras["press_depth_m"], command.pos_m[2] - 0.003, command.pos_m[2] + 0.003
            )
        )
        return Command(np.array([*command.pos_m[:2], z]), command.quat_wxyz, command.width_m)

    def update(self, world, scene: Scene, t_s: float) -> None:
        xy = world.body_pos("object")[:2]
        last = scene.extras["last_xy"]
        if last is not None and world.contact_force("object", "table") > 0.5:
            scene.extras["wiped_m"] += float(np.linalg.norm(xy - last))
        scene.extras["last_xy"] = xy

    def success(self, world, scene: Scene) -> bool:
        return scene.extras["wiped_m"] > 0.05

    def state(self, world, scene: Scene) -> dict[str, float]:
        return {"table_force_n": world.contact_force("object", "table"), "wiped_m": scene.extras["wiped_m"]}


class PushTask(Task):
    """Cage a block between the open fingers and push it with one pad to a goal on the table."""

    name = "push_block"
    description = "push a block across the table to a goal with the inner face of a finger"

    def build(self, rng: np.random.Generator) -> Scene:
        half = rng.uniform(0.015, 0.028)
        heading = rng.uniform(-np.pi, np.pi)
        distance = rng.uniform(0.08, 0.14)
        block = np.array([rng.uniform(-0.06, 0.06), rng.uniform(0.0, 0.1), half + 0.001])
        goal = block[:2] + distance * np.array([np.cos(heading), np.sin(heading)])
        geom = (
            f'<geom type="box" size="{half:.4f} {half:.4f} {half:.4f}" rgba="{_rgba(rng)}" '
            f'density="{rng.uniform(300, 1200):.0f}" friction="0.5 0.02 0.001" {RIGID}/>'
        )
        goal_mark = (
            f'<geom name="goal" type="cylinder" pos="{goal[0]:.4f} {goal[1]:.4f} 0.0005" '
            f'size="{half + 0.01:.4f} 0.0005" rgba="0.95 0.9 0.1 0.6" contype="0" conaffinity="0"/>'
        )
        return Scene(
            Part(bodies=[free_body("object", block, heading, geom), goal_mark]),
            start_command(rng),
            "object",
            sizes={"half": half},
            extras={"goal": goal, "heading": heading},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        half, heading, goal = scene.sizes["half"], scene.extras["heading"], scene.extras["goal"]
        block = world.body_pos("object")
        quat = yaw(heading)
        width = 0.085
        along = np.array([np.cos(heading), np.sin(heading), 0.0])
        side = np.array([-along[1], along[0], 0.0]) * rng.uniform(-0.006, 0.006)
        z = wrist_z_for(half * rng.uniform(0.8, 1.4))
        # the left pad (wrist -x) sits 4 mm behind the block's trailing face
        behind = block + along * (width / 2 - half - 0.004) + side
        behind[2] = z
        reach = behind + along * (np.linalg.norm(goal - block[:2]))
        return (
            Plan(scene.start)
            .to(rng.uniform(0.9, 1.3), "approach", pos_m=behind + [0, 0, 0.07], quat_wxyz=quat, width_m=width)
            .to(rng.uniform(0.6, 0.9), "descend", pos_m=behind)
            .to(rng.uniform(1.6, 2.4), "push", pos_m=reach)
            .hold(0.3, "push")
            .to(0.8, "retreat", pos_m=reach + [0, 0, 0.08])
        )

    def success(self, world, scene: Scene) -> bool:
        return bool(
            np.linalg.norm(world.body_pos("object")[:2] - scene.extras["goal"]) < scene.sizes["half"] + 0.01
        )

    def state(self, world, scene: Scene) -> dict[str, float]:
        return {"goal_distance_m": float(np.linalg.norm(world.body_pos("object")[:2] - scene.extras["goal"]))}


TASKS = (SqueezeTask(), WipeTask(), PushTask())
