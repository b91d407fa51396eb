"""The MuJoCo gripper world: model, tactile pads, fisheye camera, environments, tasks, experts.

``TASKS`` and ``ENVIRONMENTS`` are the names params.yaml may use; importing this package does
not import mujoco (the world modules do, when used). It does pick the offscreen GL backend,
which MuJoCo reads once, at its own import: ``MUJOCO_GL`` if set, else EGL where libEGL is
installed, else OSMesa.
"""

import ctypes.util
import os

if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"

from touchwild.sim.world.environments import PRESETS
from touchwild.sim.world.tasks import REGISTRY

TASKS: tuple[str, ...] = tuple(REGISTRY)
ENVIRONMENTS: tuple[str, ...] = tuple(PRESETS)

__all__ = ["ENVIRONMENTS", "TASKS"]
