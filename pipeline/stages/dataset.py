"""dataset stage: raw sessions + qr_decode + align outputs -> the Parquet dataset of DESIGN.md.

Recipe: find the sessions under the raw root; per session (cached by fingerprint, one process
per demo) fit the calibration and write each demo's samples; then assemble `<out>/dataset/`
from the cache folders of exactly the sessions now present, with the episodes, quarantine and
calibration tables and the dataset card.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from touchwild.formats.session import demo_videos, find_sessions
from touchwild.pipeline.dataset.calibration import CALIBRATION_DIR
from touchwild.pipeline.dataset.card import DatasetSummary, render_card, summarize
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dataset.session import DatasetSessionWork
from touchwild.pipeline.dataset.tables import assemble, collect
from touchwild.pipeline.dataset.upstream import read_quarantine
from touchwild.pipeline.session_cache import StageReport, run_sessions, session_files, source_fingerprint

DATASET_DIR = "dataset"
CACHE_DIR = "dataset_cache"
CODE = ("touchwild.pipeline.dataset", "touchwild.pipeline.stages.dataset", "touchwild.formats")  # what makes a session's output


@dataclass(frozen=True)
class DatasetResult:
    dataset_dir: Path
    summary: DatasetSummary
    report: StageReport

    def metrics(self) -> dict:
        return {
            **self.summary.metrics(),
            "sessions_computed": len(self.report.computed), "sessions_cached": len(self.report.cached),
            "sessions_failed": len(self.report.failed),
        }


def session_jobs(raw: Path, qr: Path, align: Path) -> dict[str, tuple[Path, list[Path]]]:
    """Session id (its folder name) -> (folder, every file its dataset work depends on)."""
    shared = sorted((Path(raw) / CALIBRATION_DIR).glob("*.json"))
    jobs: dict[str, tuple[Path, list[Path]]] = {}
    for session_dir in find_sessions(raw):
        if session_dir.name in jobs:
            raise ValueError(f"{session_dir}: a second session folder named {session_dir.name!r} "
                             f"(first: {jobs[session_dir.name][0]}); session folder names must be unique, rename one")
        upstream = [p for folder in (Path(qr) / session_dir.name, Path(align) / session_dir.name) if folder.is_dir() for p in session_files(folder)]
        jobs[session_dir.name] = (session_dir, session_files(session_dir) + upstream + shared)
    return jobs


def run_dataset(raw: Path, qr: Path, align: Path, out: Path, params: DatasetParams) -> DatasetResult:
    """Build `<out>/dataset/` (and its per-session cache `<out>/dataset_cache/`)."""
    raw, qr, align, out = map(Path, (raw, qr, align, out))
    jobs = session_jobs(raw, qr, align)
    cache = out / CACHE_DIR
    work = DatasetSessionWork(raw, qr, align, params)
    key = {**params.model_dump(), "code": source_fingerprint(*CODE)}
    report = run_sessions("dataset", jobs, cache, key, work, workers=params.workers or None)

    def upstream_quarantine(session_id: str) -> list[dict]:
        return read_quarantine(qr / session_id, "qr_decode") + read_quarantine(align / session_id, "align")

    sessions = sorted(jobs)
    episodes, quarantine, calibration = collect(cache, sessions, report.failed, upstream_quarantine)
    demos = {sid: report.metrics[sid]["demos"] if sid in report.metrics else len(demo_videos(jobs[sid][0])) for sid in sessions}
    summary = summarize(episodes, quarantine, demos)
    target = out / DATASET_DIR
    assemble(target, cache, episodes, quarantine, calibration, render_card(summary))
    return DatasetResult(target, summary, report)
