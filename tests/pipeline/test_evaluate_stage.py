"""The evaluate stage on a tiny policy: episodes in the simulated task, Wilson intervals recomputable
from the per-episode rows, results independent of the worker count, videos, seed checks."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from _evaluation_fixtures import evaluate_stage, tiny_policy_dir
from _metrics_checks import assert_headline

from touchwild.pipeline.evaluate.stats import wilson


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory):
    return tiny_policy_dir(tmp_path_factory.mktemp("policy") / "tube")


def test_episodes_scores_and_videos(policy_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    result, out, figures = evaluate_stage(policy_dir, tmp_path, "two", workers=2)
    assert result.exit_code == 0, result.output
    rows = pq.read_table(out / "episodes.parquet").to_pylist()
    summary = json.loads((out / "summary.json").read_text())
    assert [r["seed"] for r in rows] == [500, 501, 502] == summary["seeds"]
    for column in ("Grasp", "Reorient", "Insert", "Whole Task"):  # every cell recomputes from the rows
        expected = wilson(sum(r[column] for r in rows), len(rows)).as_dict()
        assert summary["columns"][column] == pytest.approx(expected)
    assert sum(summary["end_reasons"].values()) == 3 and all(r["steps"] > 0 for r in rows)
    assert all(r["end_reason"] in {"done", "dropped", "safety_stop", "time_limit"} for r in rows)
    assert 0 < summary["policy_share"] < 1
    rates = assert_headline(tmp_path / "metrics" / "two.json", "evaluate")
    assert rates == {column: summary["columns"][column]["rate"] for column in summary["columns"]}
    videos = sorted(figures.glob("*.mp4"))
    assert videos and all(v.stat().st_size > 1000 for v in videos)

    one, out_one, _ = evaluate_stage(policy_dir, tmp_path, "one", workers=1)  # the worker count: no change
    assert one.exit_code == 0, one.output
    again = pq.read_table(out_one / "episodes.parquet").to_pylist()
    timing = {"policy_s", "sim_s"}
    assert [{k: v for k, v in r.items() if k not in timing} for r in again] == [
        {k: v for k, v in r.items() if k not in timing} for r in rows
    ]


def test_seeds_of_training_demos_are_refused(policy_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    truth = tmp_path / "raw" / "sim" / "sim-a" / "ground_truth" / "truth.yaml"
    truth.parent.mkdir(parents=True)
    truth.write_text(
        yaml.safe_dump({"version": 1, "session_id": "sim-a", "demos": [{"demo_id": "demo_00", "seed": 501}]})
    )
    result, _, _ = evaluate_stage(policy_dir, tmp_path, "clash", workers=1, raw=tmp_path / "raw")
    assert result.exit_code == 1 and "seeds [501] are training demos' (sim-a/demo_00)" in result.output


def test_an_evaluation_s_own_seeds_and_steps_override_the_section_s(policy_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    own = {"policy": "tube", "episodes": 2, "seed_start": 9000, "execute_steps": 3, "sampler": "ddpm"}
    result, out, _ = evaluate_stage(policy_dir, tmp_path, "val", workers=1, runs={"val": own})
    assert result.exit_code == 0, result.output
    rows = pq.read_table(out / "episodes.parquet").to_pylist()
    summary = json.loads((out / "summary.json").read_text())
    assert [r["seed"] for r in rows] == [9000, 9001] == summary["seeds"]
    assert summary["execute_steps"] == 3 and summary["sampler"] == "ddpm"
    assert all(r["chunks"] == -(-r["steps"] // 3) for r in rows)  # 3 steps a chunk


def test_a_missing_policy_names_its_stage(tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    result, _, _ = evaluate_stage(tmp_path / "nothing", tmp_path, "gone", workers=1)
    assert result.exit_code == 1 and "run `dvc repro policy@tube`" in result.output


def test_wilson_intervals():
    assert wilson(0, 20).low == 0.0 and wilson(0, 20).high == pytest.approx(0.1611, abs=1e-4)
    assert wilson(20, 20).low == pytest.approx(0.8389, abs=1e-4) and wilson(20, 20).high == 1.0
    half = wilson(10, 20)
    assert half.value == 0.5 and half.low == pytest.approx(0.2993, abs=1e-4)
    assert np.isnan(wilson(0, 0).value)
    with pytest.raises(ValueError, match="0..n"):
        wilson(3, 2)
