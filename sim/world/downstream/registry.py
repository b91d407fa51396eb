"""The downstream tasks by name, with their paper columns (imported by the world's task registry)."""

from __future__ import annotations

from touchwild.sim.world.downstream.base import DownstreamTask
from touchwild.sim.world.downstream.fluid import FluidTask
from touchwild.sim.world.downstream.pencil import PencilTask
from touchwild.sim.world.downstream.test_tube import TestTubeTask
from touchwild.sim.world.downstream.whiteboard import WhiteboardTask

TASKS: tuple[DownstreamTask, ...] = (TestTubeTask(), PencilTask(), FluidTask(), WhiteboardTask())
STAGES: dict[str, tuple[str, ...]] = {task.name: task.columns() for task in TASKS}
