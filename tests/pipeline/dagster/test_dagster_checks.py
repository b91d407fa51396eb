"""The dataset checks and output readers on small hand-made tables (closed-form counts)."""

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from touchwild.formats.params import ParamsError, load_section
from touchwild.formats.schema import EPISODES_SCHEMA, QUARANTINE_SCHEMA, SAMPLES_SCHEMA
from touchwild.pipeline.dataset_checks import (
    CheckParams,
    SyncThresholds,
    check_quarantine_share,
    check_sync_quality,
    check_tables_schema,
    find_tables,
)
from touchwild.pipeline.dvc_graph import DvcStage
from touchwild.pipeline.sim_plan import intended_faults
from touchwild.pipeline.stage_outputs import flatten, metrics_for, row_counts, table_files

REPO_PARAMS = Path(__file__).resolve().parents[3] / "params.yaml"

LIMITS = SyncThresholds(
    min_qr_codes=10, qr_residual_p99_ms_max=5.0, qr_uncertainty_ms_max=10.0, tactile_gap_share_max=0.25
)


def sample_rows(session: str, n: int) -> list[dict]:
    return [
        {
            "session_id": session,
            "demo_id": "d0",
            "environment": "lab",
            "frame_index": i,
            "image_time_ns": i,
            "tactile_time_ns": i,
            "image_jpeg": b"",
            "tactile": [0.0] * 768,
            "pose": None,
            "gripper_width": None,
            "tactile_gap": False,
        }
        for i in range(n)
    ]


def episode(session: str, demo: str, **values) -> dict:
    row = {
        "session_id": session,
        "demo_id": demo,
        "task": "cup",
        "environment": "lab",
        "samples": 100,
        "video_frames": 100,
        "qr_codes": 40,
        "qr_residual_p99_ms": 1.0,
        "qr_uncertainty_ms": 1.0,
        "pad_drops_left": 0,
        "pad_drops_right": 0,
        "tactile_gap_samples": 0,
        "has_pose": False,
        "flags": [],
    }
    return {**row, **values}


@pytest.fixture
def dataset(tmp_path) -> Path:
    """`dataset/` with hive samples for sessions a (3 rows; task only in the path) and b (5 rows;
    task in the file too), episodes, quarantine."""
    root = tmp_path / "dataset"
    folder = root / "samples" / "task=cup%20stack"
    folder.mkdir(parents=True)
    without_task = pa.schema([f for f in SAMPLES_SCHEMA if f.name != "task"])
    pq.write_table(pa.Table.from_pylist(sample_rows("a", 3), schema=without_task), folder / "a__d0.parquet")
    rows_b = [{**row, "task": "cup stack"} for row in sample_rows("b", 5)]
    pq.write_table(pa.Table.from_pylist(rows_b, schema=SAMPLES_SCHEMA), folder / "b__d0.parquet")
    episodes = [
        episode("a", "d0"),
        episode("b", "d0", qr_codes=4, tactile_gap_samples=30),
        episode("b", "d1"),
    ]
    pq.write_table(pa.Table.from_pylist(episodes, schema=EPISODES_SCHEMA), root / "episodes.parquet")
    quarantine = [
        {"session_id": "b", "demo_id": "d2", "stage": "qr_decode", "path": "b/d2.MP4", "reason": "no QR code"}
    ]
    pq.write_table(pa.Table.from_pylist(quarantine, schema=QUARANTINE_SCHEMA), root / "quarantine.parquet")
    return root


def test_tables_are_found_by_columns_with_hive_keys(dataset):
    files = {f.path.name: f for f in table_files([dataset])}
    assert files["a__d0.parquet"].table == "samples" and files["a__d0.parquet"].partition == {
        "task": "cup stack"
    }
    assert row_counts([dataset]) == {"samples": 8, "episodes": 3, "quarantine": 1}
    assert row_counts([dataset], {"b"}) == {"samples": 5, "episodes": 2, "quarantine": 1}
    assert check_tables_schema(find_tables([dataset])).passed


def test_schema_failure_names_the_session_file_and_column(dataset):
    bad = pa.Table.from_pylist(sample_rows("c", 2)).drop(["tactile_gap"])
    pq.write_table(bad, dataset / "samples" / "task=cup%20stack" / "c__d0.parquet")
    outcome = check_tables_schema(find_tables([dataset]))
    assert not outcome.passed
    assert "session c:" in outcome.description and "c__d0.parquet" in outcome.description
    assert "missing column 'tactile_gap'" in outcome.description
    assert check_tables_schema(find_tables([dataset], {"a"}), {"a"}).passed  # a's own files are fine


def test_sync_quality_names_session_demo_and_value(dataset):
    tables = find_tables([dataset])
    outcome = check_sync_quality(tables["episodes"], LIMITS)
    assert outcome.failures == [
        "session b, demo d0: 4 QR codes < 10",
        "session b, demo d0: tactile gap share 0.300 > 0.25",
    ]
    assert check_sync_quality(tables["episodes"], LIMITS, {"a"}).passed


def test_a_planned_pad_reset_explains_a_tactile_gap_only(dataset):
    outcome = check_sync_quality(
        find_tables([dataset])["episodes"], LIMITS, faults={"b": "simulated pad reset"}
    )
    assert outcome.failures == ["session b, demo d0: 4 QR codes < 10"]
    assert outcome.expected == ["session b, demo d0: tactile gap share 0.300 > 0.25 (simulated pad reset)"]
    assert outcome.failed_sessions == {"b"} and not outcome.passed


def test_intended_faults_are_every_nth_planned_session(tmp_path):
    (tmp_path / "params.yaml").write_text(
        "sim: {tasks: [cup], environments: [lab], sessions: 8, pad_reset_every: 4}\n"
        "sim_downstream: {tasks: [cup], environments: [lab], session_prefix: simdown}\n"
    )
    reason = "simulated pad reset (params.yaml sim.pad_reset_every)"
    assert intended_faults(tmp_path / "params.yaml") == {"sim-cup-lab-03": reason, "sim-cup-lab-07": reason}


def test_quarantine_share_against_its_budget(dataset):
    tables = find_tables([dataset])
    outcome = check_quarantine_share(tables["episodes"], tables["quarantine"], share_max=0.2)
    assert outcome.stats["quarantined_share"] == pytest.approx(1 / 4)  # 1 quarantined of 4 demos
    assert not outcome.passed and "session b, demo d2: qr_decode: no QR code" in outcome.description
    assert check_quarantine_share(tables["episodes"], tables["quarantine"], share_max=0.25).passed
    assert check_quarantine_share(tables["episodes"], tables["quarantine"], 0.2, {"a"}).passed


def test_check_params_from_the_repository_and_errors(tmp_path):
    assert load_section(CheckParams, REPO_PARAMS, "checks").sync.tactile_gap_share_max == 0.25
    (tmp_path / "p.yaml").write_text("checks: {sync: {min_qr_codes: -3}}\n")
    with pytest.raises(ParamsError, match=r"p.yaml: checks.sync.min_qr_codes = -3: .*\(allowed: >= 0\)"):
        load_section(CheckParams, tmp_path / "p.yaml", "checks")


def test_flatten_nested_metrics():
    assert flatten({"a": {"b": 1, "c": {"d": 2.5}}, "e": "x"}, "m") == {
        "m.a.b": 1,
        "m.a.c.d": 2.5,
        "m.e": "x",
    }


def test_metrics_keep_only_the_run_sessions(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"demos": 3, "sessions": {"a": {"codes": 5}, "b": {"codes": 7}}}')
    stage = DvcStage("s", "cmd", tmp_path, (), (path,), (), (path,), ())
    assert metrics_for(stage, ["b"]) == {"m.demos": 3, "m.sessions.b.codes": 7}
    assert metrics_for(stage, []) == {"m.demos": 3, "m.sessions.a.codes": 5, "m.sessions.b.codes": 7}
