"""`--robot sim`: the loop at the control rate on the simulated world, its camera and its pads through
emulated serial ports, logged to a session folder that reads as a raw session."""

from __future__ import annotations

import numpy as np
from _deploy_fixtures import sim_spec, tiny_policy

from touchwild.formats.session import list_session, read_session_meta
from touchwild.formats.tactile_csv import read_tactile_csv
from touchwild.formats.trajectory import demo_poses, read_trajectory
from touchwild.formats.video import VideoStream
from touchwild.pipeline.deploy.log import read_steps
from touchwild.pipeline.deploy.session import run_session


def test_an_episode_runs_to_the_tasks_time_limit_and_its_log_reads_as_a_raw_session(tmp_path):
    spec = sim_spec(tmp_path, tiny_policy(tmp_path / "policy"))
    summary = run_session(spec)
    (episode,) = summary["episodes"]
    assert episode["stop"] is None and episode["end_reason"] == "time_limit"
    assert set(episode["stages"]) >= {"Whole Task"} and summary["whole_task"]["n"] == 1
    assert episode["chunks"] >= 2 and episode["steps"] >= 10  # 1.5 s at 10 Hz, after calibration

    folder = spec.session_dir
    meta = read_session_meta(folder)
    assert meta.task == spec.task and meta.sensors.left == "pad-L0"
    listing = list_session(folder)
    assert [v.name for v in listing.videos] == ["episode_seed500.MP4"] and not listing.rejected
    for side in ("left", "right"):
        pads = read_tactile_csv(folder / f"tactile_{side}.csv")
        assert len(pads) >= 20 and pads.values.shape[1:] == (12, 32)
    frames, pose, width, valid = demo_poses(read_trajectory(folder / "trajectory.csv"), "episode_seed500")
    video = list(VideoStream(listing.videos[0]))
    assert len(video) == len(frames) and valid.all() and video[0].image.shape == (216, 288, 3)
    assert frames.tolist() == list(range(len(frames)))
    assert len(frames) >= 45 + 30  # the QR clock lead-in (1.5 s at 30 fps), then a second or more

    events = read_steps(folder)
    steps = [e for e in events if e["event"] == "step"]
    assert len(steps) == episode["steps"]
    written = [s["video_frame"] for s in steps if s["video_frame"] is not None]  # none before the first frame
    assert written == sorted(written) and 45 <= written[-1] < len(frames)  # past the lead-in by the end
    np.testing.assert_allclose(pose[0], steps[0]["robot"]["pose"], atol=1e-3)  # the world held still
    assert np.isclose(width[0], steps[0]["robot"]["width_m"])
    chunks = [e for e in events if e["event"] == "chunk"]
    assert len(chunks) == episode["chunks"]
    period_ns = 100_000_000
    for chunk in chunks:
        assert np.array(chunk["actions"]).shape == (8, 10)
        obs_time = chunk["observation_times_ns"]["camera"][-1]
        rows = chunk["row_times_ns"]
        assert rows == [obs_time + (i + 1) * period_ns for i in range(8)]  # timed from the capture
        assert [w["time_ns"] for w in chunk["sent"]] == rows[chunk["dropped"] :]
        assert chunk["dropped"] >= 1  # the sim robot takes a period's target at its start: row 0 is gone
        assert chunk["obs_age_ms"] >= 0 and chunk["inference_ms"] > 0
    assert summary["budget"]["chunks"] == len(chunks)


def test_rows_that_cannot_be_reached_in_time_are_never_sent(tmp_path):
    """A robot that acts 450 ms after a command: rows due sooner than that after inference are dropped."""
    spec = sim_spec(tmp_path, tiny_policy(tmp_path / "policy"))
    config = spec.config.model_copy(
        update={"latency": spec.config.latency.model_copy(update={"robot_action_ms": 450})}
    )
    run_session(sim_spec(tmp_path, spec.policy_file, config=config))
    chunks = [e for e in read_steps(spec.session_dir) if e["event"] == "chunk"]
    assert chunks
    for chunk in chunks:
        logged = chunk["host_time_ns"]  # after the plan was sent
        assert all(w["time_ns"] >= logged + 450e6 - 150e6 for w in chunk["sent"])  # sent before logging
        assert chunk["dropped"] >= 5  # +100 .. +500 ms rows, with the sim's own period


def test_a_deployment_ingests_like_a_recording(tmp_path, monkeypatch):
    """`touchwild ingest` on the deployment's folder: its video's QR clock lead-in fits, its frames pair
    with the pads, and the episode is in the dataset with the image, pads and pose of each sample."""
    from click.testing import CliRunner

    from touchwild.formats.dataset import open_dataset
    from touchwild.pipeline.cli import main

    raw = tmp_path / "raw"
    spec = sim_spec(tmp_path, tiny_policy(tmp_path / "policy"), duration_s=2.5, session_dir=raw / "deploy-1")
    run_session(spec)
    out = tmp_path / "out"
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")  # the stages' runs are not this checkout's
    result = CliRunner().invoke(main, ["ingest", "--raw", str(raw), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "deploy-1/episode_seed500: 45 codes, ±16.7 ms" in result.output  # the lead-in, one code a frame
    dataset = open_dataset(out)
    assert dataset.keys == ["deploy-1/episode_seed500"]
    rows = dataset.episode("deploy-1/episode_seed500").to_pylist()
    assert len(rows) >= 30  # 2.5 s at 30 fps, less the lead-in's margin
    events = read_steps(spec.session_dir)
    first = next(e["time_ns"] for e in events if e["event"] == "step")
    last = next(e["host_time_ns"] for e in events if e["event"] == "episode_end")  # the video ends before it
    for row in rows:  # on the host clock the log kept, within the lead-in fit's half width
        assert first - 2e8 < row["image_time_ns"] < last + 2e8
        assert abs(row["tactile_time_ns"] - row["image_time_ns"]) < 1e8
        assert len(row["pose"]) == 7 and row["gripper_width"] > 0
