"""`touchwild bench repro`: the wall time of a `dvc repro`, per stage, against the chain's budget.

Runs `dvc repro` (extra arguments passed through) in the project as the Dagster assets do
(`dvc_run.stream_lines`), echoing its output and writing it to a log whose lines start with the
epoch second they were read at (a progress bar: its last state); or reads such a log
(`--from-log`). A stage's time runs from its "Running stage" line to the next line naming a stage
(or the end of the run), so it includes DVC's own hashing and caching of that stage. Prints one
row per stage name (`evaluate@a`, `evaluate@b` -> `evaluate`), the total, and the total against
`--budget-min` (the evaluation issue's 40 minutes for the default chain from an empty clone).
"""

from __future__ import annotations

import re
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import click

from touchwild.pipeline.dvc_run import stream_lines

STAGE_LINE = re.compile(r"(Running stage|Stage) '([^']+)'")  # a run starts; or one is skipped or restored


@dataclass(frozen=True)
class StageTime:
    name: str  # as dvc names it: `policy@test_tube_collection-vision_only`
    seconds: float

    @property
    def group(self) -> str:
        return self.name.split("@", 1)[0]


def stage_times(log: list[tuple[float, str]]) -> list[StageTime]:
    """(epoch seconds, line) in order -> each stage that ran, timed to the next line naming a stage
    (one that runs, is skipped as unchanged or is restored from the run cache) or the last line."""
    marks = [
        (t, m.group(1) == "Running stage", m.group(2)) for t, line in log if (m := STAGE_LINE.search(line))
    ]
    ends = [t for t, _, _ in marks[1:]] + [log[-1][0]] if marks else []
    return [StageTime(name, end - start) for (start, ran, name), end in zip(marks, ends, strict=True) if ran]


def read_log(path: Path) -> list[tuple[float, str]]:
    """A log this command wrote (`<epoch seconds> <line>`); lines without a time are left out."""
    log = []
    for number, raw in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        stamp, _, line = raw.partition(" ")
        try:
            log.append((float(stamp), line))
        except ValueError:
            if raw.strip():
                click.echo(f"{path}:{number}: no epoch-second prefix, left out: {raw[:60]!r}", err=True)
    return log


def run_logged(args: list[str], cwd: Path, log_path: Path) -> tuple[int, list[tuple[float, str]]]:
    """Run `dvc repro ARGS` in `cwd` (through `dvc_run.stream_lines`), echoing and logging each line
    with the time it was read."""
    command = [sys.executable, "-m", "dvc", "repro", *args]
    log: list[tuple[float, str]] = []
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("w") as out:

        def record(line: str) -> None:
            stamp = time.time()
            click.echo(line)
            out.write(f"{stamp:.3f} {line}\n")
            out.flush()
            log.append((stamp, line))

        record(f"$ {' '.join(command[2:])}")
        returncode, _ = stream_lines(command, cwd, record)
    return returncode, log


def table(times: list[StageTime], budget_min: float) -> list[str]:
    groups: dict[str, list[float]] = defaultdict(list)
    for stage in times:
        groups[stage.group].append(stage.seconds)
    width = max([len(g) for g in groups] + [len("total")])
    rows = [f"  {'stage':<{width}}  stages  minutes  mean s   max s"]
    for group, seconds in groups.items():
        rows.append(
            f"  {group:<{width}}  {len(seconds):>6}  {sum(seconds) / 60:>7.1f}  "
            f"{sum(seconds) / len(seconds):>6.0f}  {max(seconds):>6.0f}"
        )
    total = sum(stage.seconds for stage in times) / 60
    rows.append(f"  {'total':<{width}}  {len(times):>6}  {total:>7.1f}")
    verdict = "PASS" if total <= budget_min else "FAIL"
    rows.append(
        f"  {verdict}  {total:.1f} min against the {budget_min:g}-min budget = {total / budget_min:.2f}x"
    )
    return rows


@click.command(context_settings={"ignore_unknown_options": True})
@click.option("--project", type=click.Path(file_okay=False, path_type=Path), default=".", show_default=True)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="where the timed log goes (default: <project>/out/bench/repro.log)",
)
@click.option(
    "--from-log",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="time the stages of a log this command wrote before, instead of running dvc",
)
@click.option(
    "--budget-min",
    type=float,
    default=40.0,
    show_default=True,
    help="the default chain's budget from an empty clone on 2 cores",
)
@click.argument("dvc_args", nargs=-1, type=click.UNPROCESSED)
def repro(project: Path, log_path: Path | None, from_log: Path | None, budget_min: float, dvc_args) -> None:
    """Time `dvc repro [DVC_ARGS]` per stage (for the empty-clone figure, run it in a fresh clone)."""
    returncode = 0
    if from_log is not None:
        log = read_log(from_log)
    else:
        log_path = log_path or project / "out" / "bench" / "repro.log"
        returncode, log = run_logged(list(dvc_args), project, log_path)
        click.echo(f"timed log: {log_path}")
    times = stage_times(log)
    if not times:
        raise click.ClickException("no stage ran (every stage was up to date, or dvc failed first)")
    click.echo("\n".join(table(times, budget_min)))
    if returncode:
        raise click.ClickException(f"dvc repro exited with {returncode}: the times above stop at its failure")
