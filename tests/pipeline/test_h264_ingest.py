"""Camera-like videos: the ingest reads H.264 and 10-bit HEVC at other sizes as it reads the generator's
MPEG-4."""

from __future__ import annotations

import click
import numpy as np
import pytest
from click.testing import CliRunner

from touchwild.formats.dataset import episode_key, open_dataset
from touchwild.formats.ground_truth import read_ground_truth
from touchwild.formats.video import VideoStream, probe_video
from touchwild.pipeline.bench.ingest import _frame_size, reencode
from touchwild.pipeline.cli import main


def test_reencode_keeps_every_frame_and_its_time(tmp_path, make_sessions, damage):
    (session,) = (
        damage.copy(s, tmp_path) for s in make_sessions(n_sessions=1, demos=1, duration_s=1.0, seed=3)
    )
    video = session / "demo_00.MP4"
    before = probe_video(video)
    reencode(video, (320, 240))  # in this process: it leaves swscale threads here (see the next test)
    after = probe_video(video)
    assert (after.codec, after.width, after.height) == ("h264", 320, 240)
    assert after.frame_count == before.frame_count and after.fps == pytest.approx(before.fps)
    times = np.array([f.time_s for f in VideoStream(video, pixels="luma")])
    np.testing.assert_allclose(times, np.arange(before.frame_count) / before.fps, atol=1e-3)


@pytest.mark.parametrize("codec, size_wh", [("h264", (960, 720)), ("hevc10", (640, 480))])
def test_ingest_of_camera_codecs_meets_the_sync_bounds(
    tmp_path, make_sessions, damage, monkeypatch, codec, size_wh
):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    raw, out = tmp_path / "raw", tmp_path / "out"
    (session,) = (
        damage.copy(s, raw)
        for s in make_sessions(n_sessions=1, demos=2, duration_s=4.0, display_hz=144.0, seed=11)
    )
    for video in sorted(
        session.glob("*.MP4")
    ):  # in this process, as the first test: the forked stage workers
        reencode(
            video, size_wh, codec
        )  # then convert 10-bit frames beside inherited swscale state (that hung once)
    result = CliRunner().invoke(
        main, ["ingest", "--raw", str(raw), "--out", str(out), "--no-figures"], catch_exceptions=False
    )
    assert result.exit_code == 0, result.output
    handle = open_dataset(out / "dataset")
    assert handle.quarantine.num_rows == 0 and handle.episodes.num_rows == 2
    truth = read_ground_truth(session)
    for episode in handle.episodes.to_pylist():
        assert (
            episode["samples"] > 0
            and episode["video_frames"] == probe_video(session / f"{episode['demo_id']}.MP4").frame_count
        )
        samples = handle.episode(
            episode_key(episode["session_id"], episode["demo_id"]), ["frame_index", "image_time_ns"]
        )
        true_ns = truth.demos[episode["demo_id"]].host_time_ns[samples["frame_index"].to_numpy()]
        error_ms = np.abs(samples["image_time_ns"].to_numpy() - true_ns) / 1e6
        assert (
            np.median(error_ms) <= 5.0
        )  # the 144 Hz display: milliseconds, as on the generator's own videos


def test_frame_size_option_is_checked():
    assert _frame_size("1920x1440") == (1920, 1440)
    for bad in ("1920", "1921x1440", "axb", "32x32"):
        with pytest.raises(click.BadParameter):
            _frame_size(bad)
