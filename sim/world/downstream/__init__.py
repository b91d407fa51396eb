"""The paper's four downstream tasks (section 5.2), scored by stage as its results table.

``TASKS`` are world ``Task`` objects, registered in ``touchwild.sim.world.tasks.REGISTRY`` so the
recorder's ``mujoco`` source records their expert demos like any pretraining task; ``STAGES``
gives each task's paper columns (its stages, then "Whole Task"). The world's task package is
imported first: it imports ``registry`` and so owns the one import order that has no cycle.
"""

import touchwild.sim.world.tasks  # noqa: F401  (registers the downstream tasks)
from touchwild.sim.world.downstream.base import WHOLE_TASK, DownstreamTask
from touchwild.sim.world.downstream.registry import STAGES, TASKS

__all__ = ["STAGES", "TASKS", "WHOLE_TASK", "DownstreamTask"]
