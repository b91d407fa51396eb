"""`touchwild import release` and `touchwild export lerobot`: other formats in and out (docs/interop.md)."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.commands.options import params_option, repo_params

FOLDER = click.Path(path_type=Path, file_okay=False)


@click.group("import")
def import_() -> None:
    """Bring datasets of other formats into touchwild's Parquet dataset."""


@import_.command("release")
@click.option(
    "--zarr",
    "zarr_path",
    type=click.Path(path_type=Path, exists=True),
    required=True,
    help="the release's replay buffer: a `*.zarr` folder or a `*.zarr.zip`",
)
@click.option("--out", type=FOLDER, required=True, help="the dataset goes to OUT/dataset/")
@click.option(
    "--rate-hz",
    type=click.FloatRange(min=0, min_open=True),
    default=59.94,
    show_default=True,
    help="the camera's frame rate: times are row / rate (the release stores none)",
)
@click.option("--task", default=None, help="task of every episode (default: the file name without .zarr.zip)")
@click.option("--environment", default="release", show_default=True, help="environment of every episode")
@click.option("--session", "session_id", default=None, help="session id (default: the file name, as --task)")
@params_option(
    "params_file",
    "params file: its `dataset:` section sizes the images (default: the repo's params.yaml, if any)",
)
def release(
    zarr_path: Path,
    out: Path,
    rate_hz: float,
    task: str | None,
    environment: str,
    session_id: str | None,
    params_file: Path | None,
) -> None:
    """Import a UMI-style replay buffer of the paper's release as a touchwild dataset.

    Exit status: 0 every episode imported, 3 some quarantined (see the card), 1 the buffer is unusable.
    """
    from touchwild.formats.params import ParamsError, load_section
    from touchwild.pipeline.dataset.config import DatasetParams
    from touchwild.pipeline.interop.release_import import ReleaseLabels, default_name, import_release
    from touchwild.pipeline.interop.replay_buffer import ReplayBufferError
    from touchwild.pipeline.stage_record import EXIT_COMPLETE, EXIT_QUARANTINED

    params_file = repo_params(params_file)
    name = default_name(zarr_path)
    labels = ReleaseLabels(session_id or name, task or name, environment, rate_hz)
    try:
        params = load_section(DatasetParams, params_file, "dataset")
        result = import_release(zarr_path, out, labels, params)
    except (ReplayBufferError, ParamsError, ValueError) as error:
        raise click.ClickException(str(error)) from error
    s = result.summary
    click.echo(
        f"import release: {s.demos} episodes -> {s.episodes} imported, {s.samples} samples, "
        f"{s.demos_quarantined} quarantined -> {result.dataset_dir}"
    )
    for stage, reason, count in s.quarantine_reasons:
        click.echo(f"  [{stage}] {count}x {reason}", err=True)
    if result.other_arrays:
        click.echo(f"  not imported: {', '.join(result.other_arrays)}")
    click.get_current_context().exit(EXIT_QUARANTINED if s.demos_quarantined else EXIT_COMPLETE)


@click.group("export")
def export() -> None:
    """Write touchwild's Parquet dataset in other formats."""


@export.command("lerobot")
@click.option("--dataset", "dataset_dir", type=FOLDER, required=True, help="a touchwild dataset folder")
@click.option("--out", type=FOLDER, required=True, help="the LeRobotDataset's root (replaced whole)")
@click.option(
    "--repo-id", default="local/touchwild", show_default=True, help="the LeRobot repo id it carries"
)
@click.option(
    "--fps", type=click.IntRange(min=1), default=None, help="frame rate (default: the dataset's, rounded)"
)
@click.option("--vcodec", default="libsvtav1", show_default=True, help="lerobot's video codec (e.g. h264)")
def lerobot(dataset_dir: Path, out: Path, repo_id: str, fps: int | None, vcodec: str) -> None:
    """Export a touchwild dataset as a LeRobotDataset v3.0 (needs the interop extra: `make setup`)."""
    from touchwild.pipeline.interop.lerobot_export import export_lerobot

    try:
        result = export_lerobot(dataset_dir, out, repo_id, fps, vcodec)
    except ModuleNotFoundError as error:
        raise click.ClickException(
            f"{error.name} is not installed: `make setup` installs the interop extra (docs/interop.md)"
        ) from error
    except (FileNotFoundError, ValueError) as error:
        raise click.ClickException(str(error)) from error
    click.echo(
        f"export lerobot: {len(result.episodes)} episodes, {result.frames} frames at {result.fps} fps "
        f"-> {result.root} (repo id {repo_id})"
    )
    for key, reason in sorted(result.skipped.items()):
        click.echo(f"  left out {key}: {reason}", err=True)
    if result.poses_filled:
        click.echo(f"  {result.poses_filled} lost poses filled from the nearest earlier valid one")
    for key, gaps in sorted(result.frame_gaps.items()):
        click.echo(f"  {key}: {gaps} video frames missing inside it; its samples still sit at i / fps")
