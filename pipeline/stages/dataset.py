"""dataset stage: raw sessions + qr_decode + align outputs -> the Parquet dataset of DESIGN.md.

Recipe: find the sessions under the raw root; per session (cached by fingerprint, one process
per demo) fit the calibration and write each demo's samples; then assemble `<out>/dataset/`
from the cache folders of exactly the sessions now present, with the episodes, quarantine and
calibration tables and the dataset card.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import click

from touchwild.formats.atomic import clean_stale_temps
from touchwild.formats.dataset import mark_stale
from touchwild.formats.quarantine import QuarantineEntry, read_quarantine
from touchwild.formats.session import list_session, scan_raw_root
from touchwild.pipeline.dataset.calibration import CALIBRATION_DIR
from touchwild.pipeline.dataset.card import DatasetSummary, render_card, summarize
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dataset.session import DatasetSessionWork
from touchwild.pipeline.dataset.tables import assemble, collect
from touchwild.pipeline.dataset_checks import CHECKS, CheckParams, run_dataset_checks
from touchwild.pipeline.session_cache import StageReport, cache_key, fingerprint, run_sessions, session_files
from touchwild.pipeline.stage_record import AssetChecks, Stage, StageRun

DATASET_DIR = "dataset"
CACHE_DIR = "dataset_cache"


@dataclass(frozen=True)
class DatasetResult:
    dataset_dir: Path
    summary: DatasetSummary
    report: StageReport

    def metrics(self) -> dict:
        """Everything the summary counts, and what the cache did (MLflow)."""
        return {
            **self.summary.metrics(),
            "sessions_computed": len(self.report.computed),
            "sessions_cached": len(self.report.cached),
            "sessions_failed": len(self.report.failed),
        }

    def headline(self) -> dict:
        """The stage's metrics file: the counts that add up and the median QR clock uncertainty
        (per demo: the plots CSV; by task, environment, flag and reason: the dataset card; the
        sessions: qr_decode's)."""
        s = self.summary
        return {
            "demos": s.demos,
            "episodes": s.episodes,
            "samples": s.samples,
            "quarantined": s.demos_quarantined,
            "demos_unaccounted": s.demos_unaccounted,
            "qr_uncertainty_ms_median": s.sync.get("qr_uncertainty_ms_median"),
        }


def dataset_inputs(session_dir: Path, inputs: dict[str, Path]) -> list[Path]:
    """Every file a session's dataset work depends on: its raw files, its qr_decode and align
    outputs and the raw root's shared calibration files."""
    upstream = [
        p
        for folder in (Path(inputs["qr"]) / session_dir.name, Path(inputs["align"]) / session_dir.name)
        if folder.is_dir()
        for p in session_files(folder)
    ]
    shared = sorted((Path(inputs["raw"]) / CALIBRATION_DIR).glob("*.json"))
    return session_files(session_dir) + upstream + shared


def run_dataset(raw: Path, qr: Path, align: Path, out: Path, params: DatasetParams) -> DatasetResult:
    """Build `<out>/dataset/` (and its per-session cache `<out>/dataset_cache/`)."""
    raw, qr, align, out = map(Path, (raw, qr, align, out))
    target = out / DATASET_DIR
    mark_stale(target, "`touchwild stage dataset` began rebuilding it and has not finished")
    clean_stale_temps(out, names={DATASET_DIR})
    root = scan_raw_root(raw)
    jobs = STAGE.session_jobs({"raw": raw, "qr": qr, "align": align})
    cache = out / CACHE_DIR
    work = DatasetSessionWork(raw, qr, align, params)
    key = cache_key(params, STAGE.code)
    report = run_sessions(STAGE.name, jobs, cache, key, work, workers=params.workers or None)

    def upstream_quarantine(session_id: str) -> list[QuarantineEntry]:
        return read_quarantine(qr / session_id) + read_quarantine(align / session_id)

    sessions = sorted(jobs)
    episodes, quarantine, calibration = collect(cache, sessions, report.failed, upstream_quarantine)
    demos = {
        sid: report.metrics[sid]["demos"]
        if sid in report.metrics
        else len(list_session(jobs[sid][0]).demo_ids)
        for sid in sessions
    }
    for item in root.rejected:  # folders no stage read: two of one name, a bad name, no session.yaml
        quarantine.append(QuarantineEntry.rejected(item, STAGE.name).row(item.session_id))
        if item.kind == "session":
            demos[item.session_id] = demos.get(item.session_id, 0) + len(list_session(item.path).demo_ids)
    summary = summarize(episodes, quarantine, demos)
    rejected = sorted((r.path.relative_to(raw).as_posix(), r.kind) for r in root.rejected)
    summary.input_fingerprint = fingerprint(
        [], {"params": key, "sessions": report.fingerprints, "rejected": rejected}
    )
    assemble(
        target, cache, episodes, quarantine, calibration, render_card(summary), summary.input_fingerprint
    )
    return DatasetResult(target, summary, report)


PLOT_COLUMNS = [
    "task",
    "environment",
    "qr_codes",
    "qr_uncertainty_ms",
    "qr_residual_p99_ms",
    "pad_drops_left",
    "pad_drops_right",
    "tactile_gap_samples",
    "samples",
]


def write_episode_plot(path: Path, dataset_dir: Path) -> None:
    """Per-demo sync figures as CSV (`episode` = session/demo), for `dvc plots`."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from touchwild.formats.atomic import atomic_path

    episodes = pq.read_table(dataset_dir / "episodes.parquet")
    keys = [f"{s}/{d}" for s, d in zip(episodes["session_id"].to_pylist(), episodes["demo_id"].to_pylist())]
    table = episodes.select(PLOT_COLUMNS).add_column(0, "episode", [keys])
    with atomic_path(Path(path)) as tmp:
        pacsv.write_csv(table, tmp)


def run_dataset_stage(run: StageRun) -> DatasetResult:
    """Run the stage inside its MLflow run; returns the DatasetResult."""
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.tracking import stage_run

    with stage_run(STAGE.name, params={STAGE.name: run.params.model_dump()}) as tracked:
        result = run_dataset(run.inputs["raw"], run.inputs["qr"], run.inputs["align"], run.out, run.params)
        sessions = result.report.fingerprints
        tracked.tag_input("sessions", fingerprint([], {sid: sessions[sid] for sid in sorted(sessions)}))
        tracked.log_metrics(result.metrics())
        tracked.log_metrics({"session": result.report.metrics})
        tracked.log_artifact(result.dataset_dir / "README.md")
        write_metrics(run.metrics, result.headline())
        if run.plots is not None:
            write_episode_plot(run.plots, result.dataset_dir)
    return result


def main(run: StageRun) -> int:
    result = run_dataset_stage(run)
    s = result.summary
    click.echo(
        f"dataset: {s.demos} demos -> {s.episodes} episodes, {s.samples} samples, {s.demos_quarantined} "
        f"quarantined ({len(result.report.computed)} sessions computed, {len(result.report.cached)} cached) "
        f"-> {result.dataset_dir}"
    )
    for session_id, error in sorted(result.report.failed.items()):
        click.echo(f"  session {session_id} quarantined: {error}", err=True)
    for reason in s.skipped:
        click.echo(f"  skipped: {reason}", err=True)
    return s.demos_quarantined + s.skipped_files


STAGE = Stage(
    name="dataset",
    help="Build the Parquet dataset from raw sessions and their qr_decode and align outputs.",
    main=main,
    inputs=("raw", "align", "qr"),
    params=DatasetParams,
    code=("touchwild.pipeline.stages.dataset", "touchwild.pipeline.dataset", "touchwild.formats"),
    outputs=(DATASET_DIR, CACHE_DIR),
    session_files=dataset_inputs,
    checks=AssetChecks(CHECKS, run_dataset_checks, CheckParams, "checks"),
    plots=True,
    ingest="data",
)
