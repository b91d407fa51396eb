"""`touchwild metrics`: every stage's headline metrics, in tables narrow enough to read.

`dvc metrics show` lays every key of every metrics file out as one table, a column for each key
of any stage (some 550 characters wide on the default graph). This prints one table per dvc.yaml
stage instead, the runs of a foreach stage as its rows, split where runs report different keys
(the evaluations of different tasks score different stage columns).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

Rows = list[tuple[str, dict]]  # (run, {metric: value})


def stage_metrics(root: Path) -> dict[str, Rows]:
    """dvc.yaml stage (a foreach stage's runs together) -> the metrics files it has written."""
    from touchwild.pipeline.dvc_graph import read_graph

    found: dict[str, Rows] = {}
    for stage in read_graph(root).stages.values():
        group, _, run = stage.name.partition("@")
        for path in stage.metrics:
            if path.is_file():
                found.setdefault(group, []).append((run or path.stem, json.loads(path.read_text())))
    return found


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "-" if value is None else str(value)


def render(title: str, rows: Rows) -> list[str]:
    """`rows` as aligned tables, one per set of keys, each headed by `title`."""
    by_keys: dict[tuple[str, ...], Rows] = {}
    for run, metrics in rows:
        by_keys.setdefault(tuple(metrics), []).append((run, metrics))
    lines = []
    for keys, group in by_keys.items():
        table = [["run", *keys]] + [[run, *(_cell(m[k]) for k in keys)] for run, m in group]
        widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
        lines += ["", title] + ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in table]
    return lines


@click.command("metrics")
@click.argument("stages", nargs=-1)
@click.option(
    "--root",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("."),
    show_default=True,
    help="the DVC project",
)
def metrics(stages: tuple[str, ...], root: Path) -> None:
    """Print each stage's headline metrics (only STAGES where named, e.g. `evaluate policy`)."""
    found = stage_metrics(root)
    unknown = sorted(set(stages) - set(found))
    if unknown:
        raise click.ClickException(
            f"no metrics written by {', '.join(unknown)}; stages with metrics: {', '.join(found) or 'none'}"
        )
    for name, rows in found.items():
        if not stages or name in stages:
            click.echo("\n".join(render(name, rows)))
