"""run_sessions: fingerprint cache, split (per-demo) work, failures reported, no half-written folders."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from touchwild.pipeline.session_cache import (
    DONE_FILE,
    StageReport,
    demo_rows,
    run_sessions,
    session_totals,
    source_fingerprint,
)


@dataclass(frozen=True)
class CountingWork:
    """Per-unit work: each unit writes a file; `bad_unit` raises, `bad_session` fails in planning."""

    bad_unit: str = ""
    bad_session: str = ""

    def units(self, session_dir: Path, tmp: Path) -> list[str]:
        if session_dir.name == self.bad_session:
            raise ValueError(f"{session_dir}: cannot plan")
        return sorted(p.stem for p in session_dir.glob("*.txt"))

    def unit(self, session_dir: Path, tmp: Path, unit: str) -> dict:
        if unit == self.bad_unit:
            raise RuntimeError("unit broke")
        text = (session_dir / f"{unit}.txt").read_text()
        (tmp / f"{unit}.out").write_text(text.upper())
        return {"chars": len(text)}

    def finish(self, session_dir: Path, tmp: Path, results: dict, errors: dict) -> dict:
        return {"chars": sum(r["chars"] for r in results.values()), "errors": errors}


def _sessions(root: Path, spec: dict[str, dict[str, str]]) -> dict:
    jobs = {}
    for sid, files in spec.items():
        folder = root / sid
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            (folder / f"{name}.txt").write_text(text)
        jobs[sid] = (folder, sorted(folder.glob("*.txt")))
    return jobs


def test_split_work_runs_every_unit_and_caches_by_fingerprint(tmp_path):
    jobs = _sessions(tmp_path / "raw", {"a": {"d0": "xy", "d1": "zzz"}, "b": {"d0": "q"}})
    out = tmp_path / "out"
    report = run_sessions("t", jobs, out, {"p": 1}, CountingWork(), workers=2)
    assert sorted(report.computed) == ["a", "b"] and report.metrics["a"]["chars"] == 5
    assert (out / "a" / "d1.out").read_text() == "ZZZ"
    again = run_sessions("t", jobs, out, {"p": 1}, CountingWork(), workers=2)
    assert again.computed == [] and sorted(again.cached) == ["a", "b"] and again.metrics == report.metrics
    (tmp_path / "raw" / "b" / "d0.txt").write_text("changed")
    third = run_sessions("t", jobs, out, {"p": 1}, CountingWork(), workers=2)
    assert third.computed == ["b"] and third.cached == ["a"]
    assert (
        run_sessions("t", jobs, out, {"p": 2}, CountingWork(), workers=2).computed.__len__() == 2
    )  # params count


def test_unit_errors_reach_finish_and_planning_errors_fail_the_session_without_a_folder(tmp_path):
    jobs = _sessions(tmp_path / "raw", {"a": {"d0": "xy", "d1": "zzz"}, "b": {"d0": "q"}})
    out = tmp_path / "out"
    report = run_sessions("t", jobs, out, {}, CountingWork(bad_unit="d1", bad_session="b"), workers=2)
    assert report.computed == ["a"] and "cannot plan" in report.failed["b"]
    assert report.metrics["a"] == {"chars": 2, "errors": {"d1": "RuntimeError: unit broke"}}
    assert not (out / "b").exists()  # nothing that looks finished
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # temp folders removed
    assert json.loads((out / "a" / DONE_FILE).read_text())["metrics"]["chars"] == 2


def test_a_progress_bar_only_where_there_are_demos_to_do(tmp_path, capsys):
    empty = _sessions(tmp_path / "raw", {"a": {}, "b": {}})  # sessions without a demo: nothing to show
    run_sessions("t", empty, tmp_path / "out", {}, CountingWork(), workers=1)
    assert capsys.readouterr().err == ""
    jobs = _sessions(tmp_path / "raw2", {"a": {"d0": "x", "d1": "y"}, "b": {}})
    run_sessions("t", jobs, tmp_path / "out2", {}, CountingWork(), workers=1)
    shown = capsys.readouterr().err
    assert "2/2" in shown and "demo/s" in shown and "0unit" not in shown, shown


def test_totals_and_demo_rows_of_a_report():
    report = StageReport(
        metrics={"b": {"demos": 1, "per_demo": {"d0": {"ms": 2.0}}}, "a": {"demos": 2, "per_demo": {}}},
        failed={"c": "ValueError: broken"},
        fingerprints=dict.fromkeys("abc", ""),
    )
    assert session_totals(report, ("demos",)) == {"sessions": 3, "demos": 3, "sessions_failed": 1}
    assert demo_rows(report) == [
        {"episode": "b/d0", "ms": 2.0},
        {"episode": "c/", "error": "ValueError: broken"},
    ]


def test_removed_sessions_lose_their_folders(tmp_path):
    jobs = _sessions(tmp_path / "raw", {"a": {"d0": "x"}, "b": {"d0": "y"}})
    out = tmp_path / "out"
    run_sessions("t", jobs, out, {}, CountingWork(), workers=1)
    report = run_sessions("t", {"a": jobs["a"]}, out, {}, CountingWork(), workers=1)
    assert report.removed == ["b"] and not (out / "b").exists()


def test_source_fingerprint_covers_a_package():
    assert source_fingerprint("touchwild.pipeline.dataset") != source_fingerprint(
        "touchwild.pipeline.dataset.card"
    )
    assert source_fingerprint("touchwild.pipeline.dataset") == source_fingerprint(
        "touchwild.pipeline.dataset"
    )


def test_changed_stage_code_recomputes_cached_sessions(make_sessions, tmp_path, monkeypatch):
    import dataclasses

    from touchwild.pipeline.stages import qr_decode
    from touchwild.pipeline.stages.qr_decode import QrDecodeParams

    (session,) = make_sessions(n_sessions=1, demos=1, duration_s=2.0, seed=4)
    params = QrDecodeParams(workers=1)
    assert qr_decode.run_qr_decode(session.parent, tmp_path, params).computed == [session.name]
    assert qr_decode.run_qr_decode(session.parent, tmp_path, params).cached == [session.name]
    other_code = (*qr_decode.STAGE.code, "touchwild.pipeline.stages.align")  # other source
    monkeypatch.setattr(qr_decode, "STAGE", dataclasses.replace(qr_decode.STAGE, code=other_code))
    assert qr_decode.run_qr_decode(session.parent, tmp_path, params).computed == [session.name]


def test_editing_a_stage_modules_source_recomputes_its_sessions(tmp_path, monkeypatch):
    """The code fingerprint follows the bytes of the source, not the names of its files: the
    same module, edited in place (same file name, same length), recomputes every session."""
    package = tmp_path / "pkg" / "twtmp_stage"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    module = package / "work.py"
    module.write_text("SCALE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path / "pkg"))
    jobs = _sessions(tmp_path / "raw", {"a": {"d0": "xy"}, "b": {"d0": "z"}})
    out = tmp_path / "out"

    def run():
        key = {"p": 1, "code": source_fingerprint("twtmp_stage.work", "twtmp_stage")}
        return run_sessions("t", jobs, out, key, CountingWork(), workers=1)

    assert sorted(run().computed) == ["a", "b"]
    assert sorted(run().cached) == ["a", "b"]
    module.write_text("SCALE = 2\n")  # one byte changed; names and sizes as before
    assert sorted(run().computed) == ["a", "b"]
    assert sorted(run().cached) == ["a", "b"]


def test_a_copied_output_folder_elsewhere_is_still_cached(tmp_path):
    """Fingerprints hold names and bytes only: moving the raw root and outputs keeps the cache."""
    import shutil

    jobs = _sessions(tmp_path / "one" / "raw", {"a": {"d0": "xy"}})
    run_sessions("t", jobs, tmp_path / "one" / "out", {"p": 1}, CountingWork(), workers=1)
    shutil.copytree(tmp_path / "one", tmp_path / "two")
    moved = {"a": (tmp_path / "two" / "raw" / "a", sorted((tmp_path / "two" / "raw" / "a").glob("*.txt")))}
    assert run_sessions("t", moved, tmp_path / "two" / "out", {"p": 1}, CountingWork(), workers=1).cached == [
        "a"
    ]


def test_temp_folders_of_a_killed_run_are_removed_on_the_next(tmp_path):
    jobs = _sessions(tmp_path / "raw", {"a": {"d0": "xy"}})
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".a.999999999.abcd_123.tmp"  # a writer that no longer exists
    (dead / "sub").mkdir(parents=True)
    old_style = out / ".b.x1y2z3w4.tmp"  # an older temp name, without the writer's id
    old_style.mkdir()
    live = out / f".c.{os.getpid()}.abcdefgh.tmp"  # a writer still at work
    live.mkdir()
    run_sessions("t", jobs, out, {"p": 1}, CountingWork(), workers=1)
    assert not dead.exists() and not old_style.exists() and live.is_dir()


_ORPHAN_SCRIPT = """
import os, sys, time
from pathlib import Path
from touchwild.pipeline.session_cache import run_sessions

def work(session_dir, tmp):
    (Path(sys.argv[1]) / f"{os.getpid()}.pid").write_text("")
    time.sleep(120)
    return {}

if __name__ == "__main__":
    root = Path(sys.argv[1])
    jobs = {}
    for sid in ("a", "b"):
        (root / "raw" / sid).mkdir(parents=True)
        jobs[sid] = (root / "raw" / sid, [])
    run_sessions("t", jobs, root / "out", {}, work, workers=2)
"""


def test_workers_exit_when_the_stage_process_is_killed(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "stage.py"
    script.write_text(_ORPHAN_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script), str(tmp_path)])
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("*.pid"))) < 2:  # both workers are at work
            assert time.monotonic() < deadline and parent.poll() is None, "workers never started"
            time.sleep(0.05)
        workers = [int(p.stem) for p in tmp_path.glob("*.pid")]
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 20
        while alive := [pid for pid in workers if _alive(pid)]:
            assert time.monotonic() < deadline, f"workers {alive} outlived their killed parent"
            time.sleep(0.05)
    finally:
        parent.kill()
        for pid in [int(p.stem) for p in tmp_path.glob("*.pid")]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
    """True while `pid` runs (a zombie, dead but not yet reaped by init, counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")
