"""A stage's metrics file (what `dvc metrics show` reads): JSON, written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path

from touchwild.formats.atomic import atomic_write_text


def _clean(value):
    """NaN and infinities are not JSON: they become null."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_metrics(path: Path | None, metrics: dict) -> None:
    if path is not None:
        atomic_write_text(Path(path), json.dumps(_clean(metrics), indent=2, sort_keys=True) + "\n")
