"""MLflow helper: one run per stage run with stage, commit and input hashes; never fails the stage."""

from __future__ import annotations

import warnings

import pytest

from touchwild.pipeline import tracking
from touchwild.pipeline.tracking import flatten, stage_run, tree_hash


@pytest.fixture
def local_mlflow(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")  # marks tmp_path as the repo root
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.delenv("TOUCHWILD_MLFLOW", raising=False)
    return tmp_path


def test_stage_run_logs_tags_params_metrics_and_figures(local_mlflow):
    from mlflow.tracking import MlflowClient

    data = local_mlflow / "inputs"
    data.mkdir()
    (data / "a.txt").write_text("hello")
    figure = local_mlflow / "fig.png"
    figure.write_bytes(b"\x89PNG fake")
    with stage_run("dataset", params={"dataset": {"jpeg_quality": 90}}, inputs=[data]) as run:
        run.log_metrics({"samples": 12, "sync": {"p99_ms": 1.5, "bad": float("nan")}, "ok": True})
        run.log_figure(figure)
    assert run.active
    client = MlflowClient(f"sqlite:///{local_mlflow / 'mlflow.db'}")
    logged = client.get_run(run.run_id)
    assert logged.info.status == "FINISHED"
    assert logged.data.tags["stage"] == "dataset" and logged.data.tags["git_commit"]
    assert logged.data.tags["input_hash.inputs"] == tree_hash(data)
    assert logged.data.params == {"dataset.jpeg_quality": "90"}
    assert logged.data.metrics == {"samples": 12.0, "sync.p99_ms": 1.5, "ok": 1.0}
    assert (local_mlflow / "mlruns").is_dir() and list((local_mlflow / "mlruns").rglob("fig.png"))
    with pytest.raises(RuntimeError), stage_run("align") as failing:
        raise RuntimeError("stage broke")
    assert client.get_run(failing.run_id).info.status == "FAILED"


def test_unusable_mlflow_warns_once_and_the_stage_goes_on(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "unknown-scheme://nowhere")
    monkeypatch.setattr(tracking, "_warned", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):
            with stage_run("qr_decode", params={"a": 1}) as run:
                run.log_metrics({"x": 1.0})
                done = True
    assert done and not run.active
    assert len([w for w in caught if "MLflow tracking is off" in str(w.message)]) == 1


def test_flatten_nests():
    assert flatten({"a": {"b": {"c": 1}}, "d": 2}) == {"a.b.c": 1, "d": 2}


def test_tree_hash_changes_with_content(tmp_path):
    (tmp_path / "x").write_text("1")
    before = tree_hash(tmp_path)
    (tmp_path / "x").write_text("2")
    assert tree_hash(tmp_path) != before
