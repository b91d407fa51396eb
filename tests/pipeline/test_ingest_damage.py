"""`touchwild ingest` on inputs that used to escape, abort or lose data silently: every damaged input
ends in a quarantine entry naming the file and the problem, the rest is as in a clean run, nothing
is written outside --out, and the exit status says which of complete / quarantined / failed it was."""

from __future__ import annotations

import contextlib
import re
import shutil
import uuid
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from click.testing import CliRunner

from touchwild.formats.dataset import STALE_FILE, StaleDatasetError, open_dataset
from touchwild.pipeline.cli import main
from touchwild.pipeline.stage_record import EXIT_COMPLETE, EXIT_FAILED, EXIT_QUARANTINED


def _ingest(raw: Path, out: Path, *extra: str):
    return CliRunner().invoke(main, ["ingest", "--raw", str(raw), "--out", str(out), "--no-figures", *extra])


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


def _samples(out: Path, session: str, demo: str):
    handle = open_dataset(out / "dataset")
    (path,) = handle.files([f"{session}/{demo}"])
    return pq.read_table(path).sort_by("frame_index").drop(["image_jpeg"])


@pytest.fixture(scope="module")
def clean_run(make_sessions, tmp_path_factory):
    """One clean session, ingested: what the damaged run's good demo must equal."""
    root = tmp_path_factory.mktemp("clean")
    (session,) = make_sessions(n_sessions=1, demos=2, duration_s=2.0, seed=7)
    raw = root / "raw"
    shutil.copytree(session, raw / session.name)
    result = _ingest(raw, root / "out")
    return session, raw, root / "out", result


def test_clean_run_exits_0_and_carries_its_input_fingerprint(clean_run):
    _, _, out, result = clean_run
    assert result.exit_code == EXIT_COMPLETE, result.output
    handle = open_dataset(out / "dataset")
    assert len(handle.input_fingerprint) == 64
    assert handle.input_fingerprint in (out / "dataset" / "README.md").read_text()
    assert f"input fingerprint: {handle.input_fingerprint}" in result.output
    assert "quarantine entries: 0" in result.output and "skipped (not read): 0" in result.output


def test_damaged_root_quarantines_each_problem_and_keeps_the_rest(clean_run, make_sessions, damage, tmp_path):
    session, _, clean_out, _ = clean_run
    raw, out = tmp_path / "raw", tmp_path / "a" / "b" / "c" / "d" / "out"
    good = damage.copy(session, raw / "main")
    (good / "demo_00.MP4").rename(good / "demo_00.MOV")  # another camera's extension: accepted
    shutil.copy(good / "demo_01.MP4", good / "demo_01.mp4")  # one demo id, two files: both out
    (good / "notes.txt").write_text("left pad felt loose\n")  # no demo, no session file: reported
    (other,) = make_sessions(n_sessions=1, demos=1, duration_s=2.0, seed=8)
    twins = [damage.copy(other, raw / where).rename(raw / where / "twin") for where in ("lab", "field")]
    escape = f"touchwild-escape-{uuid.uuid4().hex}"
    evil = damage.copy(other, raw / "evil").rename(raw / "evil" / "evil")
    meta = yaml.safe_load((evil / "session.yaml").read_text())
    meta["sensors"]["left"] = f"../../../../tmp/{escape}"
    (evil / "session.yaml").write_text(yaml.safe_dump(meta))
    (raw / "loose").mkdir()
    shutil.copy(good / "demo_01.MP4", raw / "loose" / "demo_09.MP4")  # a recording without session.yaml
    before = _files(tmp_path)

    result = _ingest(raw, out)

    assert result.exit_code == EXIT_QUARANTINED, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    assert {p for p in _files(tmp_path) - before if out not in p.parents} == set()  # nothing outside --out
    assert not list(Path("/tmp").glob(f"{escape}*"))
    handle = open_dataset(out / "dataset")
    assert handle.keys == [f"{good.name}/demo_00"]
    rows = handle.quarantine.to_pylist()
    by = {}
    for q in rows:
        by.setdefault((q["session_id"], q["demo_id"], q["kind"]), []).append(q)
    (a, b) = by[(good.name, "demo_01", "demo")]
    assert {Path(a["path"]).name, Path(b["path"]).name} == {"demo_01.MP4", "demo_01.mp4"}
    assert "demo_01.MP4" in a["reason"] and "demo_01.mp4" in a["reason"]
    twin_rows = by[("twin", "", "session")]
    assert {r["path"] for r in twin_rows} == {str(t) for t in twins}
    assert all(str(twins[0]) in r["reason"] and str(twins[1]) in r["reason"] for r in twin_rows)
    evil_rows = [q for q in rows if q["session_id"] == "evil"]
    assert evil_rows and all(
        "sensors.left" in q["reason"] and "not a valid id" in q["reason"] for q in evil_rows
    )
    skipped = {Path(q["path"]).name: q["reason"] for q in rows if q["kind"] == "skipped"}
    assert set(skipped) == {"notes.txt", "loose"} and "session.yaml" in skipped["loose"]
    card = (out / "dataset" / "README.md").read_text()
    assert "notes.txt" in card and "loose" in card and "twin" in card
    assert "skipped (not read): 2" in result.output and "notes.txt" in result.output
    s = handle.episodes.to_pylist()[0]
    assert s["samples"] > 0
    # the demo that survived is exactly what a clean run makes of it
    got, want = _samples(out, good.name, "demo_00"), _samples(clean_out, good.name, "demo_00")
    assert got.num_rows == want.num_rows
    for name in ("frame_index", "image_time_ns", "tactile_time_ns", "tactile", "pose"):
        assert got.column(name).equals(want.column(name)), name


def test_strict_stage_exits_3_on_quarantine_and_0_without(clean_run, make_sessions, damage, tmp_path):
    session, _, _, _ = clean_run
    raw = tmp_path / "raw"
    good = damage.copy(session, raw)
    args = ["stage", "qr-decode", "--raw", str(raw), "--out", str(tmp_path / "qr")]
    assert CliRunner().invoke(main, [*args, "--strict"]).exit_code == EXIT_COMPLETE
    (good / "notes.txt").write_text("x")
    assert CliRunner().invoke(main, args).exit_code == EXIT_COMPLETE  # dvc repro goes on
    assert CliRunner().invoke(main, [*args, "--strict"]).exit_code == EXIT_QUARANTINED


def test_a_run_that_fails_leaves_the_old_dataset_marked_stale(clean_run, tmp_path, monkeypatch):
    _, raw, clean_out, _ = clean_run
    out = tmp_path / "out"
    shutil.copytree(clean_out, out)
    fingerprint = open_dataset(out / "dataset").input_fingerprint
    import touchwild.pipeline.stages.dataset as dataset_stage

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(dataset_stage, "assemble", broken)
    result = _ingest(raw, out)
    assert result.exit_code == EXIT_FAILED and "ingest failed: RuntimeError: disk full" in result.output
    assert "Traceback" not in result.output
    assert (out / "dataset" / STALE_FILE).is_file()
    assert (out / "dataset" / "README.md").read_text().startswith("> **STALE**")
    with pytest.raises(StaleDatasetError, match="has not finished"):
        open_dataset(out / "dataset")
    assert open_dataset(out / "dataset", allow_stale=True).input_fingerprint == fingerprint
    monkeypatch.undo()
    again = _ingest(raw, out)
    assert again.exit_code == EXIT_COMPLETE, again.output
    assert not (out / "dataset" / STALE_FILE).exists()
    assert open_dataset(out / "dataset").input_fingerprint == fingerprint  # same inputs, same print
    assert np.all([not p.name.startswith(".") for p in out.rglob("*")])  # no temp left anywhere


def _children(pid: int) -> set[int]:
    found = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):  # a thread that just ended
            found |= {int(c) for c in (task / "children").read_text().split()}
    return found


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def test_a_killed_ingest_leaves_no_worker_no_temp_and_nothing_that_looks_current(clean_run, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    _, clean_raw, clean_out, _ = clean_run
    raw, out = tmp_path / "raw", tmp_path / "out"
    shutil.copytree(clean_raw, raw)
    shutil.copytree(clean_out, out)
    (session,) = raw.iterdir()
    meta = yaml.safe_load((session / "session.yaml").read_text())
    (session / "session.yaml").write_text(yaml.safe_dump(meta | {"notes": "re-run me"}))  # all stages redo it
    env = {**os.environ, "TOUCHWILD_MLFLOW": "0"}
    cmd = [sys.executable, "-m", "touchwild.pipeline.cli", "ingest", "--raw", str(raw), "--out", str(out)]
    ingest = subprocess.Popen(
        [*cmd, "--no-figures"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while not workers:  # the first stage's worker pool is up
            assert ingest.poll() is None and time.monotonic() < deadline, (
                "ingest ended before its workers began"
            )
            workers = _children(ingest.pid)
            time.sleep(0.02)
        ingest.send_signal(signal.SIGKILL)
        ingest.wait()
        deadline = time.monotonic() + 20
        while alive := [w for w in workers if _running(w)]:
            assert time.monotonic() < deadline, f"workers {alive} outlived the killed ingest"
            time.sleep(0.05)
    finally:
        ingest.kill()
        for pid in workers:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
    with pytest.raises(StaleDatasetError):
        open_dataset(out / "dataset")
    assert _ingest(raw, out).exit_code == EXIT_COMPLETE
    assert (
        open_dataset(out / "dataset").input_fingerprint
        != open_dataset(clean_out / "dataset").input_fingerprint
    )
    assert [p for p in out.rglob(".*")] == []  # no temp file or folder left by the kill


def _set_yaml(session: Path, **fields) -> None:
    path = session / "session.yaml"
    path.write_text(yaml.safe_dump(yaml.safe_load(path.read_text()) | fields, sort_keys=False))


@pytest.fixture(scope="module")
def sweep(clean_run, damage, tmp_path_factory):
    """What the damaged-input sweep found getting through, in one raw root, ingested from a folder
    that is no DVC project: (out, result, quarantine entries by session)."""
    session, _, _, _ = clean_run
    root = tmp_path_factory.mktemp("sweep")
    raw, elsewhere = root / "raw", root / "elsewhere"

    def another(name: str, under: Path) -> Path:
        return damage.rename(damage.copy(session, under / "tmp"), name)

    exported = another("exported", raw)  # pad logs saved by a spreadsheet: BOM and CRLF
    for side in ("left", "right"):
        csv = exported / f"tactile_{side}.csv"
        csv.write_bytes(b"\xef\xbb\xbf" + csv.read_bytes().replace(b"\n", b"\r\n"))
    linked = another("linked", elsewhere)  # on another disk, linked into the raw root
    (raw / "field").mkdir()
    (raw / "field" / "linked").symlink_to(linked)
    damage.keep_every(linked / "demo_01.MP4", 2)  # 29.97 fps of frames in a 59.94 fps container
    twice = another("twice", raw)
    shutil.copytree(twice, raw / "backup" / "twice_copy")  # the same session under another name
    _set_yaml(another("one-pad-id", raw), sensors={"left": "pad-L0", "right": "pad-L0"})
    _set_yaml(another("no-task", raw), task="")
    doubled = another("doubled-key", raw)
    with (doubled / "session.yaml").open("a") as handle:
        handle.write("task: pour\n")
    with contextlib.chdir(root):  # no dvc.yaml, no .dvc/, no .git above it
        result = _ingest(Path("raw"), Path("out"))
    rows = open_dataset(root / "out" / "dataset").quarantine.to_pylist()
    by = {}
    for q in rows:
        by.setdefault(q["session_id"], []).append(q)
    return root / "out", result, by


def test_the_sweep_runs_outside_any_dvc_project_and_reads_the_good_demos(sweep):
    out, result, _ = sweep
    assert result.exit_code == EXIT_QUARANTINED, result.output
    assert "Traceback" not in result.output and "dvc init" not in result.output
    keys = open_dataset(out / "dataset").keys
    assert keys == ["exported/demo_00", "exported/demo_01", "linked/demo_00"]
    got, want = _samples(out, "exported", "demo_00"), _samples(out, "linked", "demo_00")  # same recording
    for name in ("frame_index", "image_time_ns", "tactile_time_ns", "tactile"):  # BOM + CRLF read as written
        assert got.column(name).equals(want.column(name)), name


def test_a_video_with_a_wrong_container_frame_rate_is_quarantined(sweep):
    _, _, by = sweep
    (entry,) = [q for q in by["linked"] if q["demo_id"] == "demo_01"]
    assert entry["stage"] == "qr_decode" and entry["kind"] == "demo"
    assert "59.940 fps" in entry["reason"] and re.search(
        r"recorded at about (29\.9|30\.0)\d fps", entry["reason"]
    )


def test_a_session_reached_through_a_symbolic_link_is_read(sweep):
    out, result, by = sweep
    assert "linked/demo_00" in open_dataset(out / "dataset").keys
    assert [q["demo_id"] for q in by["linked"]] == ["demo_01"]  # only the retimed video
    assert "skipped (not read): 0" in result.output


def test_two_folders_of_one_session_id_are_both_rejected(sweep):
    out, _, by = sweep
    for folder in ("twice", "twice_copy"):
        (entry,) = by[folder]
        assert entry["kind"] == "session" and "session_id 'twice'" in entry["reason"]
        assert all(f"raw/{f}" in entry["reason"] for f in ("tmp/twice ", "backup/twice_copy)"))
    assert not [k for k in open_dataset(out / "dataset").keys if k.startswith("twice")]


@pytest.mark.parametrize(
    "session, words",
    [
        ("one-pad-id", ["sensors", "both 'pad-L0'"]),
        ("no-task", ["task: ", "is empty"]),
        ("doubled-key", ["key 'task' is given twice"]),
    ],
)
def test_a_session_yaml_the_sweep_broke_quarantines_its_demos_naming_the_key(sweep, session, words):
    out, _, by = sweep
    demos = [q for q in by[session] if q["kind"] == "demo"]
    assert sorted(q["demo_id"] for q in demos) == ["demo_00", "demo_01"]
    assert {q["stage"] for q in demos} == {"qr_decode"}
    for q in by[session]:  # the dataset stage's entry for the session too
        assert all(w in q["reason"] for w in words), q["reason"]
    assert [p.name for p in (out / "dataset" / "samples").iterdir()] == ["task=cube_pick"]


@contextlib.contextmanager
def _read_only(folder: Path):
    """`folder` read-only for this process: by its mode, and for root by the immutable flag (or skip)."""
    import os
    import subprocess

    folder.chmod(0o555)
    chattr = shutil.which("chattr") if os.access(folder, os.W_OK) else None
    flagged = chattr is not None and subprocess.run([chattr, "+i", str(folder)]).returncode == 0
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("this user writes to read-only folders and cannot set the immutable flag")
        yield
    finally:
        if flagged:
            subprocess.run([chattr, "-i", str(folder)], check=True)
        folder.chmod(0o755)


def test_a_dataset_that_cannot_be_marked_stale_is_not_run_over(clean_run, tmp_path):
    _, raw, clean_out, _ = clean_run
    out = tmp_path / "out"
    shutil.copytree(clean_out, out)
    fingerprint = open_dataset(out / "dataset").input_fingerprint
    with _read_only(out / "dataset"):
        result = _ingest(raw, out)
    assert result.exit_code == EXIT_FAILED, result.output
    assert "could not be marked stale" in result.output and "is marked stale" not in result.output
    assert "== touchwild stage" not in result.output  # refused before any stage ran
    assert open_dataset(out / "dataset").input_fingerprint == fingerprint  # untouched, still current
