"""The dataset handle: `<out>/dataset/` opened and checked (episodes, quarantine, samples files).

A contract of the ground floor (no torch): stages, tools and the training readers
(`touchwild.models.reader`) open the dataset through :func:`open_dataset`, select and split its
episodes by key (:func:`episode_key`, "session/demo") and read one episode's rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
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


def episode_key(session_id: str, demo_id: str) -> str:
    return f"{session_id}/{demo_id}"


@dataclass(frozen=True)
class DatasetHandle:
    """An opened, schema-checked dataset folder."""

    root: Path
    episodes: pa.Table  # EPISODES_SCHEMA (+ file, ...), one row per demo
    quarantine: pa.Table  # QUARANTINE_SCHEMA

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

    def split(self, keys: Sequence[str], val_fraction: float, seed: int = 42) -> tuple[list[str], list[str]]:
        """(train, val) by episode, so no demo's frames land on both sides."""
        order = np.random.default_rng(seed).permutation(len(keys))
        n_val = int(round(len(keys) * val_fraction)) if len(keys) > 1 else 0
        val = sorted(keys[i] for i in order[:n_val])
        return sorted(set(keys) - set(val)), val

    def files(self, keys: Sequence[str] | None = None) -> list[Path]:
        """Samples files of the episodes `keys` (all when None), in key order."""
        by_key = dict(zip(self.keys, self.episodes["file"].to_pylist()))
        return [self.root / by_key[k] for k in (keys if keys is not None else self.keys)]

    def episode(self, key: str, columns: Sequence[str] | None = None) -> pa.Table:
        """One episode's rows in frame order."""
        (path,) = self.files([key])
        return pq.read_table(path, columns=list(columns) if columns else None).sort_by("frame_index")


def open_dataset(root: Path) -> DatasetHandle:
    """Open `<out>/dataset/` (or `<out>/` holding it); raise naming the file if anything is off."""
    root = Path(root)
    if not (root / EPISODES_TABLE).is_file() and (root / "dataset" / EPISODES_TABLE).is_file():
        root = root / "dataset"
    if not (root / EPISODES_TABLE).is_file():
        raise FileNotFoundError(
            f"{root / EPISODES_TABLE}: not found; build the dataset with "
            "`touchwild ingest` or `dvc repro dataset`"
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
