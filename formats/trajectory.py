"""`trajectory.csv`: per video frame camera pose (UMI's camera_trajectory.csv) plus gripper width.

One file per session; rows carry the demo they belong to in `demo_id` (UMI writes one file per
video; a session folder holds several videos, so the column keeps them apart).
"""

from __future__ import annotations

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


def read_trajectory(path: Path) -> pa.Table:
    """Read and type-check a trajectory; raises naming the file and the missing columns."""
    path = Path(path)
    try:
        table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(column_types=_TYPES))
    except (pa.ArrowInvalid, OSError) as error:
        raise TrajectoryFormatError(
            f"{path}: unreadable ({error}); re-export it from SLAM or mocap"
        ) from error
    missing = set(TRAJECTORY_COLUMNS) - set(table.column_names)
    if missing:
        raise TrajectoryFormatError(
            f"{path}: missing columns {sorted(missing)}; expected {TRAJECTORY_COLUMNS}"
        )
    return table


def demo_poses(table: pa.Table, demo_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(frame_idx (N,), pose (N, 7) xyz+quat, gripper_width (N,), valid (N,)) of one demo."""
    rows = table.filter(pc.equal(table.column("demo_id"), demo_id))
    frames = rows.column("frame_idx").to_numpy()
    pose = (
        np.stack([rows.column(c).to_numpy() for c in POSE_COLUMNS], axis=1) if len(rows) else np.zeros((0, 7))
    )
    width = rows.column("gripper_width").to_numpy(zero_copy_only=False)
    valid = ~rows.column("is_lost").to_numpy(zero_copy_only=False)
    return frames, pose.astype(np.float32), width.astype(np.float32), valid
