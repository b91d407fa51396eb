"""`touchwild stage align`: the align stage's door for DVC and people."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.commands.metrics_file import write_metrics
from touchwild.pipeline.commands.qr_decode import sync_metrics


@click.command("align")
@click.option("--raw", type=click.Path(path_type=Path, file_okay=False), required=True, help="raw root (sessions anywhere below)")
@click.option("--qr", type=click.Path(path_type=Path, file_okay=False), required=True, help="qr_decode's output folder")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="writes <out>/<session>/")
@click.option("--params", "params_file", type=click.Path(path_type=Path, dir_okay=False), default=None)
@click.option("--metrics", type=click.Path(path_type=Path, dir_okay=False), default=None, help="metrics JSON for DVC")
def align(raw: Path, qr: Path, out: Path, params_file: Path | None, metrics: Path | None) -> None:
    """Put both pads on the host clock and pair them with each demo's video frames."""
    from dataclasses import asdict

    from touchwild.pipeline.stages.align import run_align
    from touchwild.pipeline.stages.sync_params import AlignParams, load_section
    from touchwild.pipeline.session_cache import fingerprint
    from touchwild.pipeline.tracking import stage_run

    params = load_section(AlignParams, params_file, "align")
    with stage_run("align", params={"align": asdict(params)}) as run:
        report = run_align(raw, qr, out, params)
        result = sync_metrics(report, ("demos", "quarantined"))
        run.tag_input("sessions", fingerprint([], dict(sorted(report.fingerprints.items()))))
        run.log_metrics({k: v for k, v in result.items() if isinstance(v, (int, float))})
    write_metrics(metrics, result)
    click.echo(f"align: {result['demos']} demos paired, {result['quarantined']} quarantined "
               f"({len(report.computed)} sessions computed, {len(report.cached)} cached) -> {out}")
    for sid, m in result["sessions"].items():
        if m.get("session_quarantined"):
            click.echo(f"  {sid}: QUARANTINED: {m.get('reason')}")
        for demo, d in m.get("per_demo", {}).items():
            click.echo(f"  {sid}/{demo}: {d['pairs']} pairs, {d['gaps']} gaps, |dt| median {d['dt_ms_median']:.1f} ms, "
                       f"drops L/R {d['drops_left']}/{d['drops_right']}")
    for sid, error in sorted(report.failed.items()):
        click.echo(f"  session {sid} failed: {error}", err=True)
