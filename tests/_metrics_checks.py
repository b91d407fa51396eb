"""What every stage test checks of the metrics file its stage wrote: headline numbers that keep
`dvc metrics show` readable (one flat row per file, at most 120 columns wide with dvc.yaml's
longest path for it); per-session and per-demo detail belongs in the stage's plots CSV."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
COLUMNS = 120


def shown_path(stage: str) -> str:
    """The longest path dvc.yaml gives `stage`'s metrics file (a foreach stage: over its params keys)."""
    spec = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"][stage]
    ((path, _),) = (spec.get("do", spec)["metrics"][0]).items()
    if "foreach" not in spec:
        return path
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    keys = functools.reduce(dict.__getitem__, spec["foreach"].strip("${}").split("."), params)
    return max((path.replace("${key}", key) for key in keys), key=len)


def _cell(value) -> str:
    return f"{round(value, 5)}" if isinstance(value, float) else str(value)


def row_width(path: str, metrics: dict) -> int:
    """Columns of the file's `dvc metrics show` table (dvc draws it with tabulate's plain format)."""
    from tabulate import tabulate

    row = [path, *map(_cell, metrics.values())]
    text = tabulate([row], ["Path", *metrics], tablefmt="plain", disable_numparse=True, missingval="-")
    return max(map(len, text.splitlines()))


def assert_headline(path: Path, stage: str) -> dict:
    """The metrics file at `path`, checked flat and narrow; returns it."""
    metrics = json.loads(Path(path).read_text())
    nested = sorted(k for k, v in metrics.items() if isinstance(v, (dict, list)))
    assert not nested, f"{path}: {nested} hold detail; it belongs in the stage's plots CSV"
    width = row_width(shown_path(stage), metrics)
    assert width <= COLUMNS, f"{path}: its `dvc metrics show` row is {width} columns: {sorted(metrics)}"
    return metrics
