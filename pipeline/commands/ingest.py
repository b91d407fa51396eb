"""`touchwild ingest --raw DIR --out DIR`: qr_decode, align and dataset on any folder of sessions, no DVC.

It runs the very stage commands `dvc.yaml` runs for the stages whose record says `ingest="data"`
(qr_decode, align, dataset) and, for the figures, `ingest="figures"` (sync_report), with every
project path moved under `--out`: `qr/`, `align/`, `dataset/`, `dataset_cache/`, `reports/sync/`
and `metrics/`. Per-session caching works the same, so a second ingest of a grown folder only
processes the new sessions. It needs the project's `dvc.yaml` (run it inside the checkout).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click

from touchwild.pipeline.tracking import repo_root

RAW_ROOT = "data/raw"  # the raw root in dvc.yaml's commands


def _rebase(arg: str, raw: Path, out: Path, params: Path | None) -> str:
    """A dvc.yaml command argument moved under `--out`: the raw root becomes `raw`, the params file
    `params`, and every other project path goes below `out`."""
    if arg == RAW_ROOT:
        return str(raw)
    if arg == "params.yaml":
        return str(params)
    if "/" in arg or arg == "out":
        first, _, rest = arg.partition("/")
        return str(out / rest) if first == "out" else str(out / arg)
    return arg


def stage_commands(raw: Path, out: Path, params: Path | None, figures: bool) -> list[list[str]]:
    """The `touchwild stage` argument lists of one ingest, in dvc.yaml's order: the command of each
    stage whose record joins the ingest, with its paths moved below `out`."""
    import shlex

    from touchwild.pipeline.dvc_graph import read_graph
    from touchwild.pipeline.stage_record import stage_records

    records = stage_records()
    wanted = {"data", "figures"} if figures else {"data"}
    commands = []
    for stage in read_graph(repo_root()).stages.values():
        record = records.get(stage.name.split("@")[0])
        if record is None or record.ingest not in wanted:
            continue
        args = shlex.split(stage.cmd)[2:]  # after `touchwild stage`
        if params is None and "--params" in args:  # the stage's defaults
            del args[args.index("--params") : args.index("--params") + 2]
        commands.append([_rebase(a, Path(raw), Path(out), params) for a in args])
    return commands


def run_ingest(raw: Path, out: Path, params: Path | None, figures: bool = True) -> None:
    from touchwild.pipeline.commands.stage import stage

    for args in stage_commands(Path(raw), Path(out), params, figures):
        click.echo(f"== touchwild stage {args[0]}")
        stage.main(args, prog_name="touchwild stage", standalone_mode=False)


def summary_lines(dataset_dir: Path) -> list[str]:
    """Demos in, samples out, quarantined with reasons, read back from the dataset itself."""
    from touchwild.formats.dataset import open_dataset

    handle = open_dataset(dataset_dir)
    episodes, quarantine = handle.episodes, handle.quarantine
    reasons = Counter(zip(quarantine["stage"].to_pylist(), quarantine["reason"].to_pylist()))
    card = (handle.root / "README.md").read_text().splitlines()
    demos_line = next((line.strip("- ") for line in card if line.startswith("- demos:")), "")
    lines = [
        f"ingest: {demos_line}",
        f"  samples out: {sum(episodes['samples'].to_pylist())} in {episodes.num_rows} episodes -> {handle.root}",
        f"  quarantine entries: {quarantine.num_rows}",
    ]
    lines += [f"    [{stage}] {n}x {reason}" for (stage, reason), n in reasons.most_common()]
    return lines


@click.command("ingest")
@click.option(
    "--raw",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    required=True,
    help="folder of sessions (any depth)",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    required=True,
    help="where qr/, align/, dataset/ ... go",
)
@click.option(
    "--params",
    "params",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    default=None,
    help="params file (default: params.yaml at the repo root, if any)",
)
@click.option("--figures/--no-figures", default=True, help="also draw reports/sync/ figures under --out")
def ingest(raw: Path, out: Path, params: Path | None, figures: bool) -> None:
    """Turn a folder of raw sessions into the dataset, without DVC, and print what happened."""
    if params is None and (repo_root() / "params.yaml").is_file():
        params = repo_root() / "params.yaml"
    run_ingest(raw, out, params, figures)
    for line in summary_lines(Path(out) / "dataset"):
        click.echo(line)
