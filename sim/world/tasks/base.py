"""What a task is: a scene builder, a scripted expert, and its privileged state and success.

Tasks are stateless; everything a demo draws lives in its :class:`Scene` (what was built) and in
the random generators handed in, so a seed fixes a demo.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.gripper import PAD_CENTER_Z_M
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import yaw

if TYPE_CHECKING:  # the world imports mujoco; tasks only use its methods
    from touchwild.sim.world.sim import World

LIFT_OK_M = 0.03  # an object counts as lifted this far above where it started
FINGER_CLEARANCE_M = 0.125  # lowest wrist height that keeps the fingertips off the table


@dataclass
class Scene:
    """One drawn layout of a task."""

    part: Part
    start: Command  # the gripper's initial pose and width
    target: str  # body whose pose, lift and slip the ground truth tracks
    sizes: dict[str, float] = field(default_factory=dict)  # privileged geometry, metres
    extras: dict = field(default_factory=dict)  # task-specific layout and progress
    start_width_m: float | None = None  # initial finger opening, when not ``start.width_m``


class Task(ABC):
    """A pretraining task: subclasses set ``name`` and implement build and expert."""

    name: str = ""
    description: str = ""

    @abstractmethod
    def build(self, rng: np.random.Generator) -> Scene:
        """Draw a layout: objects (MJCF), the gripper's start and the tracked body."""

    @abstractmethod
    def expert(self, world: World, scene: Scene, rng: np.random.Generator) -> Plan:
        """A plan from the privileged state of the world just after reset."""

    def refine(self, world: World, scene: Scene, command: Command, phase: str) -> Command:
        """Let the expert correct its planned command from privileged state (default: none)."""
        return command

    def update(self, world: World, scene: Scene, t_s: float) -> None:  # noqa: B027 - optional hook
        """Drive scripted scene actors (a second hand, ...); most tasks have none."""

    def success(self, world: World, scene: Scene) -> bool:
        """Default: the tracked object is held above its start by ``LIFT_OK_M``."""
        return world.lift_m(scene.target) > LIFT_OK_M and world.in_grasp(scene.target)

    def state(self, world: World, scene: Scene) -> dict[str, float]:
        """Task-specific privileged values for ``ground_truth/`` (beyond the common ones)."""
        return {}


def start_command(rng: np.random.Generator, centre_xy=(0.0, 0.0), width_m: float = 0.085) -> Command:
    """A hovering start above the workspace, with a drawn offset and yaw."""
    pos = np.array(
        [
            centre_xy[0] + rng.uniform(-0.06, 0.06),
            centre_xy[1] + rng.uniform(-0.1, -0.02),
            rng.uniform(0.24, 0.3),
        ]
    )
    return Command(pos_m=pos, quat_wxyz=yaw(rng.uniform(-0.4, 0.4)), width_m=width_m)


def wrist_z_for(grasp_height_m: float) -> float:
    """Wrist height that puts the pad centre at ``grasp_height_m`` (fingertips kept clear)."""
    return max(grasp_height_m - PAD_CENTER_Z_M, FINGER_CLEARANCE_M)


def squeeze_width(object_width_m: float, force_n: float, kp_n_per_m: float = 1200.0) -> float:
    """Width command that presses each pad on an object of this width with ``force_n``."""
    return max(object_width_m - 2.0 * force_n / kp_n_per_m, 0.0)


def free_body(name: str, pos, yaw_rad: float, geoms: str, extra: str = "") -> str:
    """A loose object: a body with a free joint at a pose on the table."""
    quat = yaw(yaw_rad)
    return (
        f'<body name="{name}" pos="{vec(pos)}" quat="{vec(quat)}">'
        f'<freejoint name="{name}_free"/>{geoms}{extra}</body>'
    )


def top_down_pick(
    world: World,
    scene: Scene,
    rng: np.random.Generator,
    body: str,
    width_m: float,
    grasp_height_m: float,
    yaw_rad: float,
    force_n: float,
    lift_m: float,
) -> Plan:
    """Approach from above, descend, squeeze, lift and hold: the shared grasp skill.

    ``grasp_height_m`` is the height above the table where the pads should close; the
    expert varies it, the approach height and the grip force, so contacts land on different
    parts of the pads from one demo to the next.
    """
    pos = world.body_pos(body)
    quat = yaw(yaw_rad)
    z = wrist_z_for(grasp_height_m)
    hover = np.array([pos[0], pos[1], z + rng.uniform(0.06, 0.1)])
    grasp = np.array([pos[0], pos[1], z])
    open_w = min(width_m + rng.uniform(0.02, 0.03), 0.09)
    return (
        Plan(scene.start)
        .to(rng.uniform(0.9, 1.3), "approach", pos_m=hover, quat_wxyz=quat, width_m=open_w)
        .to(rng.uniform(0.6, 0.9), "descend", pos_m=grasp)
        .to(rng.uniform(0.4, 0.6), "grasp", width_m=squeeze_width(width_m, force_n))
        .hold(rng.uniform(0.2, 0.4), "grasp")
        .to(rng.uniform(0.8, 1.2), "lift", pos_m=grasp + [0, 0, lift_m])
        .hold(rng.uniform(0.3, 0.8), "hold")
    )
