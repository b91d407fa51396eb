"""`touchwild stage dataset`: the dataset stage's door for DVC and people."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.commands.metrics_file import write_metrics


def run_dataset_stage(raw: Path, align: Path, qr: Path, out: Path, params_file: Path | None, metrics: Path | None,
                      plots: Path | None = None):
    """Run the stage inside its MLflow run; returns the DatasetResult."""
    from touchwild.pipeline.dataset.config import load_dataset_params
    from touchwild.pipeline.session_cache import fingerprint
    from touchwild.pipeline.stages.dataset import run_dataset
    from touchwild.pipeline.tracking import stage_run

    params = load_dataset_params(params_file)
    with stage_run("dataset", params={"dataset": params.model_dump()}) as run:
        result = run_dataset(raw, qr, align, out, params)
        sessions = result.report.fingerprints
        run.tag_input("sessions", fingerprint([], {sid: sessions[sid] for sid in sorted(sessions)}))
        run.log_metrics(result.metrics())
        run.log_metrics({"session": result.report.metrics})
        run.log_artifact(result.dataset_dir / "README.md")
        write_metrics(metrics, result.metrics())
        if plots is not None:
            write_episode_plot(plots, result.dataset_dir)
    return result


PLOT_COLUMNS = ["qr_codes", "qr_uncertainty_ms", "qr_residual_p99_ms", "pad_drops_left", "pad_drops_right", "tactile_gap_samples", "samples"]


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


@click.command("dataset")
@click.option("--raw", type=click.Path(path_type=Path, file_okay=False), required=True, help="raw root (sessions anywhere below)")
@click.option("--align", "align", type=click.Path(path_type=Path, file_okay=False), required=True, help="align's output folder")
@click.option("--qr", type=click.Path(path_type=Path, file_okay=False), required=True, help="qr_decode's output folder")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="writes <out>/dataset and <out>/dataset_cache")
@click.option("--params", "params_file", type=click.Path(path_type=Path, dir_okay=False), default=None)
@click.option("--metrics", type=click.Path(path_type=Path, dir_okay=False), default=None, help="metrics JSON for DVC")
@click.option("--plots", type=click.Path(path_type=Path, dir_okay=False), default=None, help="per-demo sync CSV for `dvc plots`")
def dataset(raw: Path, align: Path, qr: Path, out: Path, params_file: Path | None, metrics: Path | None, plots: Path | None) -> None:
    """Build the Parquet dataset from raw sessions and their qr_decode and align outputs."""
    result = run_dataset_stage(raw, align, qr, out, params_file, metrics, plots)
    s = result.summary
    click.echo(f"dataset: {s.demos} demos -> {s.episodes} episodes, {s.samples} samples, {s.demos_quarantined} quarantined "
               f"({len(result.report.computed)} sessions computed, {len(result.report.cached)} cached) -> {result.dataset_dir}")
    for session_id, error in sorted(result.report.failed.items()):
        click.echo(f"  session {session_id} quarantined: {error}", err=True)
