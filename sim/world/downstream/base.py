"""The downstream tasks' common frame: stages scored as the paper's columns, episode end.

A downstream task is a world ``Task`` (scene builder, scripted expert, privileged state) plus
``stages``: the paper's per-stage columns, in order, each decided once (latched True or False)
by the task's own physics checks while the episode runs; "Whole Task" is True only when every
stage is. Stages are scored independently, as the paper's table does (a pencil can be inserted
after a reorientation that needed two attempts: Insert 1, Reorient 0, Whole Task 0). A stage
still undecided when the episode ends counts as failed.

All per-episode progress lives in ``scene.extras`` (tasks stay stateless, as the world's are).
"""

from __future__ import annotations

import numpy as np

from touchwild.formats.actions import pose_to_mat
from touchwild.sim.world.tasks.base import Scene, Task

WHOLE_TASK = "Whole Task"
ORACLE_PREFIX = "oracle_"  # the `state` oracle's ground-truth columns (and privileged observation keys)
GOAL_SCALE_M = 0.01  # the goal offsets' saturation: millimetres near the goal, direction beyond


def goal_offset(held: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(..., 3) the goal's offset from the held point, ``s * tanh(d / s)`` with s = GOAL_SCALE_M."""
    return GOAL_SCALE_M * np.tanh((np.asarray(goal) - np.asarray(held)) / GOAL_SCALE_M)


def _xyz_columns(stem: str, vector: np.ndarray) -> dict[str, float]:
    """`oracle_<stem>_{x,y,z}` of a (3,) camera-frame vector."""
    return {f"{ORACLE_PREFIX}{stem}_{a}": float(v) for a, v in zip("xyz", vector)}


class DownstreamTask(Task):
    """A paper task with staged success; subclasses set the class attributes and ``track``."""

    stages: tuple[str, ...] = ()
    hidden_variable: str = ""  # the state key the expert decides on (bench probe's target)
    probe_min: float | None = None  # bench probe keeps frames where the variable exceeds this
    demo_duration_s: float = 16.0  # recording length that fits the expert with its lead-in
    max_duration_s: float = 30.0  # closed-loop episode limit
    oracle_values: tuple[str, ...] = ()  # `task_state` keys the `state` oracle reads besides poses
    oracle_goals: tuple[tuple[str, str], ...] = ()  # (held point, its goal) of `oracle_points`

    def track(self, world, scene: Scene, t_s: float) -> None:
        """Advance the task's own physics (locks, pivots, liquid, ink) and decide stages."""

    # -- the world's Task hooks -------------------------------------------------------------
    def update(self, world, scene: Scene, t_s: float) -> None:
        if scene.extras.get("end_reason") is None:
            self.track(world, scene, t_s)

    def success(self, world, scene: Scene) -> bool:
        return self.results(scene)[WHOLE_TASK]

    def state(self, world, scene: Scene) -> dict[str, float]:
        out = {
            f"stage_{i}": _code(scene.extras.get("stages", {}).get(name))
            for i, name in enumerate(self.stages)
        }
        out["ended"] = float(scene.extras.get("end_reason") is not None)
        values = self.task_state(world, scene)
        out.update(values)
        out.update(self._oracle(world, scene, values))
        return out

    def task_state(self, world, scene: Scene) -> dict[str, float]:
        """The hidden variable and other privileged values (floats)."""
        return {}

    # -- the `state` oracle's privileged observation ----------------------------------------
    def oracle_points(self, world, scene: Scene) -> dict[str, np.ndarray]:
        """World positions (3,) the oracle reads: the object in hand and where it must go."""
        return {}

    def oracle_axes(self, world, scene: Scene) -> dict[str, np.ndarray]:
        """World directions (3,) the oracle reads: the object's axis, the fixture's face normal."""
        return {}

    def oracle_state(self, world, scene: Scene) -> dict[str, float]:
        """`oracle_<point>_{x,y,z}` and `oracle_<axis>_axis_{x,y,z}` in the camera frame (OpenCV
        axes, the frame the policy's actions are in), `oracle_<point>_to_<goal>_{x,y,z}` for each of
        `oracle_goals` (the offset ``s * tanh(d / s)``, s = GOAL_SCALE_M: its last centimetre at
        full resolution in a normaliser that spans it), then `oracle_<value>` of `oracle_values`."""
        return self._oracle(world, scene, self.task_state(world, scene))

    def _oracle(self, world, scene: Scene, values: dict[str, float]) -> dict[str, float]:
        """`oracle_state` with the task's state `values` already computed."""
        camera = pose_to_mat(world.camera_pose())  # (4, 4) camera -> world
        to_camera, origin = camera[:3, :3].T, camera[:3, 3]
        points = {
            name: to_camera @ (np.asarray(point, float) - origin)
            for name, point in self.oracle_points(world, scene).items()
        }
        out: dict[str, float] = {}
        for name, local in points.items():
            out.update(_xyz_columns(name, local))
        for held, goal in self.oracle_goals:
            out.update(_xyz_columns(f"{held}_to_{goal}", goal_offset(points[held], points[goal])))
        for name, axis in self.oracle_axes(world, scene).items():
            out.update(_xyz_columns(f"{name}_axis", to_camera @ np.asarray(axis, float)))
        out.update({f"{ORACLE_PREFIX}{key}": float(values[key]) for key in self.oracle_values})
        return out

    # -- stages ----------------------------------------------------------------------------
    @staticmethod
    def decide(scene: Scene, stage: str, ok: bool) -> None:
        """Latch a stage's outcome (the first decision stands)."""
        stages = scene.extras.setdefault("stages", {})
        if stages.get(stage) is None:
            stages[stage] = bool(ok)

    @staticmethod
    def decided(scene: Scene, stage: str) -> bool | None:
        return scene.extras.get("stages", {}).get(stage)

    @staticmethod
    def end(scene: Scene, reason: str) -> None:
        """End the episode now (a safety stop, a drop, or every stage decided)."""
        if scene.extras.get("end_reason") is None:
            scene.extras["end_reason"] = reason

    def results(self, scene: Scene) -> dict[str, bool]:
        """Each stage's success as the paper's columns; undecided counts as failed."""
        stages = scene.extras.get("stages", {})
        out = {name: stages.get(name) is True for name in self.stages}
        out[WHOLE_TASK] = all(out.values())
        return out

    def end_reason(self, scene: Scene) -> str | None:
        return scene.extras.get("end_reason")

    def fail_rest(self, scene: Scene, reason: str) -> None:
        """Fail every undecided stage and end the episode."""
        for name in self.stages:
            self.decide(scene, name, False)
        self.end(scene, reason)

    def columns(self) -> tuple[str, ...]:
        return (*self.stages, WHOLE_TASK)


def _code(value: bool | None) -> float:
    """Stage state for ground truth: -1 undecided, 0 failed, 1 succeeded."""
    return -1.0 if value is None else float(value)
