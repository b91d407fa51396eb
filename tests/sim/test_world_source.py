"""The MuJoCo DemoSource: determinism, every task and environment, the protocol's shapes."""

import numpy as np
import pytest

from touchwild.sim.source import DemoSpec
from touchwild.sim.world import ENVIRONMENTS, TASKS
from touchwild.sim.world.source import make_source
from touchwild.sim.world.tasks import assembly, contact, grasp

PRETRAINING = [task.name for module in (grasp, contact, assembly) for task in module.TASKS]


def _run(spec: DemoSpec, render_every: int = 0, rate_hz: float = 23.0):
    """Counts (N, 2, 12, 32), frames (M, H, W, 3) and states of a demo sampled at ``rate_hz``."""
    source = make_source(spec)
    counts, frames, states = [], [], []
    for k in range(int(spec.duration_s * rate_hz) + 1):
        source.advance(k / rate_hz)
        counts.append(source.tactile_counts())
        states.append(source.state())
        if render_every and k % render_every == 0:
            frames.append(source.render())
    source.close()
    warnings = sum(int(w.number) for w in source.world.data.warning)  # MuJoCo's instability counters
    assert warnings == 0, f"{spec}: MuJoCo raised {warnings} warnings (unstable physics)"
    return np.stack(counts), (np.stack(frames) if frames else None), states


def test_catalogue_sizes():
    assert len(TASKS) >= 10 and len(ENVIRONMENTS) >= 6
    assert len(set(TASKS)) == len(TASKS)


def test_fixed_seed_is_bit_identical_and_seeds_differ():
    spec = DemoSpec("lift_box", "kitchen", 7, 5.0)
    counts_a, frames_a, states_a = _run(spec, render_every=10)
    counts_b, frames_b, states_b = _run(spec, render_every=10)
    np.testing.assert_array_equal(counts_a, counts_b)
    np.testing.assert_array_equal(frames_a, frames_b)
    assert states_a == states_b
    _counts_c, frames_c, _ = _run(DemoSpec("lift_box", "kitchen", 8, 5.0), render_every=10)
    assert not np.array_equal(frames_a, frames_c)


def test_protocol_shapes_and_ranges():
    source = make_source(DemoSpec("lift_bottle", "garden", 1, 3.0, ("pad-A", "pad-B")))
    source.advance(0.5)
    image = source.render()
    assert (
        image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and 224 <= image.shape[1] <= 320
    )
    counts = source.tactile_counts()
    assert counts.shape == (2, 12, 32) and counts.dtype == np.uint16 and counts.max() <= 1023
    pose = source.pose()
    assert pose.shape == (7,) and np.linalg.norm(pose[3:]) == pytest.approx(1.0)
    assert 0.0 <= source.gripper_width() <= 0.09
    assert all(isinstance(v, float) for v in source.state().values())
    # nothing touches the pads yet: each reads exactly its own baseline (noise is the recorder's)
    for pad, sensor in enumerate(source.sensors):
        np.testing.assert_array_equal(counts[pad], np.rint(sensor.baseline))
    # the two pads come from two sensor ids: their unloaded readings differ
    assert not np.array_equal(counts[0], counts[1])
    source.close()


def test_catalogue_lists_the_pretraining_tasks():
    assert len(PRETRAINING) >= 10 and set(PRETRAINING) <= set(TASKS)


@pytest.mark.parametrize("task", PRETRAINING)
def test_expert_succeeds(task):
    counts, _, states = _run(DemoSpec(task, "lab", 3, 10.0), rate_hz=10.0)
    assert max(s["success"] for s in states) == 1.0, f"{task}: the expert never succeeded"
    touching = [s["force_left_n"] + s["force_right_n"] > 0.5 for s in states]
    assert any(touching), f"{task}: the pads never touched anything"
    baseline = counts[0].astype(int)
    assert (counts.astype(int) - baseline).max() > 40, f"{task}: the pads never felt a load"  # noise: 1.5


def test_experts_vary_with_the_seed():
    tracks = [
        np.array(
            [
                [s["object_x_m"], s["object_y_m"], s["force_left_n"]]
                for s in _run(DemoSpec("push_block", "office", seed, 6.0), rate_hz=5.0)[2]
            ]
        )
        for seed in (1, 2)
    ]
    assert np.abs(tracks[0] - tracks[1]).max() > 0.01


@pytest.mark.parametrize("environment", ENVIRONMENTS)
def test_environments_render_and_differ(environment):
    looks = []
    for seed in (0, 1):
        source = make_source(DemoSpec("lift_box", environment, seed, 2.0))
        looks.append(source.render().reshape(-1, 3).mean(axis=0))  # (3,) mean BGR
        source.close()
    assert np.abs(looks[0] - looks[1]).max() > 0.5, f"{environment}: two demos look the same"
    assert 10 < looks[0].mean() < 245, f"{environment}: frame is blank"


def test_the_width_reading_is_the_finger_bases_not_the_pads():
    """The source's (recorded) width is the servo setpoint at the finger bases; squeezing, the
    compliant fingers leave the pads at the object's width (the ground truth's ``width_m``)."""
    source = make_source(DemoSpec("lift_box", "lab", 3, 10.0))
    squeezed = 0
    for k in range(41):
        source.advance(k / 4)
        width, state = source.gripper_width(), source.state()
        assert width == source.world.finger_base_width()
        assert width == pytest.approx(np.clip(state["width_command_m"], 0.0, 0.09), abs=1e-9)
        if min(state["force_left_n"], state["force_right_n"]) > 1.0:
            assert width < state["width_m"] - 0.001
            squeezed += 1
    source.close()
    assert squeezed >= 5
