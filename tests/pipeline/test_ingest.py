"""`touchwild ingest` on damaged sessions: quarantine entries with reasons, and counts that add up."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pyarrow.parquet as pq
from _metrics_checks import assert_headline
from click.testing import CliRunner

from touchwild.formats.dataset import open_dataset
from touchwild.pipeline.cli import main
from touchwild.pipeline.stage_record import EXIT_COMPLETE, EXIT_FAILED, EXIT_QUARANTINED

REPORTING_STAGES = ("qr_decode", "align", "dataset", "sync_report")


def _rows(path) -> dict[str, dict]:
    return {row["episode"]: row for row in csv.DictReader(path.open())}


def test_ingest_quarantines_damaged_demos_and_accounts_for_every_row(
    tmp_path, make_sessions, damage, monkeypatch
):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    raw, out = tmp_path / "raw", tmp_path / "out"
    (good,) = (
        damage.copy(s, raw)
        for s in make_sessions(n_sessions=1, demos=3, duration_s=2.0, no_qr_demos=(1,), seed=7)
    )
    damage.truncate_video(good / "demo_02.MP4", keep_fraction=0.5)
    damage.tear_last_line(good / "tactile_left.csv")
    (broken,) = make_sessions(n_sessions=1, demos=1, duration_s=2.0, seed=8)
    broken = damage.copy(broken, raw / "field")  # a nested folder: sessions anywhere under the raw root
    broken = damage.rename(broken, "sim-broken")
    damage.delete_pad_file(broken, "right")
    (nameless,) = make_sessions(n_sessions=1, demos=2, duration_s=2.0, seed=9)
    nameless = damage.rename(damage.copy(nameless, raw / "other"), "sim-no-task")
    damage.remove_yaml_field(nameless, "task")
    damage.insert_garbage_rows(good / "tactile_right.csv", n=3)

    result = CliRunner().invoke(
        main, ["ingest", "--raw", str(raw), "--out", str(out)], catch_exceptions=False
    )
    assert result.exit_code == EXIT_QUARANTINED, result.output  # complete, with quarantine

    handle = open_dataset(out / "dataset")
    entries = {
        (q["session_id"], q["demo_id"]): (q["stage"], q["reason"]) for q in handle.quarantine.to_pylist()
    }
    assert (
        entries[(good.name, "demo_01")][0] == "qr_decode"
        and "no QR clock code" in entries[(good.name, "demo_01")][1]
    )
    assert "cannot be decoded" in entries[(good.name, "demo_02")][1]  # the cut MP4 lost its index atom
    assert (
        entries[("sim-broken", "demo_00")][0] == "align"
        and "tactile_right.csv" in entries[("sim-broken", "demo_00")][1]
    )
    for demo in ("demo_00", "demo_01"):
        stage, reason = entries[("sim-no-task", demo)]
        assert stage == "qr_decode" and "session.yaml" in reason and "task" in reason
    assert handle.episodes.column("demo_id").to_pylist() == ["demo_00"]
    (episode,) = handle.episodes.to_pylist()
    pairs = pq.read_table(out / "align" / good.name / "demo_00.pairs.parquet")
    assert episode["pair_rows"] == pairs.num_rows
    assert episode["rows_in_lead_in"] > 0 and episode["samples"] > 0
    dropped = episode["rows_in_lead_in"] + episode["rows_without_frame"] + episode["rows_without_tactile"]
    assert episode["samples"] + dropped == episode["pair_rows"]
    assert "demos: 6 = 1 in the dataset + 5 quarantined" in result.output
    assert "[qr_decode]" in result.output and "[align]" in result.output
    assert (out / "reports" / "sync" / good.name / "contact_sheet.png").is_file()
    assert (out / "reports" / "sync" / good.name / "sync.png").is_file()

    metrics = {s: assert_headline(out / "metrics" / f"{s}.json", s) for s in REPORTING_STAGES}
    assert (metrics["qr_decode"]["sessions"], metrics["dataset"]["quarantined"]) == (3, 5)
    qr = _rows(out / "metrics" / "qr_decode_demos.csv")  # the detail is per demo, quarantined ones too
    assert qr[f"{good.name}/demo_00"]["status"] == "ok" and int(qr[f"{good.name}/demo_00"]["codes_read"]) > 0
    assert "no QR clock code" in qr[f"{good.name}/demo_01"]["reason"]
    align = _rows(out / "metrics" / "align_demos.csv")
    assert (
        list(align) == [f"{good.name}/demo_00"]
        and int(align[f"{good.name}/demo_00"]["pairs"]) == pairs.num_rows
    )

    again = CliRunner().invoke(
        main, ["ingest", "--raw", str(raw), "--out", str(out), "--no-figures"], catch_exceptions=False
    )
    assert "0 sessions computed, 3 cached" in again.output


def test_ingest_runs_from_a_folder_that_is_no_dvc_project(tmp_path, make_sessions, damage, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    monkeypatch.chdir(tmp_path)  # no dvc.yaml, .dvc/, .git or params.yaml here or above: the defaults
    (session,) = make_sessions(n_sessions=1, demos=2, duration_s=2.0, seed=7)
    damage.copy(session, tmp_path / "sessions")
    result = CliRunner().invoke(main, ["ingest", "--raw", "sessions", "--out", "out", "--no-figures"])
    assert result.exit_code == EXIT_COMPLETE, result.output
    assert open_dataset(tmp_path / "out" / "dataset").keys == [
        f"{session.name}/demo_00",
        f"{session.name}/demo_01",
    ]
    assert {p.name for p in tmp_path.iterdir()} == {"sessions", "out"}


def test_a_first_ingest_that_fails_speaks_of_no_stale_dataset(tmp_path, make_sessions, damage, monkeypatch):
    import touchwild.pipeline.stages.dataset as dataset_stage

    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    (session,) = make_sessions(n_sessions=1, demos=2, duration_s=2.0, seed=7)
    damage.copy(session, tmp_path / "raw")

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(dataset_stage, "assemble", broken)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main, ["ingest", "--raw", str(tmp_path / "raw"), "--out", str(out), "--no-figures"]
    )
    assert result.exit_code == EXIT_FAILED
    assert f"no dataset was written to {out / 'dataset'}" in result.output and "stale" not in result.output


def test_a_wheel_carries_the_checkouts_dvc_yaml(tmp_path):
    """`touchwild ingest` reads the stage commands from the package; a built wheel holds dvc.yaml."""
    repo = Path(__file__).resolve().parents[2]
    source = tmp_path / "src"
    for floor in ("formats", "capture", "sim", "models", "pipeline"):
        shutil.copytree(repo / floor, source / floor, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("setup.py", "pyproject.toml", "README.md", "dvc.yaml"):
        shutil.copy(repo / name, source / name)
    pip = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index"]
    subprocess.run([*pip, "-w", str(tmp_path / "dist"), str(source)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("touchwild-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        assert archive.read("touchwild/pipeline/dvc.yaml") == (repo / "dvc.yaml").read_bytes()
    assert not (repo / "pipeline" / "dvc.yaml").exists()  # the editable install reads the root's in place
