"""Per-sensor tactile calibration: a per-taxel baseline per session, one fixed scale per sensor.

The scale (counts above baseline that read 1.0) comes from a per-sensor calibration file
`<raw root>/calibration/<sensor_id>.json` (`{"scale_counts": ..., "deadband_counts": ...}`) when
one exists, else from params (`dataset.calibration.sensor_scale_counts[<id>]`, else the default).
The baseline is the per-taxel median of the session's quietest pad frames (no contact), so a
pad that warmed up or was remounted between sessions still reads zero at rest. Absolute force is
kept: nothing is normalised per frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from touchwild.formats.preprocess import PadCalibration, fit_baseline
from touchwild.formats.session import check_id
from touchwild.pipeline.dataset.config import CalibrationParams

CALIBRATION_DIR = "calibration"


@dataclass(frozen=True)
class SensorScale:
    scale_counts: float
    deadband_counts: float
    source: str  # the file it came from, or "params"


def calibration_file(raw_root: Path, sensor_id: str) -> Path:
    """`<raw root>/calibration/<sensor_id>.json`; the id is checked first, so it cannot leave that folder."""
    return Path(raw_root) / CALIBRATION_DIR / f"{check_id(sensor_id, 'sensor id')}.json"


def sensor_scale(raw_root: Path, sensor_id: str, params: CalibrationParams) -> SensorScale:
    """The sensor's fixed scale: its calibration file if present, else params."""
    path = calibration_file(raw_root, sensor_id)
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            return SensorScale(
                float(data["scale_counts"]),
                float(data.get("deadband_counts", params.deadband_counts)),
                str(path),
            )
        except (ValueError, KeyError, TypeError) as error:
            raise ValueError(
                f"{path}: expected JSON with a numeric `scale_counts` ({error}); fix or remove the file"
            ) from error
    scale = params.sensor_scale_counts.get(sensor_id, params.scale_counts)
    return SensorScale(float(scale), params.deadband_counts, "params")


def fit_pad(raw_root: Path, sensor_id: str, frames: np.ndarray, params: CalibrationParams) -> PadCalibration:
    """(N, 12, 32) counts of one pad over a session -> its calibration for that session."""
    if len(frames) == 0:
        raise ValueError(f"sensor {sensor_id}: no pad frames to fit a baseline from; check its tactile CSV")
    scale = sensor_scale(raw_root, sensor_id, params)
    baseline = fit_baseline(frames, params.quiet_share)  # (12, 32)
    return PadCalibration(sensor_id, baseline, scale.scale_counts, scale.deadband_counts)


def merge_sensor_records(records: list[dict]) -> dict[str, dict]:
    """Per-session calibration records -> one document per sensor for `calibration/<id>.json`.

    Each document is loadable by `PadCalibration.from_dict` (its top-level baseline is the
    latest session's, for live use) and lists every session's baseline under `sessions`.
    """
    by_sensor: dict[str, dict] = {}
    for record in sorted(records, key=lambda r: r["session_id"]):
        doc = by_sensor.setdefault(record["sensor_id"], {"sensor_id": record["sensor_id"], "sessions": {}})
        doc.update({k: record[k] for k in ("baseline", "scale_counts", "deadband_counts", "scale_source")})
        doc["sessions"][record["session_id"]] = {"baseline": record["baseline"], "side": record["side"]}
    return by_sensor
