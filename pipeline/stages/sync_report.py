"""sync_report stage: per session figures in `reports/sync/<session>/`.

- `contact_sheet.png`: frames with their colormapped tactile beside them (this module's);
- `sync.png`: the QR clock fit residuals and the tactile clock fit, drawn by
  `pipeline.sync.figures.plot_sync` from qr_decode's and align's outputs.
Cached per session like the other stages (a session's figures are redrawn only when its
samples or sync outputs change).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import click

from touchwild.formats.dataset import EPISODES_TABLE, open_dataset
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dataset.contact_sheet import write_contact_sheet
from touchwild.pipeline.session_cache import (
    StageReport,
    fingerprint,
    run_sessions,
    session_files,
    session_totals,
    source_fingerprint,
)
from touchwild.pipeline.stage_record import Stage, StageRun

CONTACT_SHEET = "contact_sheet.png"
SYNC_FIGURE = "sync.png"  # QR fit per demo (sightings inside lit intervals) and both pads' clock fits


@dataclass(frozen=True)
class SyncFigureWork:
    """Picklable per-session figure work."""

    qr_dir: Path
    align_dir: Path
    samples: dict[str, list[tuple[str, Path]]]  # session id -> [(demo id, samples file)]
    frames_per_demo: int

    def __call__(self, session_dir: Path, tmp: Path) -> dict:
        from touchwild.pipeline.sync.figures import plot_sync  # the clock-fit figure lives with the sync code

        session_id = session_dir.name
        written = [plot_sync(self.qr_dir / session_id, self.align_dir / session_id, tmp / SYNC_FIGURE)]
        demos = self.samples.get(session_id, [])
        if demos:
            write_contact_sheet(demos, self.frames_per_demo, tmp / CONTACT_SHEET)
            written = [*written, tmp / CONTACT_SHEET]
        return {"figures": sorted(Path(p).name for p in written), "demos_on_sheet": len(demos)}


def dataset_samples(dataset: Path) -> dict[str, list[tuple[str, Path]]]:
    """Session id -> [(demo id, samples file)] of the dataset at `dataset` (opened once per version
    of its episodes table, not once per session)."""
    episodes = Path(dataset) / EPISODES_TABLE
    version = (episodes.stat().st_mtime_ns, episodes.stat().st_size) if episodes.is_file() else None
    return _dataset_samples(str(dataset), version)


@functools.lru_cache(maxsize=4)
def _dataset_samples(dataset: str, _version: tuple[int, int] | None) -> dict[str, list[tuple[str, Path]]]:
    handle = open_dataset(Path(dataset))
    samples: dict[str, list[tuple[str, Path]]] = {}
    for key, path in zip(handle.keys, handle.files()):
        session_id, demo_id = key.split("/", 1)
        samples.setdefault(session_id, []).append((demo_id, path))
    return samples


def figure_inputs(session_dir: Path, inputs: dict[str, Path]) -> list[Path]:
    """What a session's figures are drawn from: its qr_decode and align outputs and its samples."""
    sid = session_dir.name
    files = [
        p
        for folder in (Path(inputs["qr"]) / sid, Path(inputs["align"]) / sid)
        if folder.is_dir()
        for p in session_files(folder)
    ]
    return files + [p for _, p in dataset_samples(Path(inputs["dataset"])).get(sid, [])]


def run_sync_report(
    raw: Path, qr: Path, align: Path, dataset: Path, out: Path, frames_per_demo: int
) -> StageReport:
    inputs = {"raw": Path(raw), "qr": Path(qr), "align": Path(align), "dataset": Path(dataset)}
    work = SyncFigureWork(inputs["qr"], inputs["align"], dataset_samples(inputs["dataset"]), frames_per_demo)
    key = {"frames_per_demo": frames_per_demo, "code": source_fingerprint(*STAGE.code)}
    return run_sessions(STAGE.name, STAGE.session_jobs(inputs), Path(out), key, work)


def main(run: StageRun) -> int:
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.tracking import stage_run

    frames = run.params.contact_sheet_frames
    with stage_run(STAGE.name, params={"contact_sheet_frames": frames}) as tracked:
        report = run_sync_report(
            run.inputs["raw"], run.inputs["qr"], run.inputs["align"], run.inputs["dataset"], run.out, frames
        )
        tracked.tag_input("sessions", fingerprint([], dict(sorted(report.fingerprints.items()))))
        summary = session_totals(report, ())
        tracked.log_metrics(
            {**summary, "sessions_computed": len(report.computed), "sessions_cached": len(report.cached)}
        )
        if report.failed:
            tracked.log_json("failed.json", report.failed)
        for figure in sorted(Path(run.out).glob("*/*.png")):
            tracked.log_artifact(figure, f"figures/{figure.parent.name}")
        write_metrics(run.metrics, summary)
    click.echo(
        f"sync_report: {len(report.computed)} sessions drawn, {len(report.cached)} cached -> {run.out}"
    )
    for session_id, error in sorted(report.failed.items()):
        click.echo(f"  session {session_id}: no figures ({error})", err=True)
    return len(report.failed)


STAGE = Stage(
    name="sync_report",
    help="Draw each session's QR fit residuals, tactile clock fit and contact sheet.",
    main=main,
    inputs=("raw", "qr", "align", "dataset"),
    params=DatasetParams,
    section="dataset",
    code=(
        "touchwild.pipeline.stages.sync_report",
        "touchwild.pipeline.sync.figures",
        "touchwild.pipeline.dataset.contact_sheet",
    ),
    session_files=figure_inputs,
    ingest="figures",
)
