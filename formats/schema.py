"""The processed dataset's tables: samples (one row per aligned sample), episodes, quarantine.

Schemas are checked on write and on read; a mismatch names the file and the column.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from touchwild.formats.pads import TACTILE_TAXELS
from touchwild.formats.preprocess import IMAGE_SIZE

SAMPLES_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("demo_id", pa.string()),
        ("task", pa.string()),
        ("environment", pa.string()),
        ("frame_index", pa.int32()),
        ("image_time_ns", pa.int64()),
        ("tactile_time_ns", pa.int64()),
        ("image_jpeg", pa.binary()),
        ("tactile", pa.list_(pa.float32(), TACTILE_TAXELS)),  # calibrated (24, 32) row-major, [0, 1]
        ("pose", pa.list_(pa.float32(), 7)),  # x, y, z, qx, qy, qz, qw; null without a trajectory
        ("gripper_width", pa.float32()),
        ("tactile_gap", pa.bool_()),  # a pad frame was missing near this sample
    ]
)
REQUIRED_SAMPLE_COLUMNS = [f.name for f in SAMPLES_SCHEMA]

EPISODES_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("demo_id", pa.string()),
        ("task", pa.string()),
        ("environment", pa.string()),
        ("samples", pa.int32()),
        ("video_frames", pa.int32()),
        ("qr_codes", pa.int32()),
        ("qr_residual_p99_ms", pa.float64()),
        ("qr_uncertainty_ms", pa.float64()),
        ("pad_drops_left", pa.int32()),
        ("pad_drops_right", pa.int32()),
        ("tactile_gap_samples", pa.int32()),
        ("has_pose", pa.bool_()),
        ("flags", pa.list_(pa.string())),
    ]
)

QUARANTINE_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("demo_id", pa.string()),  # empty when the whole session is quarantined
        ("stage", pa.string()),
        ("path", pa.string()),
        ("reason", pa.string()),
        ("kind", pa.string()),  # "demo", "session" or "skipped" (a file that is no demo, not read)
    ]
)

IMAGE_SHAPE = (IMAGE_SIZE, IMAGE_SIZE, 3)


class SchemaError(ValueError):
    """A table whose columns do not match the dataset contract."""


def check_schema(table: pa.Table, expected: pa.Schema, where: str | Path) -> pa.Table:
    """Return `table` cast to `expected`'s column order; raise naming any missing or mistyped column."""
    problems = []
    for expected_field in expected:
        if expected_field.name not in table.column_names:
            problems.append(f"missing column {expected_field.name!r}")
            continue
        actual = table.schema.field(expected_field.name).type
        if not actual.equals(expected_field.type):
            problems.append(f"column {expected_field.name!r} is {actual}, expected {expected_field.type}")
    if problems:
        raise SchemaError(
            f"{where}: " + "; ".join(problems) + "; rebuild it with `touchwild ingest` or `dvc repro`"
        )
    extra = [name for name in table.column_names if name not in expected.names]
    return table.select(expected.names + extra)
