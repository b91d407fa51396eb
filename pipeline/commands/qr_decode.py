"""`touchwild stage qr-decode`: the qr_decode stage's door for DVC and people."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.commands.metrics_file import write_metrics


def sync_metrics(report, keys: tuple[str, ...]) -> dict:
    """Stage totals plus per-session metrics (what `dvc metrics show` and MLflow get)."""
    sessions = {sid: {k: v for k, v in m.items() if k != "per_demo"} | {"per_demo": m.get("per_demo", {})}
                for sid, m in sorted(report.metrics.items())}
    totals = {k: sum(int(m.get(k) or 0) for m in report.metrics.values()) for k in keys}
    return {**totals, "sessions_computed": len(report.computed), "sessions_cached": len(report.cached),
            "sessions_failed": len(report.failed), "failed": report.failed, "sessions": sessions}


@click.command("qr-decode")
@click.option("--raw", type=click.Path(path_type=Path, file_okay=False), required=True, help="raw root (sessions anywhere below)")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="writes <out>/<session>/")
@click.option("--params", "params_file", type=click.Path(path_type=Path, dir_okay=False), default=None)
@click.option("--metrics", type=click.Path(path_type=Path, dir_okay=False), default=None, help="metrics JSON for DVC")
def qr_decode(raw: Path, out: Path, params_file: Path | None, metrics: Path | None) -> None:
    """Scan each demo's QR lead-in and fit its camera clock to the host clock."""
    from dataclasses import asdict

    from touchwild.pipeline.stages.qr_decode import run_qr_decode
    from touchwild.pipeline.stages.sync_params import QrDecodeParams, load_section
    from touchwild.pipeline.session_cache import fingerprint
    from touchwild.pipeline.tracking import stage_run

    params = load_section(QrDecodeParams, params_file, "qr_decode")
    with stage_run("qr_decode", params={"qr_decode": asdict(params)}) as run:
        report = run_qr_decode(raw, out, params)
        result = sync_metrics(report, ("demos", "quarantined"))
        run.tag_input("sessions", fingerprint([], dict(sorted(report.fingerprints.items()))))
        run.log_metrics({k: v for k, v in result.items() if isinstance(v, (int, float))})
        run.log_metrics({"session": {sid: {k: v for k, v in m.items() if isinstance(v, (int, float))} for sid, m in result["sessions"].items()}})
    write_metrics(metrics, result)
    click.echo(f"qr_decode: {result['demos']} demos, {result['quarantined']} quarantined "
               f"({len(report.computed)} sessions computed, {len(report.cached)} cached) -> {out}")
    for sid, m in result["sessions"].items():
        for demo, d in m["per_demo"].items():
            line = (f"{d['codes_read']} codes, ±{d['uncertainty_ms']:.1f} ms ({d['method']}), drift {d['drift_ppm']:.1f} ppm" if d["status"] == "ok"
                    else f"QUARANTINED: {d['reason']}")
            click.echo(f"  {sid}/{demo}: {line}")
    for sid, error in sorted(report.failed.items()):
        click.echo(f"  session {sid} failed: {error}", err=True)
