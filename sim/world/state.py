"""Privileged state of a demo for ``ground_truth/``: what the pads truly feel and the task's status.

Keys (floats): ``force_{left,right}_n`` (normal force on each pad), ``contact_{y,z}_{left,right}_mm``
(force-weighted contact centre on the pad face, 0 without contact; z along the finger, taxel
column 0 at z = -31 mm), ``contact_{left,right}`` (0/1), ``slip_m_s`` (force-weighted
tangential speed of touched bodies relative to the pads), ``object_{x,y,z}_m`` and ``lift_m``
of the tracked body, ``width_m``, ``width_command_m``, ``success`` (0/1), plus the task's own.
"""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.sim import World
from touchwild.sim.world.tasks.base import Scene, Task


def privileged_state(world: World, task: Task, scene: Scene) -> dict[str, float]:
    out: dict[str, float] = {}
    slip_num = slip_den = 0.0
    for pad, side in enumerate(("left", "right")):
        load = world.pad_load(pad)
        total = float(load.normal_n.sum())
        out[f"force_{side}_n"] = total
        out[f"contact_{side}"] = float(total > 1e-3)
        centre = (load.normal_n @ load.yz_m / total) if total > 1e-3 else np.zeros(2)
        out[f"contact_y_{side}_mm"], out[f"contact_z_{side}_mm"] = (float(v) * 1e3 for v in centre)
        slip_num += float(load.normal_n @ load.slip_m_s)
        slip_den += total
    out["slip_m_s"] = slip_num / slip_den if slip_den > 1e-3 else 0.0
    pos = world.body_pos(scene.target)
    out.update(
        object_x_m=float(pos[0]),
        object_y_m=float(pos[1]),
        object_z_m=float(pos[2]),
        lift_m=world.lift_m(scene.target),
        width_m=world.gripper_width(),
        width_command_m=world.width_command_m,
        success=float(task.success(world, scene)),
    )
    out.update({k: float(v) for k, v in task.state(world, scene).items()})
    return out
