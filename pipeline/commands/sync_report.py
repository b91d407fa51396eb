"""`touchwild stage sync-report`: per session sync figures and contact sheets in reports/sync/."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.commands.metrics_file import write_metrics


def run_sync_report_stage(raw: Path, qr: Path, align: Path, dataset: Path, out: Path, params_file: Path | None, metrics: Path | None):
    from touchwild.pipeline.dataset.config import load_dataset_params
    from touchwild.pipeline.stages.sync_report import run_sync_report
    from touchwild.pipeline.tracking import stage_run

    frames = load_dataset_params(params_file).contact_sheet_frames
    with stage_run("sync_report", params={"contact_sheet_frames": frames}) as run:
        report = run_sync_report(raw, qr, align, dataset, out, frames)
        summary = {"sessions": len(report.metrics), "sessions_computed": len(report.computed),
                   "sessions_cached": len(report.cached), "sessions_failed": len(report.failed)}
        run.log_metrics(summary)
        for figure in sorted(Path(out).glob("*/*.png")):
            run.log_artifact(figure, f"figures/{figure.parent.name}")
        write_metrics(metrics, {**summary, "failed": report.failed})
    return report


@click.command("sync-report")
@click.option("--raw", type=click.Path(path_type=Path, file_okay=False), required=True)
@click.option("--qr", type=click.Path(path_type=Path, file_okay=False), required=True)
@click.option("--align", "align", type=click.Path(path_type=Path, file_okay=False), required=True)
@click.option("--dataset", type=click.Path(path_type=Path, file_okay=False), required=True, help="the dataset folder (<out>/dataset)")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="e.g. reports/sync")
@click.option("--params", "params_file", type=click.Path(path_type=Path, dir_okay=False), default=None)
@click.option("--metrics", type=click.Path(path_type=Path, dir_okay=False), default=None)
def sync_report(raw, qr, align, dataset, out, params_file, metrics) -> None:
    """Draw each session's QR fit residuals, tactile clock fit and contact sheet."""
    report = run_sync_report_stage(raw, qr, align, dataset, out, params_file, metrics)
    click.echo(f"sync_report: {len(report.computed)} sessions drawn, {len(report.cached)} cached -> {out}")
    for session_id, error in sorted(report.failed.items()):
        click.echo(f"  session {session_id}: no figures ({error})", err=True)
