"""Grasp-and-lift tasks: objects of several shapes and stiffnesses, stacking, picking from clutter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.sim.world.experts import Plan
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import yaw
from touchwild.sim.world.tasks.base import Scene, Task, free_body, start_command, top_down_pick

# contact softness: MuJoCo solref time constant (s) and solimp width (m) of the object's surface
RIGID = 'solref="0.004 1" solimp="0.95 0.99 0.001"'
SOFT = 'solref="0.015 1" solimp="0.7 0.95 0.008"'


def _colour(rng: np.random.Generator) -> str:
    return vec((*rng.uniform(0.1, 0.95, 3), 1.0))


@dataclass(frozen=True)
class LiftTask(Task):
    """Grasp one object from the table and lift it: ``shape`` and ``soft`` select the object."""

    name: str = "lift_box"
    shape: str = "box"  # box | cylinder | sphere
    soft: bool = False
    description: str = "grasp an object from the table and lift it"

    def _geom(self, rng: np.random.Generator) -> tuple[str, float, float]:
        """MJCF geom, grasp width and half height of the object, metres."""
        surface = SOFT if self.soft else RIGID
        density = rng.uniform(150, 300) if self.soft else rng.uniform(300, 900)
        common = f'rgba="{_colour(rng)}" density="{density:.0f}" friction="1 0.02 0.001" {surface}'
        if self.shape == "box":
            half = (rng.uniform(0.015, 0.03), rng.uniform(0.015, 0.04), rng.uniform(0.02, 0.045))
            return f'<geom type="box" size="{vec(half)}" {common}/>', 2 * half[0], half[2]
        if self.shape == "cylinder":
            radius, half_h = rng.uniform(0.018, 0.032), rng.uniform(0.04, 0.08)
            return f'<geom type="cylinder" size="{radius:.4f} {half_h:.4f}" {common}/>', 2 * radius, half_h
        radius = rng.uniform(0.022, 0.036)
        return f'<geom type="sphere" size="{radius:.4f}" {common}/>', 2 * radius, radius

    def build(self, rng: np.random.Generator) -> Scene:
        geom, width, half_h = self._geom(rng)
        pos = (rng.uniform(-0.08, 0.08), rng.uniform(0.0, 0.12), half_h + 0.001)
        body = free_body("object", pos, rng.uniform(-0.6, 0.6), geom)
        return Scene(
            Part(bodies=[body]), start_command(rng), "object", sizes={"width": width, "half_height": half_h}
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        half_h = scene.sizes["half_height"]
        grasp_h = half_h * rng.uniform(0.7, 1.3) if self.shape != "sphere" else half_h
        force = rng.uniform(3.0, 9.0) if not self.soft else rng.uniform(2.0, 6.0)
        return top_down_pick(
            world,
            scene,
            rng,
            "object",
            scene.sizes["width"],
            grasp_h,
            _object_yaw(world, "object"),
            force,
            rng.uniform(0.06, 0.14),
        )


def _object_yaw(world, body: str) -> float:
    w, _, _, z = world.body_quat(body)
    return float(2 * np.arctan2(z, w))


class StackTask(Task):
    """Pick a block and place it on top of another one."""

    name = "stack_blocks"
    description = "pick a cube and stack it on a second cube"

    def build(self, rng: np.random.Generator) -> Scene:
        half = rng.uniform(0.018, 0.026)
        base_half = rng.uniform(0.025, 0.035)
        a = np.array([rng.uniform(-0.1, -0.02), rng.uniform(0.0, 0.1), half + 0.001])
        b = np.array([rng.uniform(0.03, 0.1), rng.uniform(0.0, 0.1), base_half + 0.001])
        if rng.random() < 0.5:
            a[0], b[0] = -a[0], -b[0]
        cube = f'<geom type="box" size="{vec([half] * 3)}" rgba="{_colour(rng)}" density="500" {RIGID}/>'
        base = f'<geom type="box" size="{vec([base_half] * 3)}" rgba="{_colour(rng)}" density="900" {RIGID}/>'
        bodies = [
            free_body("object", a, rng.uniform(-0.5, 0.5), cube),
            free_body("base", b, rng.uniform(-0.5, 0.5), base),
        ]
        return Scene(
            Part(bodies=bodies), start_command(rng), "object", sizes={"half": half, "base_half": base_half}
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        half, base_half = scene.sizes["half"], scene.sizes["base_half"]
        plan = top_down_pick(
            world,
            scene,
            rng,
            "object",
            2 * half,
            half * rng.uniform(0.8, 1.2),
            _object_yaw(world, "object"),
            rng.uniform(4, 8),
            0.08,
        )
        base = world.body_pos("base")
        lifted_z = plan.last.pos_m[2]
        place_z = plan.last.pos_m[2] - 0.08 + 2 * base_half + 0.004
        above = np.array([base[0], base[1], lifted_z + 0.01])
        quat = yaw(_object_yaw(world, "base"))
        return (
            plan.to(rng.uniform(1.0, 1.4), "transport", pos_m=above, quat_wxyz=quat)
            .to(rng.uniform(0.6, 0.9), "place", pos_m=[base[0], base[1], place_z])
            .to(0.4, "release", width_m=2 * half + 0.025)
            .to(0.8, "retreat", pos_m=above + [0, 0, 0.04])
        )

    def success(self, world, scene: Scene) -> bool:
        top, base = world.body_pos("object"), world.body_pos("base")
        return bool(
            np.hypot(*(top - base)[:2]) < scene.sizes["base_half"]
            and top[2] > base[2] + scene.sizes["base_half"]
        )


class ClutterTask(Task):
    """Pick the red target out of a tray of other objects."""

    name = "pick_from_clutter"
    description = "pick the red object out of a cluttered tray and lift it"

    TRAY_WALLS = (
        ((0, 0.1), (0.14, 0.005)),
        ((0, -0.1), (0.14, 0.005)),
        ((0.14, 0), (0.005, 0.1)),
        ((-0.14, 0), (0.005, 0.1)),
    )  # (x, y), half (x, y)
    SLOTS = tuple((x, y) for x in (-0.09, -0.03, 0.03, 0.09) for y in (0.015, 0.105))

    def build(self, rng: np.random.Generator) -> Scene:
        walls = "".join(
            f'<geom type="box" pos="{vec(p)} 0.02" size="{vec(s)} 0.02" rgba="0.35 0.3 0.25 1"/>'
            for p, s in self.TRAY_WALLS
        )
        bodies = [f'<body name="tray" pos="0 0.06 0">{walls}</body>']
        half = rng.uniform(0.016, 0.024)
        slots = rng.permutation(len(self.SLOTS))[: int(rng.integers(4, 7))]
        for k, slot in enumerate(slots):
            xy = np.add(self.SLOTS[slot], rng.uniform(-0.008, 0.008, 2))
            if k == 0:  # the target: a red block
                geom = (
                    f'<geom type="box" size="{half:.4f} {half:.4f} {1.3 * half:.4f}" '
                    f'rgba="0.9 0.1 0.08 1" density="500" {RIGID}/>'
                )
                bodies.append(free_body("object", (*xy, 1.3 * half + 0.001), rng.uniform(-0.5, 0.5), geom))
                continue
            r = rng.uniform(0.014, 0.024)
            shape = str(rng.choice(["sphere", "cylinder", "box"]))
            size = vec([r] * {"sphere": 1, "cylinder": 2, "box": 3}[shape])
            colour = vec((rng.uniform(0.1, 0.4), rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), 1))
            geom = f'<geom type="{shape}" size="{size}" rgba="{colour}" density="400" {RIGID}/>'
            bodies.append(free_body(f"distractor{k}", (*xy, r + 0.001), rng.uniform(0, np.pi), geom))
        return Scene(
            Part(bodies=bodies),
            start_command(rng, (0, 0.06)),
            "object",
            sizes={"width": 2 * half, "half_height": 1.3 * half},
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        return top_down_pick(
            world,
            scene,
            rng,
            "object",
            scene.sizes["width"],
            scene.sizes["half_height"] * rng.uniform(0.9, 1.3),
            _object_yaw(world, "object"),
            rng.uniform(4, 8),
            rng.uniform(0.1, 0.15),
        )


TASKS = (
    LiftTask("lift_box", "box"),
    LiftTask("lift_bottle", "cylinder"),
    LiftTask("lift_ball", "sphere", soft=True, description="grasp a soft ball and lift it"),
    LiftTask("lift_foam_block", "box", soft=True, description="grasp a soft foam block and lift it"),
    StackTask(),
    ClutterTask(),
)
