"""End to end: the MuJoCo source through the session recorder, read back with the format readers."""

import numpy as np
import pytest

from touchwild.formats import ground_truth as gt
from touchwild.formats.session import Sensors, SessionMeta, demo_videos
from touchwild.formats.tactile_csv import read_tactile_csv
from touchwild.formats.video import VideoStream
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.source import DemoSpec
from touchwild.sim.world.source import make_source


@pytest.mark.slow
def test_recorded_session_carries_what_the_pads_felt(tmp_path):
    meta = SessionMeta(
        session_id="world-e2e",
        task="lift_bottle",
        environment="market",
        gripper="tw-sim",
        sensors=Sensors(left="pad-L7", right="pad-R7"),
    )
    spec = DemoSpec("lift_bottle", "market", 5, 7.0)
    session = record_session(
        tmp_path, meta, [spec], make_source, RecorderConfig(preroll_s=0.5, postroll_s=0.5), seed=5
    )
    truth = gt.read_ground_truth(session)
    state = truth.demo_state("demo_00").to_pydict()
    assert max(state["success"]) == 1.0
    frames = list(VideoStream(demo_videos(session)[0]))
    assert len(frames) == len(state["force_left_n"]) and frames[0].image.shape[1] == 288
    # CSV rows sampled while the left pad was loaded read higher than rows while it was free
    log = read_tactile_csv(session / "tactile_left.csv")
    sample_ns = truth.pads["left"].sample_ns_by_csv_row()
    frame_ns = np.array(state["host_time_ns"])
    force = np.array(state["force_left_n"])[
        np.clip(np.searchsorted(frame_ns, sample_ns), 0, len(frame_ns) - 1)
    ]
    signal = log.values.reshape(len(log), -1).astype(float).sum(axis=1)
    loaded, free = signal[force > 2.0], signal[(force == 0.0) & (sample_ns < frame_ns[0] + 1e9)]
    assert len(loaded) > 10 and len(free) > 10
    assert loaded.min() > free.max()
