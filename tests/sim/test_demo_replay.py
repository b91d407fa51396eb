"""A recorded demo's own actions, as the dataset reader gives them, replayed closed-loop on its seed.

One test-tube demo is recorded (MuJoCo, the lab) and ingested. `run_episode` then drives the env of
the same seed with an "oracle" in the policy's place: at each call, the dataset window anchored at
the env's current control step (row k * stride), i.e. the chunk a perfectly trained policy would
predict there. It checks the data path end to end (lead-in, clock fit, alignment, the reader's
relative actions, the env's chunk execution): before the recorder held the task still through the
QR lead-in, the dataset began up to 1.4 s into each demo and this replay grasped in 1 of 4 demos (3
of 3 since). The replay is open-loop in content: each chunk is re-anchored on the observed pose,
which trails the commanded one by the hand's tracking lag, so it drifts from the demo (measured: it
grasps, then drops the tube before Reorient); a policy closes that loop through its camera.
"""

import numpy as np
import pytest

from touchwild.formats.actions import relative_action
from touchwild.formats.dataset import open_dataset
from touchwild.formats.session import Sensors, SessionMeta

# Imported before any MuJoCo EGL render (see test_policy_observation_equivalence.py).
from touchwild.models.policy.policy import Policy  # noqa: F401
from touchwild.models.reader import EpisodeWindowDataset, WindowSpec
from touchwild.sim.env import make
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.rollout import run_episode
from touchwild.sim.source import DemoSpec
from touchwild.sim.world.source import make_source

TASK, SEED = "test_tube_collection", 1000


@pytest.mark.slow
def test_the_datasets_actions_replayed_on_the_demos_seed_grasp(tmp_path, monkeypatch):
    from touchwild.pipeline.commands.ingest import run_ingest

    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    raw, out = tmp_path / "raw", tmp_path / "out"
    meta = SessionMeta(
        session_id="replay",
        task=TASK,
        environment="lab",
        gripper="tw-sim",
        sensors=Sensors(left="pad-L0", right="pad-R0"),
    )
    record_session(raw, meta, [DemoSpec(TASK, "lab", SEED, 17.5)], make_source, RecorderConfig(), seed=3)
    run_ingest(raw, out, None, figures=False)
    handle = open_dataset(out / "dataset")
    windows = EpisodeWindowDataset(
        handle, list(handle.keys), WindowSpec(2, 16, control_rate_hz=10.0), with_images=False
    )
    (episode,) = windows.episodes
    env = make(TASK, image_size_px=64)

    def oracle(_observation) -> np.ndarray:
        row = min(env.k * episode.stride, len(episode.tactile) - 1)
        return windows[row]["action"].numpy()  # (Ta, 10), relative to that row's pose

    start = env.reset(SEED)
    assert np.abs(start["pose"] - episode.pose[0]).max() < 1e-6  # the episode opens at the env's start
    result = run_episode(env, oracle, SEED, execute_steps=8)
    assert result.stages["Grasp"], result
    pose = start["pose"].astype(float)
    stay = np.tile(relative_action(pose, pose, start["gripper_width"]), (16, 1))  # (Ta, 10)
    still = run_episode(make(TASK, image_size_px=64, max_duration_s=5.0), lambda _obs: stay, SEED, 8)
    assert not still.stages["Grasp"]  # the check can fail
