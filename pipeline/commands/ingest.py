"""`touchwild ingest --raw DIR --out DIR`: qr_decode, align and dataset on any folder of sessions, no DVC.

It runs the very stage commands `dvc.yaml` runs (`touchwild stage qr-decode|align|dataset`,
then `sync-report` for the figures), with outputs under `--out`: `qr/`, `align/`, `dataset/`,
`dataset_cache/`, `reports/sync/` and `metrics/`. Per-session caching works the same, so a
second ingest of a grown folder only processes the new sessions.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click

from touchwild.pipeline.tracking import repo_root


def stage_commands(raw: Path, out: Path, params: Path | None, figures: bool) -> list[list[str]]:
    """The stage command lines of one ingest, in order (arguments of `touchwild stage`)."""
    p = ["--params", str(params)] if params else []
    m = out / "metrics"
    commands = [
        ["qr-decode", "--raw", str(raw), "--out", str(out / "qr"), *p, "--metrics", str(m / "qr_decode.json")],
        ["align", "--raw", str(raw), "--qr", str(out / "qr"), "--out", str(out / "align"), *p, "--metrics", str(m / "align.json")],
        ["dataset", "--raw", str(raw), "--align", str(out / "align"), "--qr", str(out / "qr"), "--out", str(out), *p,
         "--metrics", str(m / "dataset.json")],
    ]
    if figures:
        commands.append(["sync-report", "--raw", str(raw), "--qr", str(out / "qr"), "--align", str(out / "align"),
                         "--dataset", str(out / "dataset"), "--out", str(out / "reports" / "sync"), *p, "--metrics", str(m / "sync_report.json")])
    return commands


def run_ingest(raw: Path, out: Path, params: Path | None, figures: bool = True) -> None:
    from touchwild.pipeline.commands.stage import stage

    for args in stage_commands(Path(raw), Path(out), params, figures):
        click.echo(f"== touchwild stage {args[0]}")
        stage.main(args, prog_name="touchwild stage", standalone_mode=False)


def summary_lines(dataset_dir: Path) -> list[str]:
    """Demos in, samples out, quarantined with reasons, read back from the dataset itself."""
    from touchwild.pipeline.dataset.handle import open_dataset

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
@click.option("--raw", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True, help="folder of sessions (any depth)")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="where qr/, align/, dataset/ ... go")
@click.option("--params", "params", type=click.Path(path_type=Path, dir_okay=False, exists=True), default=None,
              help="params file (default: params.yaml at the repo root, if any)")
@click.option("--figures/--no-figures", default=True, help="also draw reports/sync/ figures under --out")
def ingest(raw: Path, out: Path, params: Path | None, figures: bool) -> None:
    """Turn a folder of raw sessions into the dataset, without DVC, and print what happened."""
    if params is None and (repo_root() / "params.yaml").is_file():
        params = repo_root() / "params.yaml"
    run_ingest(raw, out, params, figures)
    for line in summary_lines(Path(out) / "dataset"):
        click.echo(line)
