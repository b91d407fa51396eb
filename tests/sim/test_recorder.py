"""The recorder writes the raw format, and its ground truth agrees with what is in the files."""

import cv2
import numpy as np
import pytest
from pyzbar import pyzbar

from touchwild.formats import ground_truth as gt
from touchwild.formats.qr_payload import decode_payload
from touchwild.formats.session import demo_videos, read_session_meta
from touchwild.formats.tactile_csv import read_tactile_csv
from touchwild.formats.trajectory import demo_poses, read_trajectory
from touchwild.formats.video import VideoStream
from touchwild.sim.procedural import make_source
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.source import DemoSpec


@pytest.fixture(scope="module")
def session(make_sessions):
    return make_sessions(1, demos=2, duration_s=3.0, display_hz=144.0)[0]


def test_layout_and_meta(session):
    names = sorted(p.name for p in session.iterdir())
    assert names == [
        "demo_00.MP4",
        "demo_01.MP4",
        "ground_truth",
        "session.yaml",
        "tactile_left.csv",
        "tactile_right.csv",
        "trajectory.csv",
    ]
    meta = read_session_meta(session)
    truth = gt.read_ground_truth(session)
    assert meta.qr_display_latency_ms == pytest.approx(truth.meta["display"]["mean_delay_ms"], abs=1e-3)
    assert meta.qr_display_latency_ms == pytest.approx(8.0 + 500 / 144, abs=1e-3)


def test_pad_truth_matches_csv(session):
    truth = gt.read_ground_truth(session)
    for side in ("left", "right"):
        log = read_tactile_csv(session / f"tactile_{side}.csv")
        pad = truth.pads[side]
        assert log.report.rows_removed == 0
        got = pad.received
        assert len(log) == got.sum() == truth.meta["pads"][side]["received"]
        np.testing.assert_array_equal(log.host_time_ns, pad.arrival_ns[got])
        np.testing.assert_array_equal(log.seq, pad.seq[got])
        np.testing.assert_array_equal(log.device_time_us, pad.device_time_us[got])
        assert np.abs(log.values.astype(int) - pad.true_counts[got]).mean() < 3  # read noise only
        assert np.all(pad.true_counts.reshape(len(pad.seq), -1).min(axis=1) > 0)  # every sample was taken
        # pads stream between demos too: samples span the whole session, beyond the videos
        demo_frames = list(truth.demos.values())
        assert (
            pad.sample_ns[0] < demo_frames[0].host_time_ns[0]
            and pad.sample_ns[-1] > demo_frames[-1].host_time_ns[-1]
        )


def test_video_frames_and_container_times(session):
    truth = gt.read_ground_truth(session)
    for video in demo_videos(session):
        frames = truth.demos[video.stem]
        times = [f.time_s for f in VideoStream(video)]
        assert len(times) == len(frames.host_time_ns)
        np.testing.assert_allclose(times, frames.camera_time_s, atol=1e-6)
        drift_ppm = truth.meta["camera"]["drift_ppm"]
        host_s = (frames.host_time_ns - frames.host_time_ns[0]) / 1e9
        np.testing.assert_allclose(host_s, frames.camera_time_s * (1 + drift_ppm * 1e-6), atol=1e-9)


def test_decoded_codes_agree_with_truth(session):
    truth = gt.read_ground_truth(session)
    codes = truth.codes.to_pydict()
    lit = dict(zip(codes["drawn_ns"], zip(codes["lit_ns"], codes["unlit_ns"])))
    frames = truth.demos["demo_00"]
    decoded = 0
    for frame in VideoStream(session / "demo_00.MP4", stop=150):
        found = pyzbar.decode(cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY))
        if not found:
            continue
        text = found[0].data.decode()
        k = frame.index
        assert text in (frames.qr_payload[k], frames.qr_second_payload[k])
        lit_ns, unlit_ns = lit[decode_payload(text)]
        assert (
            lit_ns < frames.exposure_end_ns[k] and unlit_ns > frames.exposure_start_ns[k]
        )  # lit while exposed
        decoded += 1
    clean = int((frames.qr_in_view & (frames.qr_weight > 0.99)).sum())
    assert clean > 30 and decoded >= 0.8 * clean


def test_trajectory_and_state(session):
    truth = gt.read_ground_truth(session)
    table = read_trajectory(session / "trajectory.csv")
    for demo_id, frames in truth.demos.items():
        idx, pose, width, valid = demo_poses(table, demo_id)
        assert idx.tolist() == list(range(len(frames.host_time_ns)))
        np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, atol=1e-5)
        assert not valid[0] and valid[-1]  # SLAM is lost while the QR screen covers the view
        state = truth.demo_state(demo_id)
        force = np.asarray(state.column("contact_force_left_n").to_pylist())
        assert force[0] == 0 and force.max() > 1.0
        np.testing.assert_allclose(width, state.column("gripper_width_m").to_numpy(), atol=1e-6)
        assert width[np.argmax(force)] < width[0]  # squeezing when the force peaks


def test_tactile_follows_contact_force(session):
    truth = gt.read_ground_truth(session)
    frames = truth.demos["demo_00"]
    state = truth.demo_state("demo_00")
    force = np.asarray(state.column("contact_force_left_n").to_pylist())
    pad = truth.pads["left"]
    inside = (pad.sample_ns >= frames.host_time_ns[0]) & (pad.sample_ns <= frames.host_time_ns[-1])
    at_frame = np.searchsorted(frames.host_time_ns, pad.sample_ns[inside]).clip(0, len(force) - 1)
    signal = pad.true_counts[inside].reshape(inside.sum(), -1).astype(float).sum(axis=1)
    assert np.corrcoef(signal, force[at_frame])[0, 1] > 0.95


def test_same_seed_same_bytes(make_sessions, tmp_path):
    meta = read_session_meta(make_sessions(1, demos=1, duration_s=1.5)[0])
    spec = DemoSpec("cube_pick", "lab", 3000, 1.5)
    config = RecorderConfig(preroll_s=0.5, gap_s_range=(0.5, 1.0), postroll_s=0.5)
    first = record_session(tmp_path / "a", meta, [spec], make_source, config, seed=3)
    again = record_session(tmp_path / "b", meta, [spec], make_source, config, seed=3)
    for name in (
        "tactile_left.csv",
        "tactile_right.csv",
        "trajectory.csv",
        "session.yaml",
        "ground_truth/truth.yaml",
    ):
        assert (first / name).read_bytes() == (again / name).read_bytes(), name
    for a, b in zip(VideoStream(first / "demo_00.MP4"), VideoStream(again / "demo_00.MP4"), strict=True):
        assert np.array_equal(a.image, b.image)
    other = record_session(tmp_path / "c", meta, [spec], make_source, config, seed=4)
    assert (other / "tactile_left.csv").read_bytes() != (first / "tactile_left.csv").read_bytes()


def test_demo_without_lead_in(make_sessions):
    session = make_sessions(1, demos=2, duration_s=1.5, no_qr_demos=(1,))[0]
    truth = gt.read_ground_truth(session)
    assert not truth.demos["demo_01"].qr_in_view.any() and (truth.demos["demo_01"].qr_payload == "").all()
    assert truth.demos["demo_00"].qr_in_view.any()
    assert not any(pyzbar.decode(f.image) for f in VideoStream(session / "demo_01.MP4", stop=60))


def test_pad_reset_session(make_sessions):
    session = make_sessions(1, demos=2, duration_s=2.0, pad_reset=True)[0]
    log = read_tactile_csv(session / "tactile_left.csv")
    restart = np.flatnonzero(np.diff(log.seq) < 0)
    assert len(restart) == 1 and log.seq[restart[0] + 1] <= 2  # seq restarts (its first frame may be dropped)
    assert log.device_time_us[restart[0] + 1] < log.device_time_us[restart[0]]


class _Broken:
    """A source that fails after a few frames."""

    def __init__(self, spec):
        self.inner, self.calls, self.duration_s = make_source(spec), 0, spec.duration_s

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def render(self):
        self.calls += 1
        if self.calls > 20:
            raise RuntimeError("simulated crash")
        return self.inner.render()


def test_failure_leaves_nothing(make_sessions, tmp_path):
    meta = read_session_meta(make_sessions(1, demos=1, duration_s=1.5)[0])
    with pytest.raises(RuntimeError, match="simulated crash"):
        record_session(
            tmp_path, meta, [DemoSpec("cube_pick", "lab", 1, 1.5)], _Broken, RecorderConfig(), seed=1
        )
    assert list(tmp_path.iterdir()) == []
