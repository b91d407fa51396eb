"""The stage record: what one module in `pipeline/stages/` declares about its stage.

`dvc.yaml` says where a stage reads and writes; the record says what the stage is: its params
model, the folders it reads, the function that runs it, the code that makes its outputs and what
it writes. The CLI (`touchwild stage <name>`), `touchwild ingest`, the per-session job lists and
the Dagster checks are derived from these records and `dvc.yaml`; nothing else lists the stages.
`tests/pipeline/test_stage_records.py` fails where a record and `dvc.yaml` disagree.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal, TypeVar

import click

from touchwild.formats.params import Params, load_section
from touchwild.formats.session import scan_raw_root

# (session folder, the stage's input folders by name) -> the files its work on that session reads
SessionFiles = Callable[[Path, dict[str, Path]], list[Path]]

# Exit status of `touchwild ingest` and of `touchwild stage <name> --strict` (docs/pipeline.md).
# A stage's `main` may return how many entries it quarantined; without --strict a stage exits 0
# whatever it quarantined, so that `dvc repro` goes on (quarantine is data, not a failure).
EXIT_COMPLETE = 0
EXIT_FAILED = 1
EXIT_QUARANTINED = 3


@dataclass(frozen=True)
class StageRun:
    """What the CLI hands a stage's `main`: its folders, its params and where its reports go."""

    inputs: dict[str, Path]  # input name -> folder (see Stage.inputs)
    out: Path
    params: Params | None
    params_file: Path | None
    metrics: Path | None = None  # metrics JSON for `dvc metrics`
    plots: Path | None = None  # plot CSV for `dvc plots`, for stages with `plots=True`
    figures: Path | None = None  # folder of figures, for stages with `figures=True`
    variant: str | None = None  # the variant to run, for stages with `variants=True`


@dataclass(frozen=True)
class AssetChecks:
    """Checks run on a stage's outputs right after it (Dagster asset checks)."""

    specs: dict[str, tuple[str, str]]  # check name -> (description, failure severity: "error" | "warn")
    run: Callable[
        [list[Path], set[str] | None, Path], dict
    ]  # (outs, sessions or None, params file) -> outcomes
    params: type[Params] | None = None  # the model of their thresholds' section
    section: str | None = None  # that section's key in params.yaml


@dataclass(frozen=True)
class Stage:
    name: str  # the dvc.yaml stage name; the CLI name is the same with "-" for "_"
    help: str  # one line, shown by `touchwild stage --help`
    main: Callable[[StageRun], None]  # runs the stage and prints what it did
    inputs: tuple[str, ...] = ()  # folders it reads, each a `--<name>` option (e.g. "raw", "qr")
    optional_inputs: tuple[str, ...] = ()  # those of `inputs` a run may go without (then None)
    params: type[Params] | None = None  # the model of its params section
    section: str | None = None  # that section's key in params.yaml (default: the stage name)
    code: tuple[str, ...] = ()  # modules whose source makes its outputs (dvc.yaml deps list them)
    outputs: tuple[str, ...] = ("",)  # what it writes, relative to --out ("" = --out itself)
    session_files: SessionFiles | None = None  # per-session stages: the files each session's work reads
    checks: AssetChecks | None = None  # the Dagster asset checks on its outputs
    plots: bool = False  # takes --plots
    figures: bool = False  # takes --figures DIR
    variants: bool = False  # takes --variant NAME (one dvc.yaml foreach entry per variant)
    ingest: Literal["data", "figures"] | None = (
        None  # `touchwild ingest` runs it (figures: not with --no-figures)
    )

    @property
    def cli_name(self) -> str:
        return self.name.replace("_", "-")

    @property
    def params_section(self) -> str:
        return self.section or self.name

    def load_params(self, params_file: Path | None) -> Params | None:
        return load_section(self.params, params_file, self.params_section) if self.params else None

    def session_jobs(self, inputs: dict[str, Path]) -> dict[str, tuple[Path, list[Path]]]:
        """Session id -> (folder, the files its work reads), for every session under inputs["raw"]."""
        return session_jobs(Path(inputs["raw"]), lambda folder: self.session_files(folder, inputs))


T = TypeVar("T")


def variant_entry(entries: dict[str, T], name: str | None, what: str, key: str) -> T:
    """The entry `name` of the params mapping `key` (e.g. "policy.runs"), or an error listing them."""
    if name not in entries:
        raise click.ClickException(f"no {what} {name!r}; params.yaml {key} has {', '.join(entries)}")
    return entries[name]


def params_sections() -> dict[str, type[Params]]:
    """Every params.yaml section a stage record reads (its own or its checks'), with its model."""
    sections: dict[str, type[Params]] = {}
    for record in stage_records().values():
        if record.params:
            sections[record.params_section] = record.params
        if record.checks and record.checks.params:
            sections[record.checks.section] = record.checks.params
    return sections


def session_jobs(raw: Path, files: Callable[[Path], list[Path]]) -> dict[str, tuple[Path, list[Path]]]:
    """Session id (its folder name) -> (folder, files(folder)) for every usable session under `raw`.

    Folders `formats.session.scan_raw_root` rejects (two of one name: both; a name that is not a
    valid id) get no job; the dataset stage lists them in its quarantine table.
    """
    return {sid: (folder, files(folder)) for sid, folder in scan_raw_root(raw).sessions.items()}


@cache
def stage_records() -> dict[str, Stage]:
    """Every stage record, by dvc.yaml name: the `STAGE` of each module in `pipeline/stages/`."""
    from touchwild.pipeline import stages

    records: dict[str, Stage] = {}
    for info in sorted(pkgutil.iter_modules(stages.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{stages.__name__}.{info.name}")
        record = getattr(module, "STAGE", None)
        if not isinstance(record, Stage):
            raise TypeError(f"{module.__file__}: a module in pipeline/stages/ declares `STAGE = Stage(...)`")
        records[record.name] = record
    return records


def stage_record(name: str) -> Stage:
    """The record of stage `name` (dvc.yaml or CLI spelling)."""
    records = stage_records()
    key = name.replace("-", "_")
    if key not in records:
        raise KeyError(f"no stage {name!r}; stages: {', '.join(sorted(records))}")
    return records[key]
