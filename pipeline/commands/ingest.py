"""`touchwild ingest --raw DIR --out DIR`: qr_decode, align and dataset on any folder of sessions, no DVC.

It runs the very stage commands `dvc.yaml` runs for the stages whose record says `ingest="data"`
(qr_decode, align, dataset) and, for the figures, `ingest="figures"` (sync_report), with every
project path moved under `--out`: `qr/`, `align/`, `dataset/`, `dataset_cache/`, `reports/sync/`
and `metrics/`. Per-session caching works the same, so a second ingest of a grown folder only
processes the new sessions. The commands come from the `dvc.yaml` the installed package carries
(`packaged_dvc_file`), not from the working folder: ingest runs from any folder, DVC project or not.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click

from touchwild.pipeline.commands.options import params_option, repo_params

RAW_ROOT = "data/raw"  # the raw root in dvc.yaml's commands
DVC_FILE = "dvc.yaml"  # setup.py's build_py puts the checkout's copy inside touchwild.pipeline


def packaged_dvc_file() -> Path:
    """The project's dvc.yaml as installed: inside `touchwild.pipeline` (a wheel), else at the root
    of the checkout that an editable install runs from (beside the `pipeline/` folder)."""
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / DVC_FILE, package.parent / DVC_FILE):
        if candidate.is_file():
            return candidate
    raise click.ClickException(
        f"this install of touchwild carries no {DVC_FILE} (looked in {package} and {package.parent}); "
        "reinstall it from the checkout (`pip install -e .` or a wheel built there)"
    )


def packaged_commands() -> dict[str, str]:
    """Stage name -> its `cmd` in the packaged dvc.yaml (templated stages, foreach ones, left out)."""
    import yaml

    stages = yaml.safe_load(packaged_dvc_file().read_text())["stages"]
    plain = {name: s.get("cmd") for name, s in stages.items()}
    return {name: cmd for name, cmd in plain.items() if isinstance(cmd, str) and "${" not in cmd}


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

    from touchwild.pipeline.stage_record import stage_records

    wanted = {"data", "figures"} if figures else {"data"}
    joining = [name for name, record in stage_records().items() if record.ingest in wanted]
    cmds = packaged_commands()
    missing = [name for name in joining if name not in cmds]
    if missing:
        raise click.ClickException(f"{packaged_dvc_file()}: no plain `cmd` for stage(s) {', '.join(missing)}")
    commands = []
    for name in (n for n in cmds if n in joining):
        args = shlex.split(cmds[name])[2:]  # after `touchwild stage`
        if params is None and "--params" in args:  # the stage's defaults
            del args[args.index("--params") : args.index("--params") + 2]
        commands.append([_rebase(a, Path(raw), Path(out), params) for a in args])
    return commands


def run_ingest(raw: Path, out: Path, params: Path | None, figures: bool = True) -> None:
    """Run the stages into `out`; the dataset there is marked stale first, so a run that does not
    finish (killed, failed) never leaves one that looks current (`formats.dataset.mark_stale`).
    A dataset that cannot be marked is not run over; a stage that crashes ends in one line."""
    from touchwild.formats.dataset import StaleMarkError, mark_stale
    from touchwild.pipeline.commands.stage import stage

    dataset_dir = Path(out) / "dataset"
    try:
        mark_stale(dataset_dir, f"`touchwild ingest --raw {raw} --out {out}` began and has not finished")
    except StaleMarkError as error:
        raise click.ClickException(f"ingest did not start: {error}") from error
    try:
        for args in stage_commands(Path(raw), Path(out), params, figures):
            click.echo(f"== touchwild stage {args[0]}")
            stage.main(args, prog_name="touchwild stage", standalone_mode=False)
    except (click.ClickException, click.exceptions.Exit, click.Abort):
        raise
    except Exception as error:  # a stage crashed: one line naming it, not a traceback
        raise click.ClickException(
            f"ingest failed: {type(error).__name__}: {error}; {_left_behind(dataset_dir)} "
            "(run the failing `touchwild stage ...` alone to see its traceback)"
        ) from error


def _left_behind(dataset_dir: Path) -> str:
    """What a failed ingest left in `dataset_dir`, in words."""
    from touchwild.formats.dataset import EPISODES_TABLE, STALE_FILE

    if (dataset_dir / STALE_FILE).is_file():
        return f"the old dataset in {dataset_dir} is marked stale"
    if (dataset_dir / EPISODES_TABLE).is_file():
        return f"the dataset in {dataset_dir} was written before the failure"
    return f"no dataset was written to {dataset_dir}"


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
    skipped files included), 1 failed (the old dataset, if any, is marked stale; one that cannot be
    marked is left alone and nothing runs).
    """
    params = repo_params(params)
    run_ingest(raw, out, params, figures)
    for line in summary_lines(Path(out) / "dataset"):
        click.echo(line)
    click.get_current_context().exit(exit_code(Path(out) / "dataset"))
