"""The pretraining tasks, by name."""

from __future__ import annotations

from touchwild.sim.world.downstream.registry import TASKS as _DOWNSTREAM
from touchwild.sim.world.tasks.assembly import TASKS as _ASSEMBLY
from touchwild.sim.world.tasks.base import Scene, Task
from touchwild.sim.world.tasks.contact import TASKS as _CONTACT
from touchwild.sim.world.tasks.grasp import TASKS as _GRASP

REGISTRY: dict[str, Task] = {task.name: task for task in (*_GRASP, *_CONTACT, *_ASSEMBLY, *_DOWNSTREAM)}


def get_task(name: str) -> Task:
    if name not in REGISTRY:
        raise KeyError(
            f"unknown task {name!r}; choose one of {sorted(REGISTRY)} (touchwild.sim.world.tasks.REGISTRY)"
        )
    return REGISTRY[name]


__all__ = ["REGISTRY", "Scene", "Task", "get_task"]
