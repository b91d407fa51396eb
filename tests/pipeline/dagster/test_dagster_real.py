"""On the real dvc.yaml with small simulated sessions: a session partition materialized through
Dagster writes the bytes `dvc repro` writes, leaves the same dvc.lock, and gets its checks."""

import shutil
import subprocess
from pathlib import Path

import dagster as dg
import pytest
import yaml

from test_dagster_materialize import assert_same_tree, dvc, materialize, run_sensor
from touchwild.pipeline.dagster_dvc import CHECKS, build_definitions
from touchwild.pipeline.dvc_graph import read_graph

REPO = Path(__file__).resolve().parents[3]
MINI = {"tasks": ["cube_pick"], "environments": ["lab", "kitchen"], "sessions_per_combination": 1,
        "demos_per_session": 1, "demo_duration_s": 3.0}

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (REPO / "dvc.yaml").is_file(), reason="the repository has no dvc.yaml yet")]


def copy_checkout(target: Path) -> Path:
    """The repository's tracked and unignored files (no data, no outputs) as a fresh git + DVC repo."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, check=True,
                            capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        source = REPO / rel
        if source.is_file():
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / rel)
    subprocess.run(["git", "init", "-q"], cwd=target, check=True)
    params = yaml.safe_load((target / "params.yaml").read_text())
    params["sim"].update({k: v for k, v in MINI.items() if k in params["sim"]})
    (target / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return target


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A checkout whose sim_record stage has run (the mini sessions exist)."""
    root = copy_checkout(tmp_path_factory.mktemp("real") / "recorded")
    dvc(root, "repro", "--single-item", "sim_record", TOUCHWILD_MLFLOW="0")
    return root


def test_session_partition_equals_dvc_repro_on_the_real_pipeline(recorded, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    via_dagster, via_dvc = tmp_path / "dagster", tmp_path / "dvc"
    for target in (via_dagster, via_dvc):
        shutil.copytree(recorded, target, symlinks=True)
    graph = read_graph(via_dagster)
    per_session = [s.name for s in graph.per_session_stages()]
    assert {"qr_decode", "align", "dataset"} <= set(per_session)
    with dg.instance_for_test() as instance:
        sessions = run_sensor(build_definitions(via_dagster), instance)
        assert len(sessions) == 2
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
            assert any(k.startswith("metrics/") for k in event.materialization.metadata), name
        checks = {e.check_name: e for e in result.get_asset_check_evaluations()}
        assert set(checks) == set(CHECKS)
        assert checks["schema_valid"].passed, checks["schema_valid"].description
        assert event.materialization.metadata["dagster/row_count"].value > 0
