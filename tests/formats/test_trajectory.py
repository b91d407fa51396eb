"""trajectory.csv read row by row: a malformed or NaN row costs that row its pose, counted, no more."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from touchwild.formats.trajectory import (
    TrajectoryFormatError,
    demo_poses,
    read_trajectory_report,
    write_trajectory,
)


def _write(path, n=8, demo="d0"):
    frames = np.arange(n)
    write_trajectory(
        path,
        pa.table(
            {
                "demo_id": [demo] * n,
                "frame_idx": frames.astype(np.int32),
                "timestamp": frames / 30.0,
                "state": np.full(n, 2, np.int32),
                "is_lost": np.zeros(n, bool),
                "is_keyframe": np.zeros(n, bool),
                "x": frames.astype(float),
                **{c: np.zeros(n) for c in ("y", "z", "q_x", "q_y", "q_z")},
                "q_w": np.ones(n),
                "gripper_width": np.full(n, 0.05, np.float32),
            }
        ),
    )


def _edit(path, row, column, value):
    lines = path.read_text().split("\n")
    header = lines[0].replace('"', "").split(",")
    fields = lines[row + 1].split(",")
    fields[header.index(column)] = value
    lines[row + 1] = ",".join(fields)
    path.write_text("\n".join(lines))


def test_clean_file_keeps_every_row(tmp_path):
    _write(tmp_path / "t.csv")
    table, report = read_trajectory_report(tmp_path / "t.csv")
    assert table.num_rows == report.rows_in_file == 8 and not report.bad_rows
    assert (
        table.schema.field("frame_idx").type == pa.int32()
        and table.schema.field("is_lost").type == pa.bool_()
    )


@pytest.mark.parametrize(
    "column, value", [("x", "nan"), ("q_w", "NaN"), ("gripper_width", "inf"), ("x", "abc"), ("frame_idx", "")]
)
def test_one_bad_row_costs_only_that_row(tmp_path, column, value):
    _write(tmp_path / "t.csv")
    _edit(tmp_path / "t.csv", 3, column, value)
    table, report = read_trajectory_report(tmp_path / "t.csv")
    frames, pose, _, valid = demo_poses(table, "d0")
    assert frames.tolist() == [0, 1, 2, 4, 5, 6, 7] and valid.all() and np.isfinite(pose).all()
    assert report.bad_rows == {"d0": 1} and "row 4" in report.note("d0") and column in report.note("d0")


def test_a_row_with_missing_fields_is_dropped_and_counted(tmp_path):
    _write(tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().split("\n")
    lines[5] = ",".join(lines[5].split(",")[:4])
    (tmp_path / "t.csv").write_text("\n".join(lines))
    table, report = read_trajectory_report(tmp_path / "t.csv")
    assert table.num_rows == 7 and report.bad_rows == {"d0": 1} and "fields" in report.note("d0")


def test_nan_in_a_pose_is_no_pose_even_from_a_table_built_in_memory():
    table = pa.table(
        {
            "demo_id": ["d0", "d0"],
            "frame_idx": pa.array([0, 1], pa.int32()),
            "is_lost": [False, False],
            **{c: [float("nan"), 1.0] for c in ("x", "y", "z", "q_x", "q_y", "q_z", "q_w")},
            "gripper_width": pa.array([0.1, 0.1], pa.float32()),
        }
    )
    assert demo_poses(table, "d0")[3].tolist() == [False, True]


def test_a_file_without_the_columns_still_raises_naming_it(tmp_path):
    (tmp_path / "t.csv").write_text("demo_id,frame_idx\nd0,1\n")
    with pytest.raises(TrajectoryFormatError, match="t.csv"):
        read_trajectory_report(tmp_path / "t.csv")
