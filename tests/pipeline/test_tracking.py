"""MLflow helper: one run per stage run with stage, commit and input hashes; never fails the stage."""

from __future__ import annotations

import warnings
from pathlib import Path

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


def test_the_experiment_opens_on_its_runs_not_the_genai_view(local_mlflow):
    """MLflow 3 shows an experiment without a kind as GenAI ("Send your first trace"); ours is
    tagged for model development, also when it was made before the tag existed."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{local_mlflow / 'mlflow.db'}")
    with stage_run("qr_decode"):
        pass
    experiment = client.get_experiment_by_name(tracking.EXPERIMENT)
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    client.delete_experiment_tag(experiment.experiment_id, "mlflow.experimentKind")
    with stage_run("align"):
        pass
    tags = client.get_experiment_by_name(tracking.EXPERIMENT).tags
    assert tags["mlflow.experimentKind"] == "custom_model_development"


def test_the_session_stages_log_their_clock_fits_and_input_hashes(local_mlflow, make_sessions):
    import json
    import shutil

    from click.testing import CliRunner
    from mlflow.tracking import MlflowClient

    from touchwild.pipeline.cli import main

    (session,) = make_sessions(n_sessions=1, demos=1, duration_s=2.0, seed=3)
    raw = local_mlflow / "raw"
    shutil.copytree(session, raw / session.name)
    for args in (
        ["qr-decode", "--raw", str(raw), "--out", str(local_mlflow / "qr")],
        ["align", "--raw", str(raw), "--qr", str(local_mlflow / "qr"), "--out", str(local_mlflow / "al")],
        ["dataset", "--raw", str(raw), "--qr", str(local_mlflow / "qr"), "--align", str(local_mlflow / "al")]
        + ["--out", str(local_mlflow / "out")],
        [
            "sync-report",
            "--raw",
            str(raw),
            "--qr",
            str(local_mlflow / "qr"),
            "--align",
            str(local_mlflow / "al"),
        ]
        + ["--dataset", str(local_mlflow / "out" / "dataset"), "--out", str(local_mlflow / "figures")],
    ):
        assert CliRunner().invoke(main, ["stage", *args]).exit_code == 0
    client = MlflowClient(f"sqlite:///{local_mlflow / 'mlflow.db'}")
    (experiment,) = [e for e in client.search_experiments() if e.name == tracking.EXPERIMENT]
    runs = {r.data.tags["stage"]: r for r in client.search_runs([experiment.experiment_id])}
    assert {s: "input_hash.sessions" in r.data.tags for s, r in runs.items()} == dict.fromkeys(
        ("qr_decode", "align", "dataset", "sync_report"), True
    )
    for stage, name in (("qr_decode", "clock_fits.json"), ("align", "pad_fits.json")):
        assert name in [a.path for a in client.list_artifacts(runs[stage].info.run_id)]
        doc = json.loads(
            Path(client.download_artifacts(runs[stage].info.run_id, name, str(local_mlflow))).read_text()
        )
        assert session.name in doc
    fits = json.loads((local_mlflow / "clock_fits.json").read_text())[session.name]
    assert fits["demo_00"]["status"] == "ok" and fits["demo_00"]["uncertainty_ms"] > 0


def test_sim_record_is_an_mlflow_run_with_its_params_and_counts(local_mlflow):
    import yaml
    from click.testing import CliRunner
    from mlflow.tracking import MlflowClient

    from touchwild.pipeline.cli import main

    sim = {
        "source": "procedural",
        "tasks": ["cube_pick"],
        "environments": ["lab"],
        "sessions": 1,
        "demos_per_session": 1,
        "demo_duration_s": 1.5,
        "preroll_s": 0.2,
        "postroll_s": 0.2,
        "gap_s_range": [0.2, 0.3],
        "lead_in": {"hold_s_range": [0.2, 0.3], "remove_s": 0.1},
        "workers": 1,
    }
    (local_mlflow / "params.yaml").write_text(yaml.safe_dump({"sim": sim}))
    args = ["stage", "sim-record", "--out", str(local_mlflow / "raw"), "--params", "params.yaml"]
    for _ in range(2):  # the second run generates nothing: every session is up to date
        assert CliRunner().invoke(main, args, catch_exceptions=False).exit_code == 0
    client = MlflowClient(f"sqlite:///{local_mlflow / 'mlflow.db'}")
    experiment = client.get_experiment_by_name(tracking.EXPERIMENT)
    runs = client.search_runs(
        [experiment.experiment_id], "tags.stage = 'sim_record'", order_by=["start_time"]
    )
    assert [r.data.metrics["sessions_generated"] for r in runs] == [1.0, 0.0]
    assert (
        runs[0].data.metrics["sessions_planned"] == 1.0 and runs[0].data.params["sim.source"] == "procedural"
    )
