"""What qr_decode and align wrote for one session, read in one place.

The files and their schemas are the contract of `touchwild.formats.stage_files` (clock.json,
pads.json, pairs.parquet); their quarantine lists are read with `touchwild.formats.quarantine`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from touchwild.formats.stage_files import PAIRS_SCHEMA


class UpstreamError(ValueError):
    """An upstream stage's output that does not follow its contract."""


@dataclass(frozen=True)
class Pairs:
    """One demo's samples as align paired them, sorted by frame index."""

    frame_index: np.ndarray  # (N,) int32
    image_time_ns: np.ndarray  # (N,) int64
    tactile_time_ns: np.ndarray  # (N,) int64
    left_row: np.ndarray  # (N,) int32 rows of read_tactile_csv(tactile_left.csv)
    right_row: np.ndarray  # (N,) int32
    tactile_gap: np.ndarray  # (N,) bool

    def __len__(self) -> int:
        return len(self.frame_index)

    def from_frame(self, first_frame: int) -> Pairs:
        """The rows whose frame index is at least `first_frame`."""
        keep = self.frame_index >= first_frame
        return Pairs(*(getattr(self, name)[keep] for name in self.__dataclass_fields__))


def read_pairs(path: Path) -> Pairs:
    table = pq.read_table(path)
    missing = [f.name for f in PAIRS_SCHEMA if f.name not in table.column_names]
    if missing:
        raise UpstreamError(f"{path}: pairs table lacks {missing}; re-run `touchwild stage align`")
    table = table.sort_by("frame_index")
    column = lambda name, dtype: table.column(name).to_numpy(zero_copy_only=False).astype(dtype)
    return Pairs(
        column("frame_index", np.int32),
        column("image_time_ns", np.int64),
        column("tactile_time_ns", np.int64),
        column("left_row", np.int32),
        column("right_row", np.int32),
        column("tactile_gap", bool),
    )


def read_json(path: Path) -> dict | list | None:
    """A JSON file's content, or None when it is absent."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        return None
    except ValueError as error:
        raise UpstreamError(f"{path}: not valid JSON ({error}); re-run the stage that wrote it") from error


def lead_in_end_frame(clock: dict | None, margin_s: float) -> int:
    """First frame of the demonstration proper: after the last frame showing a QR code, plus a
    margin while the screen leaves the view; 0 when no lead-in was seen."""
    clock = clock or {}
    end = int(clock.get("lead_in_end_frame") or 0)
    return end + int(round(margin_s * float(clock.get("fps") or 0.0))) if end > 0 else 0


def clock_summary(clock: dict | None) -> dict:
    """Sync quality of one demo's QR clock fit (qr_decode's clock.json): codes read, residual p99,
    uncertainty, drift."""
    clock = clock or {}
    return {
        "qr_codes": int(clock.get("codes_read") or 0),
        "qr_residual_p99_ms": _float(clock.get("residual_p99_ms")),
        "qr_uncertainty_ms": _float(clock.get("uncertainty_ms")),
        "qr_drift_ppm": _float(clock.get("drift_ppm")),
    }


def pad_summary(pads: dict | None, align_done: dict | None, demo_id: str, side: str) -> dict:
    """One pad's drops during the demo (align's per-demo metrics; else the session's) and clock fit
    residual."""
    pad = (pads or {}).get(side) or {}
    per_demo = ((align_done or {}).get("metrics") or {}).get("per_demo", {}).get(demo_id, {})
    drops = per_demo.get(f"drops_{side}", pad.get("drops"))
    return {"drops": int(drops or 0), "residual_p99_ms": _float(pad.get("residual_p99_ms"))}


def _float(value) -> float:
    return float(value) if value is not None else float("nan")
