"""The `state` oracle's privileged observation: what the expert reads, in the camera frame, given by
the env apart from the policy's observation and recorded in the ground truth under the same keys."""

from __future__ import annotations

import numpy as np
import pytest

import touchwild.sim as sim
from touchwild.formats.actions import pose_to_mat
from touchwild.sim.world.downstream.base import GOAL_SCALE_M, ORACLE_PREFIX, goal_offset

TASKS = ("test_tube_collection", "pencil_insertion", "fluid_transfer", "whiteboard_erasing")


@pytest.mark.parametrize("task", TASKS)
def test_the_oracle_reads_the_objects_in_the_camera_frame_and_the_decision_variable(task):
    env = sim.make(task, seed=5, image_size_px=32)
    env.reset()
    for _ in range(3):
        env.step(env.expert_action())
    state = env.task.oracle_state(env.world, env.scene)
    keys = tuple(state)
    assert keys and all(key.startswith(ORACLE_PREFIX) for key in keys)
    assert f"{ORACLE_PREFIX}{env.task.hidden_variable}" in keys
    camera = pose_to_mat(env.world.camera_pose())  # camera -> world
    name = next(iter(env.task.oracle_points(env.world, env.scene)))
    local = np.array([state[f"{ORACLE_PREFIX}{name}_{a}"] for a in "xyz"])
    world = env.task.oracle_points(env.world, env.scene)[name]
    np.testing.assert_allclose(camera[:3, :3] @ local + camera[:3, 3], world, atol=1e-9)
    privileged = env.privileged_observation(keys)["state"]  # (To, S)
    assert privileged.shape == (2, len(keys)) and privileged.dtype == np.float32
    np.testing.assert_allclose(privileged[-1], [state[k] for k in keys], rtol=1e-6, atol=1e-6)
    assert "state" not in env.policy_observation()
    with pytest.raises(ValueError, match="no privileged oracle_nothing"):
        env.privileged_observation(("oracle_nothing",))
    env.close()


def test_the_goal_offset_keeps_the_last_centimetre_exact_and_saturates_beyond():
    held = np.zeros(3)
    offset = goal_offset(held, [0.0005, -0.002, 0.05])  # half a millimetre, 2 mm, 5 cm
    np.testing.assert_allclose(offset[:2], [0.0005, -0.002], rtol=0.02)
    assert 0.99 * GOAL_SCALE_M < offset[2] < GOAL_SCALE_M


@pytest.mark.parametrize("task", ("test_tube_collection", "pencil_insertion"))
def test_the_oracle_reads_where_the_held_object_must_go_from_where_it_is(task):
    env = sim.make(task, seed=5, image_size_px=32)
    env.reset()
    state = env.task.oracle_state(env.world, env.scene)
    ((held, goal),) = env.task.oracle_goals

    def read(name: str) -> np.ndarray:
        return np.array([state[f"{ORACLE_PREFIX}{name}_{a}"] for a in "xyz"])

    np.testing.assert_allclose(read(f"{held}_to_{goal}"), goal_offset(read(held), read(goal)), atol=1e-9)
    assert np.any(np.abs(read(f"{held}_to_{goal}")) > 0.5 * GOAL_SCALE_M)  # the start is far from the goal
    env.close()


def test_the_ground_truth_records_the_oracle_columns_the_env_gives(tmp_path):
    from touchwild.formats.ground_truth import read_ground_truth
    from touchwild.formats.session import Sensors, SessionMeta
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.source import DemoSpec
    from touchwild.sim.world.source import make_source

    task = "pencil_insertion"
    meta = SessionMeta(
        session_id="oracle-pencil", task=task, environment="lab", gripper="tw-sim",
        sensors=Sensors(left="pad-L0", right="pad-R0"),
    )  # fmt: skip
    config = RecorderConfig(preroll_s=0.2, postroll_s=0.2)
    session = record_session(tmp_path, meta, [DemoSpec(task, "lab", 7, 1.0)], make_source, config, seed=7)
    table = read_ground_truth(session).state
    recorded = [c for c in table.column_names if c.startswith(ORACLE_PREFIX)]
    env = sim.make(task, seed=7, image_size_px=32)
    env.reset()
    assert sorted(recorded) == sorted(env.task.oracle_state(env.world, env.scene))
    assert all(table.column(c).null_count == 0 for c in recorded) and len(table) > 30
    env.close()
