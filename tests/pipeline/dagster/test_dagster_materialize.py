"""Materializing through Dagster runs the DVC stage: same bytes and dvc.lock as `dvc repro`,
metadata from the stage's files, checks that name the session, a sensor that finds sessions."""

import filecmp
import shutil
import subprocess
import sys
from pathlib import Path

import dagster as dg
import pytest
import yaml
from conftest import PARAMS, add_session, copy_checkout, dvc, make_toy_project

from touchwild.pipeline.dagster_dvc import SESSIONS, build_definitions
from touchwild.pipeline.dvc_run import RetryPolicy, StageRunError, repro_stage

RANGE_TAGS = ("dagster/asset_partition_range_start", "dagster/asset_partition_range_end")


def run_sensor(defs: dg.Definitions, instance: dg.DagsterInstance) -> list[str]:
    """Evaluate the sessions sensor once, apply its partition requests, return the keys it added."""
    sensor = defs.get_sensor_def("new_sessions")
    result = sensor.evaluate_tick(dg.build_sensor_context(instance=instance, definitions=defs))
    added = []
    for request in result.dynamic_partitions_requests:
        if isinstance(request, dg.AddDynamicPartitionsRequest):
            instance.add_dynamic_partitions(SESSIONS.name, request.partition_keys)
            added += request.partition_keys
        else:
            for key in request.partition_keys:
                instance.delete_dynamic_partition(SESSIONS.name, key)
    return added


def materialize(root: Path, stage: str, session: str | None, instance: dg.DagsterInstance, last=None):
    """One run of `stage`: of partition `session`, or of `session` to `last` in one run."""
    defs = build_definitions(root)
    return dg.materialize(
        list(defs.assets),
        selection=[dg.AssetKey(stage)],
        partition_key=None if last else session,
        tags=dict(zip(RANGE_TAGS, (session, last))) if last else None,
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
    assert "/#/experiments/" in decode["mlflow_run"].value  # the run page, in the runs view (not GenAI)
    assert decode["mlflow_run"].value.endswith("?workflowType=machine_learning")


def result_metadata(result) -> dict:
    (event,) = result.get_asset_materialization_events()
    return event.materialization.metadata


def test_run_log_streams_the_stage_output(toy_project, instance):
    run_sensor(build_definitions(toy_project), instance)
    result = materialize(toy_project, "decode", "s01", instance)
    messages = [e.message for e in instance.all_logs(result.run_id) if e.message]
    assert any("dvc repro --single-item decode" in m for m in messages)
    assert any("decode: computed ['s01', 's02']" in m for m in messages)
    assert any("Updating lock file 'dvc.lock'" in m for m in messages)
    assert not any("git add" in m or "dvc push" in m or "autostage" in m for m in messages)  # DVC's hints


def test_each_partition_of_a_run_shows_its_own_numbers(toy_project, instance):
    add_session(toy_project, "s03-long-name")  # a longer session.yaml: more decoded rows
    run_sensor(build_definitions(toy_project), instance)
    result = materialize(toy_project, "decode", "s01", instance, last="s03-long-name")
    assert result.success
    events = {e.partition: e.materialization.metadata for e in result.get_asset_materialization_events()}
    assert sorted(events) == ["s01", "s02", "s03-long-name"]
    for sid, metadata in events.items():
        rows = len((toy_project / "raw" / sid / "session.yaml").read_bytes())
        assert metadata["rows/decode"].value == metadata["dagster/row_count"].value == rows, sid
        assert metadata["metrics/session.codes"].value == rows, sid
        assert f"{sid}_fit.png" in metadata["figures"].value, sid
    assert events["s01"]["rows/decode"] != events["s03-long-name"]["rows/decode"]


def dataset_checks(root: Path, session: str, instance) -> dict:
    assert materialize(root, "decode", session, instance).success
    result = materialize(root, "dataset", session, instance)
    assert result.success  # checks report, they do not undo the materialization
    return {e.check_name: e for e in result.get_asset_check_evaluations()}


def set_params(root: Path, **sections) -> None:
    params = yaml.safe_load((root / "params.yaml").read_text())
    (root / "params.yaml").write_text(yaml.safe_dump({**params, **sections}))


def test_checks_name_the_session_and_the_reason(toy_project, instance):
    set_params(toy_project, checks={**PARAMS["checks"], "quarantine_share_max": 0.1})  # 1 of 6 demos: over
    add_session(toy_project, "s03", residual_ms=9.5, bad_demos=("d1",))
    run_sensor(build_definitions(toy_project), instance)
    checks = dataset_checks(toy_project, "s03", instance)
    assert checks["schema_valid"].passed
    assert not checks["sync_quality"].passed
    assert checks["sync_quality"].severity == dg.AssetCheckSeverity.ERROR  # nothing explains it
    assert "session s03, demo d0: QR residual p99 9.50 ms > 5.0 ms" in checks["sync_quality"].description
    assert not checks["quarantine_budget"].passed
    assert "session s03, demo d1: align: no QR code in the lead-in" in checks["quarantine_budget"].description


def test_checks_cover_the_whole_dataset_whichever_partition_ran(toy_project, instance):
    add_session(toy_project, "s03", residual_ms=9.5)
    run_sensor(build_definitions(toy_project), instance)
    dataset_checks(toy_project, "s03", instance)
    add_session(toy_project, "s04")
    run_sensor(build_definitions(toy_project), instance)
    checks = dataset_checks(toy_project, "s04", instance)  # a good new session: s03 still fails
    assert not checks["sync_quality"].passed and "session s03, demo d0" in checks["sync_quality"].description
    assert checks["sync_quality"].metadata["failed_sessions"].value == "s03"
    assert checks["schema_valid"].passed and checks["quarantine_budget"].passed


def test_an_intended_simulated_fault_is_a_warning_with_its_reason(toy_project, instance):
    set_params(
        toy_project, sim={"tasks": ["cup"], "environments": ["lab"], "pad_reset_every": 1}
    )  # 1 session
    add_session(toy_project, "sim-cup-lab-00", gap_samples=2)
    run_sensor(build_definitions(toy_project), instance)
    check = dataset_checks(toy_project, "sim-cup-lab-00", instance)["sync_quality"]
    assert not check.passed and check.severity == dg.AssetCheckSeverity.WARN
    assert check.description == (
        "expected: session sim-cup-lab-00, demo d0: tactile gap share 0.667 > 0.05 "
        "(simulated pad reset (params.yaml sim.pad_reset_every)); expected: session sim-cup-lab-00, "
        "demo d1: tactile gap share 0.667 > 0.05 (simulated pad reset (params.yaml sim.pad_reset_every))"
    )
    add_session(toy_project, "s05", gap_samples=2)  # the same gap where no fault was planned
    run_sensor(build_definitions(toy_project), instance)
    check = dataset_checks(toy_project, "s05", instance)["sync_quality"]
    assert check.severity == dg.AssetCheckSeverity.ERROR
    assert check.description.startswith("session s05, demo d0: tactile gap share 0.667 > 0.05;")


def test_sensor_follows_the_session_folders(toy_project, instance):
    defs = build_definitions(toy_project)
    assert run_sensor(defs, instance) == ["s01", "s02"]
    assert run_sensor(defs, instance) == []
    add_session(toy_project, "s10")
    assert run_sensor(defs, instance) == ["s10"]
    shutil.rmtree(toy_project / "raw" / "s02")
    assert run_sensor(defs, instance) == []
    assert instance.get_dynamic_partitions(SESSIONS.name) == ["s01", "s10"]


def test_a_fresh_clone_has_the_planned_simulated_sessions_as_partitions(tmp_path, instance):
    """Before sim_record ran (no data/), "Materialize all" has a partition for every session the
    simulation stages will record (conftest's MINI_SIM and the tiny downstream plan)."""
    root = copy_checkout(tmp_path / "clone")
    assert not (root / "data").exists()
    assert sorted(run_sensor(build_definitions(root), instance)) == [
        "sim-cube_pick-kitchen-00",
        "sim-cube_pick-lab-00",
        "simdown-test_tube_collection-lab-00",
    ]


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
