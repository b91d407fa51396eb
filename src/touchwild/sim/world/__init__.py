"""The MuJoCo gripper world: model, tactile pads, fisheye camera, environments, tasks, experts.

``TASKS`` and ``ENVIRONMENTS`` are the names params.yaml may use; importing this package does
not import mujoco (the world modules do, when used).
"""

from touchwild.sim.world.environments import PRESETS
from touchwild.sim.world.tasks import REGISTRY

TASKS: tuple[str, ...] = tuple(REGISTRY)
ENVIRONMENTS: tuple[str, ...] = tuple(PRESETS)

__all__ = ["ENVIRONMENTS", "TASKS"]
