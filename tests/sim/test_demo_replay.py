"""A recorded demo's own actions, as the dataset reader gives them, replayed closed-loop on its seed.

One test-tube demo is recorded (MuJoCo, the lab) and ingested. `run_episode` then drives the env of
the same seed with an "oracle" in the policy's place: at each call, the dataset window anchored at
the env's current control step (row k * stride), i.e. the chunk a perfectly trained policy would
predict there. It checks the data path end to end (lead-in, clock fit, alignment, the reader's
relative actions, the env's chunk execution): before the recorder held the task still through the
QR lead-in, the dataset began up to 1.4 s into each demo and this replay grasped in 1 of 4 demos (3
of 3 since). The chunks name the poses the wrist went through, and the wrist trails its setpoint by
its weld's lag: commanded on time, a pencil demo's chunks arrive late and never insert; led by that
lag (params.yaml `evaluate.env.action_lead_s`), they complete the task. The demos' poses name
where the hand went, not how far past the rack face it pushed: with the recording hand's soft weld
a test-tube replay presses too lightly to turn the tube (Reorient fails); with the evaluation's
stiffer arm (`evaluate.env.weld_timeconst_s`) it completes the task.
"""

from pathlib import Path

import numpy as np
import pytest

from touchwild.formats.actions import relative_action
from touchwild.formats.dataset import open_dataset
from touchwild.formats.params import load_section
from touchwild.formats.session import Sensors, SessionMeta

# Imported before any MuJoCo EGL render (see test_policy_observation_equivalence.py).
from touchwild.models.policy.policy import Policy  # noqa: F401
from touchwild.models.reader import EpisodeWindowDataset, WindowSpec
from touchwild.sim.env import make
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.rollout import run_episode
from touchwild.sim.source import DemoSpec
from touchwild.sim.world.source import make_source

SEED = 1000
ROOT = Path(__file__).resolve().parents[2]


def _replay(tmp_path, monkeypatch, task: str):
    """(env factory, oracle, the recorded episode) for one demo of `task` on SEED, ingested."""
    from touchwild.pipeline.commands.ingest import run_ingest

    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    raw, out = tmp_path / "raw", tmp_path / "out"
    meta = SessionMeta(
        session_id="replay",
        task=task,
        environment="lab",
        gripper="tw-sim",
        sensors=Sensors(left="pad-L0", right="pad-R0"),
    )
    record_session(raw, meta, [DemoSpec(task, "lab", SEED, 17.5)], make_source, RecorderConfig(), seed=3)
    run_ingest(raw, out, None, figures=False)
    handle = open_dataset(out / "dataset")
    windows = EpisodeWindowDataset(
        handle, list(handle.keys), WindowSpec(2, 16, control_rate_hz=10.0), with_images=False
    )
    (episode,) = windows.episodes
    envs = []

    def new_env(**config):
        envs.append(make(task, image_size_px=64, **config))
        return envs[-1]

    def oracle(_observation) -> np.ndarray:
        row = min(envs[-1].k * episode.stride, len(episode.tactile) - 1)
        return windows[row]["action"].numpy()  # (Ta, 10), relative to that row's pose

    return new_env, oracle, episode


@pytest.mark.slow
def test_the_datasets_actions_replayed_on_the_demos_seed_grasp(tmp_path, monkeypatch):
    task = "test_tube_collection"
    new_env, oracle, episode = _replay(tmp_path, monkeypatch, task)
    start = new_env().reset(SEED)
    assert np.abs(start["pose"] - episode.pose[0]).max() < 1e-6  # the episode opens at the env's start
    result = run_episode(new_env(), oracle, SEED, execute_steps=8)
    assert result.stages["Grasp"], result
    pose = start["pose"].astype(float)
    stay = np.tile(relative_action(pose, pose, start["gripper_width"]), (16, 1))  # (Ta, 10)
    still = run_episode(make(task, image_size_px=64, max_duration_s=5.0), lambda _obs: stay, SEED, 8)
    assert not still.stages["Grasp"]  # the check can fail


@pytest.mark.slow
def test_a_pencil_demos_actions_led_by_the_hands_lag_complete_the_task(tmp_path, monkeypatch):
    from touchwild.pipeline.stages.evaluate import EvaluateParams

    new_env, oracle, _ = _replay(tmp_path, monkeypatch, "pencil_insertion")
    evaluation = load_section(EvaluateParams, ROOT / "params.yaml", "evaluate", required=True).env
    assert evaluation.action_lead_s > 0
    led = run_episode(new_env(**evaluation.model_dump(exclude={"image_size_px"})), oracle, SEED, 8)
    assert led.stages["Whole Task"], led
    on_time = run_episode(new_env(), oracle, SEED, execute_steps=8)
    assert not on_time.stages["Whole Task"], on_time


@pytest.mark.slow
def test_a_test_tube_demo_replayed_by_the_stiff_arm_completes_what_the_soft_hand_cannot(
    tmp_path, monkeypatch
):
    from touchwild.pipeline.stages.evaluate import EvaluateParams

    new_env, oracle, _ = _replay(tmp_path, monkeypatch, "test_tube_collection")
    evaluation = load_section(EvaluateParams, ROOT / "params.yaml", "evaluate", required=True).env
    stiff = run_episode(new_env(**evaluation.model_dump(exclude={"image_size_px"})), oracle, SEED, 8)
    assert stiff.stages["Whole Task"], stiff
    hand = evaluation.model_dump(exclude={"image_size_px"}) | {
        "weld_timeconst_s": 0.03,
        "action_lead_s": 0.06,
    }
    soft = run_episode(new_env(**hand), oracle, SEED, 8)
    assert not soft.stages["Reorient"], soft
