"""A stage's reports for DVC, written atomically: its metrics file (`dvc metrics show`), JSON of a
few flat headline numbers, and its detail as a CSV of rows (`dvc plots`)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from touchwild.formats.atomic import atomic_write_text


def _clean(value):
    """NaN and infinities are not JSON: they become null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def write_metrics(path: Path | None, metrics: dict) -> None:
    """Write `metrics` (name -> number or short text); a nested value is refused: `dvc metrics show`
    puts every key of every file in one table, so per-session or per-demo detail goes to `write_rows`."""
    nested = sorted(k for k, v in metrics.items() if isinstance(v, (dict, list, tuple)))
    if nested:
        raise ValueError(
            f"{path}: metrics {nested} are not single values; write their detail with write_rows"
        )
    if path is not None:
        flat = {str(k): _clean(v) for k, v in metrics.items()}
        atomic_write_text(Path(path), json.dumps(flat, indent=2, sort_keys=True) + "\n")


def write_rows(path: Path | None, rows: list[dict]) -> None:
    """Write `rows` as CSV: a column per key any row has (first-seen order), blank where a row lacks it."""
    if path is None:
        return
    columns = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: _clean(v) for k, v in row.items()} for row in rows)
    atomic_write_text(Path(path), buffer.getvalue())
