"""Materializing through Dagster runs the DVC stage: same bytes and dvc.lock as `dvc repro`,
metadata from the stage's files, checks that name the session, a sensor that finds sessions."""

import filecmp
import subprocess
import sys
from pathlib import Path

import dagster as dg
import pytest
from conftest import add_session, dvc, make_toy_project

from touchwild.pipeline.dagster_dvc import SESSIONS, build_definitions
from touchwild.pipeline.dvc_run import RetryPolicy, StageRunError, repro_stage


def run_sensor(defs: dg.Definitions, instance: dg.DagsterInstance) -> list[str]:
    """Evaluate the sessions sensor once, apply its partition requests, return the keys it added."""
    sensor = defs.get_sensor_def("new_sessions")
    result = sensor.evaluate_tick(dg.build_sensor_context(instance=instance, definitions=defs))
    added = [k for request in result.dynamic_partitions_requests for k in request.partition_keys]
    if added:
        instance.add_dynamic_partitions(SESSIONS.name, added)
    return added


def materialize(root: Path, stage: str, session: str | None, instance: dg.DagsterInstance):
    defs = build_definitions(root)
    return dg.materialize(
        list(defs.assets),
        selection=[dg.AssetKey(stage)],
        partition_key=session,
        instance=instance,
        raise_on_error=False,
    )


def assert_same_tree(a: Path, b: Path) -> None:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b and files_a, (a, b)
    for rel in files_a:
        assert filecmp.cmp(a / rel, b / rel, shallow=False), rel


@pytest.fixture
def instance():
    with dg.instance_for_test() as test_instance:
        yield test_instance


def test_session_partition_writes_what_dvc_repro_writes(tmp_path, monkeypatch, instance):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "1")
    monkeypatch.setenv("TOY_MLFLOW", "1")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    via_dagster, via_dvc = make_toy_project(tmp_path / "a"), make_toy_project(tmp_path / "b")
    defs = build_definitions(via_dagster)
    assert run_sensor(defs, instance) == ["s01", "s02"]

    for stage, outs in (
        ("decode", ["out/decode", "metrics/decode.json", "reports/toy"]),
        ("dataset", ["out/processed", "metrics/dataset.json"]),
    ):
        result = materialize(via_dagster, stage, "s01", instance)
        assert result.success, stage
        dvc(via_dvc, "repro", "--single-item", stage, TOY_MLFLOW="0")  # MLflow's store is no DVC output
        for out in outs:
            assert_same_tree(via_dagster / out, via_dvc / out) if (via_dvc / out).is_dir() else filecmp.cmp(
                via_dagster / out, via_dvc / out, shallow=False
            )
        assert (via_dagster / "dvc.lock").read_text() == (via_dvc / "dvc.lock").read_text()
        assert (
            "up to date" in dvc(via_dagster, "status", stage).lower()
            or not dvc(via_dagster, "status", stage).strip()
        )

    decode = result_metadata(materialize(via_dagster, "decode", "s02", instance))
    assert decode["metrics/decode.sessions"].value == 2 and decode["metrics/session.codes"].value > 0
    assert decode["rows/decode"].value == decode["metrics/session.codes"].value  # s02's rows only
    assert "s02_fit.png" in decode["figures"].value and "data:image/jpeg;base64," in decode["figures"].value
    assert "/#/experiments/" in decode["mlflow_run"].value


def result_metadata(result) -> dict:
    (event,) = result.get_asset_materialization_events()
    return event.materialization.metadata


def test_run_log_streams_the_stage_output(toy_project, instance):
    run_sensor(build_definitions(toy_project), instance)
    result = materialize(toy_project, "decode", "s01", instance)
    messages = [e.message for e in instance.all_logs(result.run_id) if e.message]
    assert any("dvc repro --single-item decode" in m for m in messages)
    assert any("decode: computed ['s01', 's02']" in m for m in messages)


def test_checks_name_the_session_and_the_reason(toy_project, instance):
    add_session(toy_project, "s03", residual_ms=9.5, bad_demos=("d1",))
    run_sensor(build_definitions(toy_project), instance)
    assert materialize(toy_project, "decode", "s03", instance).success
    result = materialize(toy_project, "dataset", "s03", instance)
    assert result.success  # checks warn, they do not undo the materialization
    checks = {e.check_name: e for e in result.get_asset_check_evaluations()}
    assert checks["schema_valid"].passed
    assert not checks["sync_quality"].passed
    assert "session s03, demo d0: QR residual p99 9.50 ms > 5.0 ms" in checks["sync_quality"].description
    assert not checks["quarantine_budget"].passed
    assert "session s03, demo d1: align: no QR code in the lead-in" in checks["quarantine_budget"].description
    good = {
        e.check_name: e.passed
        for e in materialize(toy_project, "dataset", "s01", instance).get_asset_check_evaluations()
    }
    assert good == {"schema_valid": True, "sync_quality": True, "quarantine_budget": True}


def test_sensor_adds_only_new_session_folders(toy_project, instance):
    defs = build_definitions(toy_project)
    assert run_sensor(defs, instance) == ["s01", "s02"]
    assert run_sensor(defs, instance) == []
    add_session(toy_project, "s10")
    assert run_sensor(defs, instance) == ["s10"]


def test_failed_stage_fails_the_run_with_its_output(toy_project, instance):
    (toy_project / "dvc.yaml").write_text(
        "stages:\n  broken:\n"
        "    cmd: python -c \"import sys; print('boom in stage'); sys.exit(3)\"\n"
        "    outs: [out/x]\n"
    )
    result = materialize(toy_project, "broken", None, instance)
    assert not result.success
    with pytest.raises(StageRunError, match="(?s)exited with 255 after 1 attempt.*boom in stage"):
        repro_stage(toy_project, "broken", log=lambda line: None)


def test_lock_contention_is_retried(toy_project):
    """Events, not the clock: the other process holds DVC's lock until the first attempt has failed
    on it (the run then "sleeps"), and lets go before the retry; a slow DVC start cannot change
    the outcome (it did when the lock was held for a fixed 6 s)."""
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from dvc.repo import Repo\n"
            "with Repo('.') as repo, repo.lock:\n    print('held', flush=True); sys.stdin.readline()",
        ],
        cwd=toy_project,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "held"
    lines, waits = [], []
    policy = RetryPolicy(attempts=6, first_wait_s=1.5)

    def sleep(seconds: float) -> None:  # called after a locked attempt: release the lock, wait for it
        waits.append(seconds)
        if holder.poll() is None:
            holder.stdin.write("release\n")
            holder.stdin.flush()
            holder.wait(timeout=60)

    try:
        run = repro_stage(toy_project, "decode", log=lines.append, retry=policy, sleep=sleep)
    finally:
        if holder.poll() is None:
            holder.kill()
        holder.wait(timeout=30)
    assert run.attempts == 2 and waits == [1.5]
    assert any("Unable to acquire lock" in line for line in lines)
    assert (toy_project / "out/decode/s01/codes.parquet").is_file()


def test_backoff_doubles_up_to_its_cap():
    assert RetryPolicy(attempts=6, first_wait_s=2.0, factor=2.0, max_wait_s=10.0).waits_s() == [
        2.0,
        4.0,
        8.0,
        10.0,
        10.0,
    ]
