"""`touchwild params check`: validate a params file or profile, printing every problem at once."""

from __future__ import annotations

from pathlib import Path

import click

# Sections read outside the stage records: the closed-loop env of `touchwild.sim.make`.
OTHER_SECTIONS = {"env": ("touchwild.sim.env", "EnvConfig")}


def known_sections() -> dict:
    import importlib

    from touchwild.pipeline.stage_record import params_sections

    sections = params_sections()
    for name, (module, attribute) in OTHER_SECTIONS.items():
        sections.setdefault(name, getattr(importlib.import_module(module), attribute))
    return sections


def params_problems(path: Path) -> list[str]:
    """Every problem of the params file at `path` (its `extends` chain resolved), one line each."""
    from touchwild.formats.params import ParamsError, read_params, section_errors

    try:
        data = read_params(path)
    except ParamsError as error:
        return error.problems
    sections = known_sections()
    problems = [
        f"{name}: unknown section; known: {', '.join(sorted(sections))}"
        for name in data
        if name not in sections
    ]
    for name, model in sorted(sections.items()):
        if name in data:
            problems += section_errors(model, data[name], name)
    return problems


@click.group()
def params() -> None:
    """The params file: every section typed and validated (see docs/pipeline.md)."""


PARAMS_OPTION = click.option(
    "--params",
    "path",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    default="params.yaml",
    show_default=True,
    help="params file or profile",
)


@params.command()
@PARAMS_OPTION
def check(path: Path) -> None:
    """Validate every section of a params file; exit 1 listing each bad key."""
    problems = params_problems(path)
    if problems:
        click.echo(f"{path}: {len(problems)} problem(s)", err=True)
        for line in problems:
            click.echo(f"  {line}", err=True)
        raise SystemExit(1)
    click.echo(f"{path}: every section valid")


@params.command()
@PARAMS_OPTION
def show(path: Path) -> None:
    """Print a params file with its `extends:` chain merged, after validating it: what `dvc repro`
    runs with once written to params.yaml (`touchwild params show --params profiles/X.yaml >
    params.new && mv params.new params.yaml`)."""
    import yaml

    from touchwild.formats.params import read_params

    problems = params_problems(path)
    if problems:
        raise click.ClickException(
            f"{path}: {len(problems)} problem(s); see `touchwild params check --params {path}`"
        )
    click.echo(f"# {path} with its extends merged (touchwild params show)")
    click.echo(yaml.safe_dump(read_params(path), sort_keys=False, width=110), nl=False)
