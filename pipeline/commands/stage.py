"""`touchwild stage <name>`: one subcommand per stage record (pipeline/stage_record.py).

Each subcommand takes a `--<input>` folder per input the record names, then `--out`, `--params`,
`--metrics` (and `--plots`, `--figures`, `--variant` where the record says so), and calls the
record's `main`.
"""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.formats.params import ParamsError

FOLDER = click.Path(path_type=Path, file_okay=False)
FILE = click.Path(path_type=Path, dir_okay=False)


def stage_command(record) -> click.Command:
    from touchwild.pipeline.stage_record import EXIT_QUARANTINED, StageRun

    def run(
        out: Path,
        params_file: Path | None,
        metrics: Path | None,
        plots: Path | None = None,
        figures: Path | None = None,
        variant: str | None = None,
        **inputs: Path,
    ):
        try:
            params = record.load_params(params_file)
        except (ParamsError, FileNotFoundError) as error:
            raise click.ClickException(str(error)) from error
        strict = inputs.pop("strict", False)
        quarantined = record.main(
            StageRun(inputs, out, params, params_file, metrics, plots, figures, variant)
        )
        if strict and quarantined:  # DVC treats any non-zero exit as a failure: only when asked
            click.echo(f"{record.name}: {quarantined} quarantine entries (--strict: exit {EXIT_QUARANTINED})")
            click.get_current_context().exit(EXIT_QUARANTINED)

    options = [
        click.Option(
            [f"--{name}"],
            type=FOLDER,
            required=name not in record.optional_inputs,
            help=f"the {name} folder" + (" (optional)" if name in record.optional_inputs else ""),
        )
        for name in record.inputs
    ]
    options += [
        click.Option(["--out"], type=FOLDER, required=True, help="where the stage writes"),
        click.Option(
            ["--params", "params_file"],
            type=FILE,
            default=None,
            help="params file (default: built-in defaults)",
        ),
        click.Option(["--metrics"], type=FILE, default=None, help="metrics JSON for `dvc metrics`"),
        click.Option(
            ["--strict"],
            is_flag=True,
            help=f"exit {EXIT_QUARANTINED} when anything was quarantined (default: 0; DVC stops on non-zero)",
        ),
    ]
    if record.plots:
        options.append(click.Option(["--plots"], type=FILE, default=None, help="plot CSV for `dvc plots`"))
    if record.figures:
        options.append(click.Option(["--figures"], type=FOLDER, required=True, help="folder for its figures"))
    if record.variants:
        options.append(click.Option(["--variant"], required=True, help="which variant of its params section"))
    return click.Command(record.cli_name, callback=run, params=options, help=record.help)


class StageGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        from touchwild.pipeline.stage_record import stage_records

        return sorted(r.cli_name for r in stage_records().values())

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        from touchwild.pipeline.stage_record import stage_record

        try:
            return stage_command(stage_record(name))
        except KeyError:
            return None


@click.group(cls=StageGroup)
def stage() -> None:
    """Run one pipeline stage (what each dvc.yaml stage calls)."""
