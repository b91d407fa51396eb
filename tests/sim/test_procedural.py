"""The procedural source: deterministic, every task and environment, tactile follows the grasp."""

import numpy as np
import pytest

from touchwild.sim.procedural import TASKS, make_source
from touchwild.sim.scene import ENVIRONMENTS, camera_rotation, quaternion_xyzw
from touchwild.sim.source import DemoSpec


def _run(spec: DemoSpec, times):
    source = make_source(spec)
    out = []
    for t in times:
        source.advance(t)
        out.append(
            (source.render(), source.tactile_counts(), source.pose(), source.gripper_width(), source.state())
        )
    return out


@pytest.mark.parametrize("task, environment", list(zip(TASKS, ENVIRONMENTS)))
def test_every_task_grasps_and_moves(task, environment):
    spec = DemoSpec(task, environment, seed=5, duration_s=4.0)
    steps = _run(spec, np.linspace(0, 4.0, 41))
    images = np.stack([s[0] for s in steps])  # (41, H, W, 3)
    assert images.dtype == np.uint8 and images.shape[-1] == 3
    assert (
        np.abs(np.diff(images.astype(np.int16), axis=0)).mean() > 1.0
    )  # the view changes as the camera moves
    forces = np.array([s[4]["contact_force_left_n"] for s in steps])
    widths = np.array([s[3] for s in steps])
    assert forces[0] == 0 and forces[-1] == 0 and forces.max() > 1.0  # open, grasp, let go
    assert widths.min() < TASKS[task].object_size_m[0] < widths[0]
    pressed = np.array([s[1].astype(float).sum() for s in steps])
    assert pressed[np.argmax(forces)] > pressed[0] + 1000  # the pads feel the grasp


def test_deterministic_from_seed():
    spec = DemoSpec("pencil_insertion", "market", seed=11, duration_s=2.0)
    a, b = _run(spec, [0.0, 1.3, 2.0]), _run(spec, [0.0, 1.3, 2.0])
    for x, y in zip(a, b):
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) and np.array_equal(x[2], y[2])
    c = _run(DemoSpec("pencil_insertion", "market", seed=12, duration_s=2.0), [0.0])
    assert not np.array_equal(a[0][0], c[0][0])


def test_rejects_time_going_back_and_unknown_names():
    source = make_source(DemoSpec("cube_pick", "lab", 0, 2.0))
    source.advance(1.0)
    with pytest.raises(ValueError, match="forward"):
        source.advance(0.5)
    with pytest.raises(ValueError, match="params.yaml"):
        make_source(DemoSpec("juggling", "lab", 0, 2.0))


def test_quaternion_of_known_rotation():
    # looking straight down, no yaw or roll: camera x = world x, camera y = -world y, optical axis = -world z,
    # a half turn about the world x axis: q = (1, 0, 0, 0)
    rotation = camera_rotation(0.0, np.pi / 2, 0.0)
    np.testing.assert_allclose(rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(np.abs(quaternion_xyzw(rotation)), [1.0, 0.0, 0.0, 0.0], atol=1e-12)
