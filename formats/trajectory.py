"""`trajectory.csv`: per video frame camera pose (UMI's camera_trajectory.csv) plus gripper width.

One file per session; rows carry the demo they belong to in `demo_id` (UMI writes one file per
video; a session folder holds several videos, so the column keeps them apart).

Reading is tolerant and counted, row by row: a row with a field that does not parse as its type,
a wrong number of fields, or a pose or width that is not finite (NaN from a SLAM failure) is
dropped and counted per demo (:class:`TrajectoryReadReport`); only the frames of those rows lose
their pose. A file without the columns or not readable as CSV at all raises.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from touchwild.formats.atomic import atomic_path

POSE_COLUMNS = ["x", "y", "z", "q_x", "q_y", "q_z", "q_w"]
TRAJECTORY_COLUMNS = [
    "demo_id",
    "frame_idx",
    "timestamp",
    "state",
    "is_lost",
    "is_keyframe",
    *POSE_COLUMNS,
    "gripper_width",
]
_TYPES = {
    "demo_id": pa.string(),
    "frame_idx": pa.int32(),
    "timestamp": pa.float64(),
    "state": pa.int32(),
    "is_lost": pa.bool_(),
    "is_keyframe": pa.bool_(),
    "gripper_width": pa.float32(),
    **{c: pa.float64() for c in POSE_COLUMNS},
}


class TrajectoryFormatError(ValueError):
    """A trajectory.csv that cannot be read."""


def write_trajectory(path: Path, table: pa.Table) -> None:
    """Write rows with TRAJECTORY_COLUMNS atomically."""
    missing = set(TRAJECTORY_COLUMNS) - set(table.column_names)
    if missing:
        raise TrajectoryFormatError(f"{path}: rows lack columns {sorted(missing)}")
    with atomic_path(Path(path)) as tmp:
        pacsv.write_csv(table.select(TRAJECTORY_COLUMNS), tmp)


@dataclass
class TrajectoryReadReport:
    """Rows dropped while reading, per demo id ("" where even the demo id was unreadable)."""

    path: str
    rows_in_file: int = 0
    bad_rows: Counter = field(default_factory=Counter)  # demo id -> rows dropped
    examples: list[str] = field(default_factory=list)  # the first few problems, each with its line

    def note(self, demo_id: str) -> str | None:
        """One line for a demo's episode, or None when none of its rows was dropped."""
        n = self.bad_rows.get(demo_id, 0)
        if not n:
            return None
        return f"{self.path}: {n} malformed rows of this demo dropped ({'; '.join(self.examples)})"


_NUMBER = r"^\s*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\s*$"
_PATTERNS = {
    pa.int32(): r"^\s*[+-]?[0-9]{1,9}\s*$",
    pa.float64(): _NUMBER,  # finite numbers only: NaN and inf poses are bad rows
    pa.float32(): _NUMBER,
    pa.bool_(): r"^\s*(?i:true|false|1|0)\s*$",
    pa.string(): r"\S",
}
_EXAMPLES = 3


def read_trajectory(path: Path) -> pa.Table:
    """Read and type-check a trajectory (bad rows dropped: see :func:`read_trajectory_report`)."""
    return read_trajectory_report(path)[0]


def read_trajectory_report(path: Path) -> tuple[pa.Table, TrajectoryReadReport]:
    """(typed table of the good rows, what was dropped); raises naming the file when the file
    cannot be read as CSV or lacks columns."""
    path = Path(path)
    report = TrajectoryReadReport(str(path))

    def ragged(row) -> str:  # a row with too few or too many fields
        report.bad_rows[row.text.split(",", 1)[0].strip().strip('"')] += 1
        _example(report, f"line {row.number}: {row.actual_columns} fields, expected {row.expected_columns}")
        return "skip"

    try:
        text = pacsv.read_csv(
            path,
            parse_options=pacsv.ParseOptions(invalid_row_handler=ragged),
            convert_options=pacsv.ConvertOptions(
                column_types={name: pa.string() for name in _TYPES}, strings_can_be_null=False
            ),
        )
    except (pa.ArrowInvalid, OSError) as error:
        raise TrajectoryFormatError(
            f"{path}: unreadable ({error}); re-export it from SLAM or mocap"
        ) from error
    missing = set(TRAJECTORY_COLUMNS) - set(text.column_names)
    if missing:
        raise TrajectoryFormatError(
            f"{path}: missing columns {sorted(missing)}; expected {TRAJECTORY_COLUMNS}"
        )
    report.rows_in_file = text.num_rows + sum(report.bad_rows.values())
    good = np.ones(text.num_rows, bool)
    for name in TRAJECTORY_COLUMNS:
        ok = pc.match_substring_regex(text.column(name), _PATTERNS[_TYPES[name]]).to_numpy(
            zero_copy_only=False
        )
        for row in np.flatnonzero(good & ~ok)[:_EXAMPLES]:
            _example(report, f"row {row + 1}: {name} = {text.column(name)[row].as_py()!r}")
        good &= ok
    demo_ids = text.column("demo_id").to_numpy(zero_copy_only=False)
    report.bad_rows.update(str(d).strip() for d in demo_ids[~good])
    rows = text.filter(pa.array(good))
    columns = {
        name: pc.cast(pc.utf8_trim_whitespace(rows.column(name)), _TYPES[name])
        if name != "demo_id"
        else rows.column(name)
        for name in text.column_names
        if name in _TYPES
    }
    columns.update({name: rows.column(name) for name in text.column_names if name not in _TYPES})
    return pa.table({name: columns[name] for name in text.column_names}), report


def _example(report: TrajectoryReadReport, text: str) -> None:
    if len(report.examples) < _EXAMPLES:
        report.examples.append(text)


def demo_poses(table: pa.Table, demo_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(frame_idx (N,), pose (N, 7) xyz+quat, gripper_width (N,), valid (N,)) of one demo."""
    rows = table.filter(pc.equal(table.column("demo_id"), demo_id))
    frames = rows.column("frame_idx").to_numpy()
    pose = (
        np.stack([rows.column(c).to_numpy() for c in POSE_COLUMNS], axis=1) if len(rows) else np.zeros((0, 7))
    )
    width = rows.column("gripper_width").to_numpy(zero_copy_only=False)
    valid = ~rows.column("is_lost").to_numpy(zero_copy_only=False)
    valid &= np.isfinite(pose).all(axis=1) & np.isfinite(width)  # a NaN pose is no pose
    return frames, pose.astype(np.float32), width.astype(np.float32), valid
