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

from touchwild.pipeline.commands.options import params_option, repo_params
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
    """Run the stages into `out`; the dataset there is marked stale first, so a run that does not
    finish (killed, failed) never leaves one that looks current (`formats.dataset.mark_stale`)."""
    from touchwild.formats.dataset import mark_stale
    from touchwild.pipeline.commands.stage import stage

    mark_stale(
        Path(out) / "dataset", f"`touchwild ingest --raw {raw} --out {out}` began and has not finished"
    )
    for args in stage_commands(Path(raw), Path(out), params, figures):
        click.echo(f"== touchwild stage {args[0]}")
        stage.main(args, prog_name="touchwild stage", standalone_mode=False)


def summary_lines(dataset_dir: Path) -> list[str]:
    """Demos in, samples out, quarantined with reasons, read back from the dataset itself."""
    from touchwild.formats.dataset import open_dataset

    handle = open_dataset(dataset_dir)
    episodes, table = handle.episodes, handle.quarantine.to_pylist()
    quarantine = [q for q in table if q["kind"] != "skipped"]
    skipped = [q for q in table if q["kind"] == "skipped"]
    reasons = Counter((q["stage"], q["reason"]) for q in quarantine)
    card = (handle.root / "README.md").read_text().splitlines()
    demos_line = next((line.strip("- ") for line in card if line.startswith("- demos:")), "")
    lines = [
        f"ingest: {demos_line}",
        f"  samples out: {sum(episodes['samples'].to_pylist())} in {episodes.num_rows} episodes "
        f"-> {handle.root}",
        f"  quarantine entries: {len(quarantine)}",
    ]
    lines += [f"    [{stage}] {n}x {reason}" for (stage, reason), n in reasons.most_common()]
    lines.append(f"  skipped (not read): {len(skipped)}")
    lines += [f"    {q['reason']}" for q in skipped]
    lines.append(f"  input fingerprint: {handle.input_fingerprint}")
    return lines


def exit_code(dataset_dir: Path) -> int:
    """EXIT_COMPLETE when the quarantine table is empty, else EXIT_QUARANTINED (docs/pipeline.md)."""
    from touchwild.formats.dataset import open_dataset
    from touchwild.pipeline.stage_record import EXIT_COMPLETE, EXIT_QUARANTINED

    return EXIT_QUARANTINED if open_dataset(dataset_dir).quarantine.num_rows else EXIT_COMPLETE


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
@params_option("params", "params file (default: params.yaml at the repo root, if any)")
@click.option("--figures/--no-figures", default=True, help="also draw reports/sync/ figures under --out")
def ingest(raw: Path, out: Path, params: Path | None, figures: bool) -> None:
    """Turn a folder of raw sessions into the dataset, without DVC, and print what happened.

    Exit status: 0 complete, 3 complete with quarantine (anything in the quarantine table,
    skipped files included), 1 failed (no current dataset: the old one, if any, is marked stale).
    """
    params = repo_params(params)
    try:
        run_ingest(raw, out, params, figures)
    except (click.ClickException, click.exceptions.Exit, click.Abort):
        raise
    except Exception as error:  # a stage crashed: one line naming it, not a traceback
        raise click.ClickException(
            f"ingest failed: {type(error).__name__}: {error}; the dataset in {out} is marked stale "
            "(run the failing `touchwild stage ...` alone to see its traceback)"
        ) from error
    for line in summary_lines(Path(out) / "dataset"):
        click.echo(line)
    click.get_current_context().exit(exit_code(Path(out) / "dataset"))
