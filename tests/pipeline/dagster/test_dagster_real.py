"""On the real dvc.yaml with small simulated sessions: a session partition materialized through
Dagster writes the bytes `dvc repro` writes, leaves the same dvc.lock, and gets its checks."""

import shutil

import dagster as dg
import pytest
from conftest import dvc
from test_dagster_materialize import assert_same_tree, materialize, run_sensor

from touchwild.pipeline.dagster_dvc import build_definitions
from touchwild.pipeline.dataset_checks import CHECKS
from touchwild.pipeline.dvc_graph import read_graph

pytestmark = pytest.mark.slow


def test_session_partition_equals_dvc_repro_on_the_real_pipeline(recorded_checkout, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    via_dagster, via_dvc = tmp_path / "dagster", tmp_path / "dvc"
    for target in (via_dagster, via_dvc):
        shutil.copytree(recorded_checkout, target, symlinks=True)
    graph = read_graph(via_dagster)
    assert {"qr_decode", "align", "dataset"} <= {s.name for s in graph.per_session_stages()}
    with dg.instance_for_test() as instance:
        sessions = run_sensor(build_definitions(via_dagster), instance)
        assert len(sessions) == 3  # two of sim_record, one of sim_record_downstream
        for name in ("qr_decode", "align", "dataset"):
            result = materialize(via_dagster, name, sessions[0], instance)
            assert result.success, name
            dvc(via_dvc, "repro", "--single-item", name)
            for out in graph.stages[name].outs:
                rel = out.relative_to(via_dagster)
                if (via_dvc / rel).is_dir():
                    assert_same_tree(via_dagster / rel, via_dvc / rel)
                else:
                    assert (via_dagster / rel).read_bytes() == (via_dvc / rel).read_bytes(), rel
            assert (via_dagster / "dvc.lock").read_text() == (via_dvc / "dvc.lock").read_text(), name
            (event,) = result.get_asset_materialization_events()
            metadata = event.materialization.metadata
            assert any(k.startswith(f"metrics/{name}.") for k in metadata), name
            # this session's own metrics come from its _done.json; the metrics files hold no per-session block
            assert any(k.startswith("metrics/session.") for k in metadata), name
            assert not any(".sessions." in k for k in metadata), name
        checks = {e.check_name: e for e in result.get_asset_check_evaluations()}
        assert set(checks) == set(CHECKS)
        assert checks["schema_valid"].passed, checks["schema_valid"].description
        assert metadata["dagster/row_count"].value > 0
