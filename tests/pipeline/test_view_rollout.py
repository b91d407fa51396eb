"""`touchwild view --evaluation`: an evaluation's episode replayed from its seed into a Rerun
recording, read back with Rerun's own reader: the same end as the evaluation's row, every stream
on the simulation's timeline, each chunk as predicted and as run; clear errors."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from _evaluation_fixtures import evaluate_stage, tiny_policy_dir
from _rerun_fixtures import instances, read_rrd, view

from touchwild.formats.actions import apply_action
from touchwild.pipeline.evaluate.rollouts import RolloutJob, replay

pytest.importorskip("rerun")


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaluation")
    policy = tiny_policy_dir(root / "policy" / "tube")
    result, out, _ = evaluate_stage(policy, root, "tube-eval", workers=1, episodes=2, videos=False)
    assert result.exit_code == 0, result.output
    return out


def seconds(batches: list) -> list[float]:
    """The rows' times on the `sim_time` timeline, in seconds."""
    timed = [batch.column("sim_time") for batch in batches if "sim_time" in batch.schema.names]
    return [t / 1e9 for times in timed for t in times.cast("int64").to_pylist()]


def test_a_replayed_episode_holds_every_stream_on_the_simulation_s_clock(evaluation, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    row = pq.read_table(evaluation / "episodes.parquet").to_pylist()[1]
    result = view(
        "--evaluation", str(evaluation), "--seed", str(row["seed"]), "--save", str(tmp_path / "r.rrd")
    )
    assert result.exit_code == 0, result.output
    assert f"seed {row['seed']}: {row['end_reason']}," in result.output and "warning" not in result.output
    streams = read_rrd(tmp_path / "r.rrd")

    job = RolloutJob.from_dict(json.loads((evaluation / "summary.json").read_text())["rollout"])
    episode = replay(job, row["seed"])  # the same seed again: the streams' source, frame by frame
    assert (episode.end_reason, episode.steps) == (row["end_reason"], row["steps"])
    frame_s = [f.time_s for f in episode.frames]
    assert len(frame_s) == row["steps"] + 1  # the reset's frame, then one per control step
    for entity in ("/camera", "/tactile/left", "/tactile/right", "/force/total", "/world/gripper"):
        np.testing.assert_allclose(seconds(streams[entity]), frame_s, atol=1e-6)
    image = np.array(instances(streams["/camera"], "Image:buffer")[-1], np.uint8)
    np.testing.assert_array_equal(image, episode.frames[-1].image.reshape(-1))
    np.testing.assert_allclose(
        instances(streams["/force/total"], "Scalars:scalars"),
        [f.tactile.sum() for f in episode.frames],
        rtol=1e-5,
    )
    np.testing.assert_allclose(
        instances(streams["/world/gripper"], "Transform3D:translation"),
        [f.pose[:3] for f in episode.frames],
        rtol=1e-6,
    )

    chunks = episode.predicted
    assert len(chunks) == row["chunks"] and sum(c.executed for c in chunks) == row["steps"]
    predicted = instances(streams["/world/chunk/predicted"], "LineStrips3D:strips")
    executed = instances(streams["/world/chunk/executed"], "LineStrips3D:strips")
    assert len(predicted) == len(executed) == len(chunks)
    np.testing.assert_allclose(
        seconds(streams["/world/chunk/predicted"]), [c.time_s for c in chunks], atol=1e-6
    )
    first = chunks[0]
    targets = np.stack([apply_action(first.anchor.astype(float), a)[0][:3] for a in first.actions])  # (Ta, 3)
    np.testing.assert_allclose(predicted[0], targets, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(executed[0], targets[: first.executed], rtol=1e-5, atol=1e-7)
    assert len(instances(streams["/gripper_width/commanded"], "Scalars:scalars")) == row["steps"]

    for column in ("Grasp", "Reorient", "Insert", "Whole Task"):
        met = instances(streams[f"/stages/{column.lower().replace(' ', '_')}"], "Scalars:scalars")
        assert met == [float(f.stages[column]) for f in episode.frames]
    events = instances(streams["/events"], "TextLog:text")
    assert events[-1] == f"end: {row['end_reason']}"
    assert events[:-1] == [f"{c} met" for c in ("Grasp", "Reorient", "Insert", "Whole Task") if row[c]]


def test_an_unknown_seed_an_old_summary_or_a_missing_policy_is_one_clear_error(evaluation, tmp_path):
    unknown = view("--evaluation", str(evaluation), "--seed", "7", "--save", str(tmp_path / "a.rrd"))
    assert unknown.exit_code == 1 and "Traceback" not in unknown.output
    assert "--seed 7: not one of evaluate@tube-eval's 2 episodes (seeds 500..501)" in unknown.output

    old = tmp_path / "old"
    old.mkdir()
    summary = json.loads((evaluation / "summary.json").read_text())
    (old / "episodes.parquet").write_bytes((evaluation / "episodes.parquet").read_bytes())
    (old / "summary.json").write_text(json.dumps({k: v for k, v in summary.items() if k != "rollout"}))
    stale = view("--evaluation", str(old), "--save", str(tmp_path / "b.rrd"))
    assert stale.exit_code == 1 and "run `dvc repro evaluate@tube-eval` again" in stale.output

    summary["rollout"]["policy_file"] = str(tmp_path / "gone.safetensors")
    (old / "summary.json").write_text(json.dumps(summary))
    gone = view("--evaluation", str(old), "--save", str(tmp_path / "c.rrd"))
    assert gone.exit_code == 1 and f"its policy {tmp_path / 'gone.safetensors'} is not there" in gone.output

    both = view(
        "--evaluation", str(evaluation), "--dataset", str(tmp_path), "--save", str(tmp_path / "d.rrd")
    )
    assert both.exit_code == 2 and "give one of --dataset DIR and --evaluation DIR" in both.output
    assert not any((tmp_path / f"{n}.rrd").exists() for n in "abcd")
