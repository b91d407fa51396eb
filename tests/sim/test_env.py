"""The closed-loop API: observations, latency, determinism, wrong actions (the actions: tests/formats)."""

import numpy as np
import pytest

import touchwild.sim as sim
from touchwild.formats.actions import apply_action, pose_to_mat, relative_action
from touchwild.formats.observation import image_obs, observation_spec
from touchwild.sim.env import EnvConfig
from touchwild.sim.world.camera import FisheyeConfig

SMALL = {
    "image_size_px": 64,
    "camera": FisheyeConfig(width_px=96, height_px=72, render_width_px=120, render_height_px=90),
}


def test_observation_is_the_datasets_preprocessing_and_info_has_the_columns():
    env = sim.make("pencil_insertion", seed=1, **SMALL)
    obs = env.reset()
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    assert obs["tactile"].shape == (24, 32) and obs["tactile"].dtype == np.float32
    assert obs["tactile"].min() >= 0.0 and obs["tactile"].max() <= 1.0
    assert obs["pose"].shape == (7,)
    obs, info = env.step(env.expert_action())
    assert obs["tactile"][:12].max() > 0.05 and obs["tactile"][12:].max() > 0.05  # the pencil is held
    assert set(info["stages"]) == {"Reorient", "Insert", "Whole Task"} and not info["done"]
    assert info["time_s"] == pytest.approx(0.1)
    free = sim.make("test_tube_collection", seed=1, **SMALL).reset()
    assert free["tactile"].max() == 0.0  # open fingers: nothing above the deadband


def test_policy_observation_is_the_readers_form_of_the_last_steps():
    env = sim.make("pencil_insertion", seed=1, **SMALL)
    first = env.reset()
    obs = env.policy_observation()
    for key, entry in observation_spec(64).items():  # the keys, shapes and dtypes the reader gives
        assert obs[key].shape == (2, *entry.shape) and obs[key].dtype == entry.dtype, key
    np.testing.assert_array_equal(obs["tactile"][0], obs["tactile"][1])  # the first step, repeated
    second, _ = env.step(env.expert_action())
    obs = env.policy_observation()
    np.testing.assert_array_equal(obs["tactile"][:, 0], np.stack([first["tactile"], second["tactile"]]))
    np.testing.assert_array_equal(obs["image"], image_obs(np.stack([first["image"], second["image"]])))
    np.testing.assert_allclose(obs["pose"][1], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-6)  # the current frame
    moved = np.linalg.norm(first["pose"][:3] - second["pose"][:3])
    assert np.linalg.norm(obs["pose"][0, :3]) == pytest.approx(moved, rel=1e-4, abs=1e-7)


def test_a_fixed_seed_gives_the_same_episode_twice():
    def episode(seed):
        env = sim.make("fluid_transfer", seed=seed, **SMALL)
        out = [env.reset()]
        for _ in range(25):
            out.append(env.step(env.expert_action())[0])
        return out

    a, b, c = episode(5), episode(5), episode(6)
    for x, y in zip(a, b):
        assert all(np.array_equal(x[k], y[k]) for k in ("image", "tactile", "pose"))
    assert not np.array_equal(a[-1]["pose"], c[-1]["pose"])


def test_image_latency_delays_the_image_by_exactly_its_steps():
    now = sim.make("whiteboard_erasing", seed=2, **SMALL)
    late = sim.make("whiteboard_erasing", seed=2, image_latency_ms=200.0, **SMALL)
    now_obs, late_obs = [now.reset()], [late.reset()]
    for _ in range(30):
        action = now.expert_action()
        now_obs.append(now.step(action)[0])
        late_obs.append(late.step(action)[0])
    for k in range(2, 31):
        assert np.array_equal(late_obs[k]["image"], now_obs[k - 2]["image"])
        assert np.array_equal(late_obs[k]["tactile"], now_obs[k]["tactile"])
    assert any(not np.array_equal(now_obs[k]["image"], now_obs[k - 2]["image"]) for k in range(2, 31))


def run(env, edit, until=None):
    """Expert actions passed through ``edit(env, action)`` until the episode (or ``until``) ends."""
    env.reset()
    while True:
        _obs, info = env.step(edit(env, env.expert_action()))
        if info["done"] or (until and until(env)):
            return info


def test_the_expert_through_the_api_succeeds():
    info = run(sim.make("whiteboard_erasing", seed=0, **SMALL), lambda env, a: a)
    assert info["stages"] == {"First Erase": True, "Second Erase": True, "Whole Task": True}
    assert info["end_reason"] == "done"


def test_no_squeeze_fails_acquire():
    def light_touch(env, action):  # never closes past a light touch of the bulb
        action[9] = max(action[9], env.scene.sizes["bulb_w"] - 0.002)
        return action

    env = sim.make("fluid_transfer", seed=0, **SMALL)
    run(env, light_touch, until=lambda e: e.task.decided(e.scene, "Acquire") is not None)
    assert env.task.decided(env.scene, "Acquire") is False
    assert env.scene.extras["volume_ml"] < 0.5


def test_pressing_too_hard_is_a_safety_stop_that_ends_the_episode():
    def press_deeper(env, action):
        t = env.time_s + 0.1
        if env.plan.phase(t) in ("press", "wipe"):
            target, width = apply_action(env.commanded_pose(), action)
            target[2] -= 0.03
            return relative_action(env.commanded_pose(), target, width)
        return action

    env = sim.make("whiteboard_erasing", seed=0, **SMALL)
    info = run(env, press_deeper)
    assert info["end_reason"] == "safety_stop" and info["done"]
    assert info["stages"] == {"First Erase": False, "Second Erase": False, "Whole Task": False}
    assert info["time_s"] < 8.0


def test_letting_go_after_the_grasp_drops_the_tube():
    def let_go(env, action):
        if env.task.decided(env.scene, "Grasp"):
            action[9] = 0.08
        return action

    info = run(sim.make("test_tube_collection", seed=0, **SMALL), let_go)
    assert info["end_reason"] == "dropped"
    assert info["stages"] == {"Grasp": True, "Reorient": False, "Insert": False, "Whole Task": False}


@pytest.mark.slow
def test_pushing_past_parallel_fails_reorient():
    def overpush(env, action):
        if env.plan.phase(env.time_s + 0.1) in ("reorient", "reorient_hold"):
            target, width = apply_action(env.commanded_pose(), action)
            target[:3] += env.scene.extras["normal"] * 0.012
            return relative_action(env.commanded_pose(), target, width)
        return action

    info = run(sim.make("pencil_insertion", seed=0, **SMALL), overpush)
    assert info["stages"]["Reorient"] is False and info["stages"]["Whole Task"] is False


def test_the_observed_width_is_the_finger_bases_and_replaying_it_grasps():
    """The observed (and recorded) width is the gripper's own sensor at the finger bases, the servo
    setpoint: squeezing the tube it closes past the pads, which stay at the tube's width. So the
    observed poses and widths, replayed as commands, grasp again; the pads' width would not."""
    env = sim.make("test_tube_collection", seed=0, **SMALL)
    observed, pads = [env.reset()], [env.world.gripper_width()]
    while env.task.decided(env.scene, "Grasp") is None:
        observed.append(env.step(env.expert_action())[0])
        pads.append(env.world.gripper_width())
        assert observed[-1]["gripper_width"] == env.world.finger_base_width()
    assert env.task.decided(env.scene, "Grasp") is True
    assert observed[-1]["gripper_width"] < pads[-1] - 0.005  # the pads squeeze, the bases close further
    for _ in range(5):  # the replay's hand lags the expert's a little: a few steps more
        observed.append(env.step(env.expert_action())[0])
        pads.append(env.world.gripper_width())

    def replay(widths):
        again = sim.make("test_tube_collection", seed=0, action_reference="observed", **SMALL)
        obs = again.reset()
        for nxt, width in zip(observed[1:], widths[1:]):
            obs, _ = again.step(relative_action(obs["pose"].astype(float), nxt["pose"].astype(float), width))
            if again.task.decided(again.scene, "Grasp") is not None:
                break
        return again.task.decided(again.scene, "Grasp")

    assert replay([o["gripper_width"] for o in observed]) is True
    assert not replay(pads)  # commanding the tube's own width never grips it


@pytest.mark.parametrize("reference", ["commanded", "observed"])
def test_step_chunk_reaches_the_targets_the_chunk_names_relative_to_its_anchor(reference):
    expert = sim.make("pencil_insertion", seed=1, **SMALL)
    expert.reset()
    targets, widths = [], []
    for _ in range(12):
        expert.step(expert.expert_action())
        targets.append(expert.commanded_pose())
        widths.append(expert.world.width_command_m)
    env = sim.make("pencil_insertion", seed=1, action_reference=reference, **SMALL)
    env.reset()
    setpoints, step = [], env.step

    def recording_step(action):  # step_chunk steps through env.step: note each setpoint
        out = step(action)
        setpoints.append((env.commanded_pose(), env.world.width_command_m))
        return out

    env.step = recording_step
    horizon, execute = 8, 4
    for start in (0, execute):  # chunks predicted at steps 0 and 4, each executed for 4 steps
        anchor = env.last_obs["pose"].astype(float)
        chunk = [relative_action(anchor, targets[start + i], widths[start + i]) for i in range(horizon)]
        obs, info = env.step_chunk(np.stack(chunk), steps=execute)
        assert obs is env.last_obs and env.k == start + execute and not info["done"]
    assert len(setpoints) == 2 * execute
    for (pose, width), target, want in zip(setpoints, targets, widths):
        np.testing.assert_allclose(pose_to_mat(pose), pose_to_mat(target), atol=1e-6)
        assert width == pytest.approx(want, abs=1e-9)


def test_a_chunk_led_by_the_hands_lag_trails_its_poses_less():
    expert = sim.make("pencil_insertion", seed=1, **SMALL)
    anchor = expert.reset()["pose"].astype(float)
    chunk = []
    for _ in range(12):  # the expert's approach, as one chunk relative to the start
        expert.step(expert.expert_action())
        chunk.append(relative_action(anchor, expert.commanded_pose(), expert.world.width_command_m))
    targets = [apply_action(anchor, row)[0][:3] for row in chunk]  # (3,) each

    def trail_mm(lead_s: float) -> float:
        env = sim.make("pencil_insertion", seed=1, action_lead_s=lead_s, **SMALL)
        env.reset()
        reached = []
        env.step_chunk(np.stack(chunk), on_step=lambda obs, _info: reached.append(obs["pose"][:3]))
        return 1000 * float(np.mean([np.linalg.norm(r - t) for r, t in zip(reached, targets)]))

    unled, led = trail_mm(0.0), trail_mm(0.06)
    assert led < 0.5 * unled, (unled, led)


def test_step_chunk_stops_when_the_episode_ends_and_checks_the_chunk():
    env = sim.make("pencil_insertion", seed=1, max_duration_s=0.3, **SMALL)
    pose = env.reset()["pose"].astype(float)
    hold = np.tile(relative_action(pose, pose, 0.0), (8, 1))  # stay put, 8 steps
    obs, info = env.step_chunk(hold)
    assert env.k == 3 and info["done"] and info["end_reason"] == "time_limit" and obs is env.last_obs
    with pytest.raises(ValueError, match=r"\(Ta, 10\)"):
        env.step_chunk(hold[0])
    with pytest.raises(ValueError, match="steps must be in"):
        env.step_chunk(hold, steps=9)


def test_config_is_checked():
    with pytest.raises(ValueError, match="control_rate_hz"):
        EnvConfig(control_rate_hz=0)
    with pytest.raises(ValueError, match="action_lead_s"):
        EnvConfig(action_lead_s=-0.01)
    with pytest.raises(ValueError, match="closed-loop tasks"):
        sim.make("lift_box")
