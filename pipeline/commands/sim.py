"""`touchwild sim record`: the sim_record stage with a profile's params (e.g. profiles/downstream.yaml)."""

from __future__ import annotations

from pathlib import Path

import click


@click.group()
def sim() -> None:
    """Simulated sessions in the raw format, with ground truth beside them."""


@sim.command()
@click.option(
    "--params",
    "params_path",
    default="params.yaml",
    show_default=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="params file with a `sim:` section",
)
@click.option(
    "--out",
    "out_dir",
    default="data/raw/sim",
    show_default=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="raw root to write the sessions into",
)
@click.option("--workers", type=click.IntRange(min=1), help="processes (default: sim.workers)")
def record(params_path: Path, out_dir: Path, workers: int | None) -> None:
    """Generate the planned sessions; unchanged ones are kept, unplanned generated ones removed."""
    from touchwild.formats.params import ParamsError, load_section
    from touchwild.pipeline.stage_record import StageRun, stage_record

    stage = stage_record("sim_record")
    try:
        params = load_section(stage.params, params_path, stage.params_section, required=True)
    except (ParamsError, FileNotFoundError) as error:
        raise click.ClickException(str(error)) from error
    if workers:
        params = params.model_copy(update={"workers": workers})
    stage.main(StageRun({}, out_dir, params, params_path))
