"""The dataset handle: `<out>/dataset/` opened and checked (episodes, quarantine, samples files).

A contract of the ground floor (no torch): stages, tools and the training readers
(`touchwild.models.reader`) open the dataset through :func:`open_dataset`, select and split its
episodes by key (:func:`episode_key`, "session/demo"; :func:`split_demos`: whole demos to
train, val and test) and read one episode's rows.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from touchwild.formats.schema import (
    EPISODES_SCHEMA,
    QUARANTINE_SCHEMA,
    SAMPLES_SCHEMA,
    SchemaError,
    check_schema,
)

EPISODES_TABLE = "episodes.parquet"
QUARANTINE_TABLE = "quarantine.parquet"
CARD_FILE = "README.md"
STALE_FILE = "STALE.txt"  # present while a run that will replace the dataset has not finished
INPUT_FINGERPRINT_KEY = b"touchwild.input_fingerprint"  # episodes.parquet metadata: what it was built from


class StaleDatasetError(RuntimeError):
    """A dataset folder that a run began to replace and did not finish (it no longer matches its inputs)."""


class StaleMarkError(RuntimeError):
    """A dataset folder that could not be marked stale (read-only): no run may replace it."""


def mark_stale(root: Path, reason: str) -> bool:
    """Mark the dataset folder `root` stale (a `STALE.txt` and a banner atop its card) before a run
    that will replace it; the run's new folder carries neither. False when there is no dataset;
    StaleMarkError when it cannot be marked (it would still open as current)."""
    from touchwild.formats.atomic import atomic_write_text

    root = Path(root)
    if not (root / EPISODES_TABLE).is_file():
        return False
    card = root / CARD_FILE
    try:
        atomic_write_text(root / STALE_FILE, reason.rstrip() + "\n")
        text = card.read_text() if card.is_file() else ""
        if not text.startswith("> **STALE**"):
            atomic_write_text(card, f"> **STALE**: {reason.strip()}\n\n{text}")
    except OSError as error:
        raise StaleMarkError(
            f"{root}: the existing dataset could not be marked stale ({type(error).__name__}: "
            f"{error.strerror or error}), so it would still open as current while a run replaced it; "
            "make the folder writable, or give another output folder"
        ) from error
    return True


def episode_key(session_id: str, demo_id: str) -> str:
    return f"{session_id}/{demo_id}"


@dataclass(frozen=True)
class DatasetHandle:
    """An opened, schema-checked dataset folder."""

    root: Path
    episodes: pa.Table  # EPISODES_SCHEMA (+ file, ...), one row per demo
    quarantine: pa.Table  # QUARANTINE_SCHEMA

    @property
    def input_fingerprint(self) -> str:
        """sha256 of everything the dataset was built from (see its card), "" for an older dataset."""
        return (self.episodes.schema.metadata or {}).get(INPUT_FINGERPRINT_KEY, b"").decode()

    @property
    def keys(self) -> list[str]:
        sessions, demos = self.episodes["session_id"].to_pylist(), self.episodes["demo_id"].to_pylist()
        return [episode_key(s, d) for s, d in zip(sessions, demos)]

    def select(
        self,
        tasks: Sequence[str] | None = None,
        exclude_tasks: Sequence[str] = (),
        keys: Sequence[str] | None = None,
    ) -> list[str]:
        """Episode keys ("session/demo") with a task in `tasks` (all when None), not in
        `exclude_tasks`, within `keys`."""
        wanted = set(keys) if keys is not None else None
        return [
            key
            for key, task in zip(self.keys, self.episodes["task"].to_pylist())
            if (tasks is None or task in tasks)
            and task not in exclude_tasks
            and (wanted is None or key in wanted)
        ]

    def files(self, keys: Sequence[str] | None = None) -> list[Path]:
        """Samples files of the episodes `keys` (all when None), in key order."""
        by_key = dict(zip(self.keys, self.episodes["file"].to_pylist()))
        return [self.root / by_key[k] for k in (keys if keys is not None else self.keys)]

    def episode(self, key: str, columns: Sequence[str] | None = None) -> pa.Table:
        """One episode's rows in frame order."""
        (path,) = self.files([key])
        return pq.read_table(path, columns=list(columns) if columns else None).sort_by("frame_index")


@dataclass(frozen=True)
class DemoSplit:
    """Episode keys by split; no demo's frames on two sides."""

    train: list[str]
    val: list[str]
    test: list[str]


def _unit(key: str, seed: int) -> float:
    """A stable draw in [0, 1) for one episode key: its split never moves when others come or go."""
    return int.from_bytes(hashlib.sha256(f"{seed}/{key}".encode()).digest()[:8], "big") / 2**64


def split_demos(
    keys: Sequence[str], val_fraction: float, test_fraction: float = 0.0, seed: int = 42
) -> DemoSplit:
    """Whole demos to train, val and test. Each key's side follows from (seed, key) alone, so the test
    split stays fixed across variants that select fewer demos, and as recordings are added. With
    two or more keys, a non-zero fraction gets at least one demo and training keeps at least one."""
    if not (0 <= val_fraction < 1 and 0 <= test_fraction < 1 and val_fraction + test_fraction < 1):
        raise ValueError(f"split fractions val={val_fraction}, test={test_fraction}: each in [0, 1), sum < 1")
    draws = {k: _unit(k, seed) for k in keys}
    ranked = sorted(keys, key=draws.__getitem__)
    test = [k for k in ranked if draws[k] < test_fraction]
    val = [k for k in ranked if test_fraction <= draws[k] < test_fraction + val_fraction]
    if len(keys) >= 2:
        test = test or ([ranked[0]] if test_fraction > 0 else [])
        val = val or ([next(k for k in ranked if k not in test)] if val_fraction > 0 else [])
        while len(test) + len(val) >= len(keys):  # training keeps at least one demo
            (val if val else test).pop()
    held = set(test) | set(val)
    return DemoSplit(sorted(k for k in keys if k not in held), sorted(val), sorted(test))


def open_dataset(root: Path, allow_stale: bool = False) -> DatasetHandle:
    """Open `<out>/dataset/` (or `<out>/` holding it); raise naming the file if anything is off,
    and StaleDatasetError if a run that was replacing it did not finish (unless `allow_stale`)."""
    root = Path(root)
    if not (root / EPISODES_TABLE).is_file() and (root / "dataset" / EPISODES_TABLE).is_file():
        root = root / "dataset"
    if not (root / EPISODES_TABLE).is_file():
        raise FileNotFoundError(
            f"{root / EPISODES_TABLE}: not found; build the dataset with "
            "`touchwild ingest` or `dvc repro dataset`"
        )
    if (root / STALE_FILE).is_file() and not allow_stale:
        raise StaleDatasetError(
            f"{root}: stale, {(root / STALE_FILE).read_text().strip()}; re-run that command "
            "(`touchwild ingest` or `dvc repro dataset`) to completion"
        )
    episodes = check_schema(pq.read_table(root / EPISODES_TABLE), EPISODES_SCHEMA, root / EPISODES_TABLE)
    quarantine = check_schema(
        pq.read_table(root / QUARANTINE_TABLE), QUARANTINE_SCHEMA, root / QUARANTINE_TABLE
    )
    if "file" not in episodes.column_names:
        raise SchemaError(
            f"{root / EPISODES_TABLE}: no `file` column; rebuild it with `touchwild ingest` or `dvc repro`"
        )
    for path, rows in zip(episodes["file"].to_pylist(), episodes["samples"].to_pylist()):
        full = root / path
        if not full.is_file():
            raise FileNotFoundError(
                f"{full}: listed in {root / EPISODES_TABLE} but missing; rebuild the dataset"
            )
        meta = pq.ParquetFile(full).metadata
        check_schema(meta.schema.to_arrow_schema().empty_table(), SAMPLES_SCHEMA, full)
        if meta.num_rows != rows:
            raise SchemaError(
                f"{full}: {meta.num_rows} rows, {EPISODES_TABLE} says {rows}; rebuild the dataset"
            )
    return DatasetHandle(root, episodes, quarantine)
