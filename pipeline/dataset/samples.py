"""One demo's samples: stream its video, pair each frame with both pads, write Parquet row groups.

The video is read frame by frame (never held whole) and rows are flushed every
`row_group_rows`, so memory stays flat in video length. Every pair row align wrote either becomes
a sample or is counted in the returned :class:`DemoCounts`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from touchwild.formats.pads import TACTILE_TAXELS
from touchwild.formats.preprocess import ImagePrep, encode_jpeg_i420, prepare_i420, stack_pads
from touchwild.formats.schema import SAMPLES_SCHEMA, check_schema
from touchwild.formats.video import VideoStream
from touchwild.pipeline.dataset.upstream import Pairs

_STRING_COLUMNS = ["session_id", "demo_id", "task", "environment"]
_COMPRESSION = {name: ("none" if name == "image_jpeg" else "zstd") for name in SAMPLES_SCHEMA.names}


@dataclass(frozen=True)
class DemoLabels:
    session_id: str
    demo_id: str
    task: str
    environment: str


@dataclass(frozen=True)
class PoseTrack:
    """A demo's trajectory by frame index (rows of trajectory.csv)."""

    frame_index: np.ndarray  # (M,) int
    pose: np.ndarray  # (M, 7) float32 x, y, z, qx, qy, qz, qw
    gripper_width: np.ndarray  # (M,) float32
    valid: np.ndarray  # (M,) bool, False where SLAM lost tracking

    def lookup(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K,) frame indices -> pose (K, 7), width (K,), found (K,) bool."""
        order = np.argsort(self.frame_index, kind="stable")
        sorted_frames = self.frame_index[order]
        at = np.clip(np.searchsorted(sorted_frames, frames), 0, max(len(order) - 1, 0))
        if len(order) == 0:
            return (
                np.zeros((len(frames), 7), np.float32),
                np.zeros(len(frames), np.float32),
                np.zeros(len(frames), bool),
            )
        rows = order[at]
        found = (sorted_frames[at] == frames) & self.valid[rows]
        return self.pose[rows], self.gripper_width[rows], found


@dataclass
class DemoCounts:
    """Where each pair row went:
    `samples + rows_in_lead_in + rows_without_frame + rows_without_tactile = pair_rows`."""

    pair_rows: int = 0
    rows_in_lead_in: int = 0
    samples: int = 0
    rows_without_frame: int = 0
    rows_without_tactile: int = 0
    samples_without_pose: int = 0
    tactile_gap_samples: int = 0
    video_frames: int = 0
    duration_s: float = 0.0  # host time from the first to the last sample written
    video_error: str | None = None


class SamplesWriter:
    """Buffered Parquet writer of SAMPLES_SCHEMA rows; one row group per `row_group_rows` rows."""

    def __init__(self, path: Path, labels: DemoLabels, row_group_rows: int):
        self.path = Path(path)
        self.labels = labels
        self.row_group_rows = row_group_rows
        self._writer: pq.ParquetWriter | None = None
        self._rows: dict[str, list] = {
            name: []
            for name in (
                "frame_index",
                "image_time_ns",
                "tactile_time_ns",
                "image_jpeg",
                "tactile",
                "pose",
                "has_pose",
                "gripper_width",
                "tactile_gap",
            )
        }
        self.rows_written = 0

    def add(
        self,
        frame_index: int,
        image_time_ns: int,
        tactile_time_ns: int,
        jpeg: bytes,
        tactile: np.ndarray,
        pose: np.ndarray,
        has_pose: bool,
        gripper_width: float,
        tactile_gap: bool,
    ) -> None:
        """Buffer one sample; `tactile` is (24, 32) float32, `pose` (7,) float32."""
        for name, value in (
            ("frame_index", frame_index),
            ("image_time_ns", image_time_ns),
            ("tactile_time_ns", tactile_time_ns),
            ("image_jpeg", jpeg),
            ("tactile", tactile),
            ("pose", pose),
            ("has_pose", has_pose),
            ("gripper_width", gripper_width),
            ("tactile_gap", tactile_gap),
        ):
            self._rows[name].append(value)
        if len(self._rows["frame_index"]) >= self.row_group_rows:
            self.flush()

    def flush(self) -> None:
        count = len(self._rows["frame_index"])
        if count == 0:
            return
        rows = self._rows
        has_pose = np.asarray(rows["has_pose"], bool)
        tactile = np.stack(rows["tactile"]).astype(np.float32).reshape(-1)  # (count * 768,)
        pose = np.stack(rows["pose"]).astype(np.float32).reshape(-1)  # (count * 7,)
        columns = {
            name: pa.array([getattr(self.labels, name)] * count, pa.string()) for name in _STRING_COLUMNS
        }
        columns.update(
            {
                "frame_index": pa.array(rows["frame_index"], pa.int32()),
                "image_time_ns": pa.array(rows["image_time_ns"], pa.int64()),
                "tactile_time_ns": pa.array(rows["tactile_time_ns"], pa.int64()),
                "image_jpeg": pa.array(rows["image_jpeg"], pa.binary()),
                "tactile": pa.FixedSizeListArray.from_arrays(pa.array(tactile), TACTILE_TAXELS),
                "pose": pa.FixedSizeListArray.from_arrays(pa.array(pose), 7, mask=pa.array(~has_pose)),
                "gripper_width": pa.array(rows["gripper_width"], pa.float32(), mask=~has_pose),
                "tactile_gap": pa.array(rows["tactile_gap"], pa.bool_()),
            }
        )
        table = check_schema(pa.table(columns), SAMPLES_SCHEMA, self.path)
        if self._writer is None:
            self._writer = pq.ParquetWriter(
                self.path, SAMPLES_SCHEMA, compression=_COMPRESSION, use_dictionary=_STRING_COLUMNS
            )
        self._writer.write_table(table, row_group_size=count)
        self.rows_written += count
        for values in rows.values():
            values.clear()

    def close(self) -> None:
        self.flush()
        if self._writer is not None:
            self._writer.close()


def write_demo_samples(
    out_path: Path,
    labels: DemoLabels,
    video: Path,
    pairs: Pairs,
    left: np.ndarray,
    right: np.ndarray,
    poses: PoseTrack | None,
    prep: ImagePrep,
    jpeg_quality: int,
    row_group_rows: int,
    first_frame: int = 0,
) -> DemoCounts:
    """Write one demo's samples from `first_frame` on to `out_path`; `left`/`right` are (N, 12, 32)
    calibrated pad frames."""
    counts = DemoCounts(pair_rows=len(pairs))
    pairs = pairs.from_frame(first_frame)
    counts.rows_in_lead_in = counts.pair_rows - len(pairs)
    tactile_ok = (
        (pairs.left_row >= 0)
        & (pairs.left_row < len(left))
        & (pairs.right_row >= 0)
        & (pairs.right_row < len(right))
    )
    counts.rows_without_tactile = int((~tactile_ok).sum())
    keep = np.flatnonzero(tactile_ok)  # pair rows that can become samples, in frame order
    if poses is not None:
        pose, width, has_pose = poses.lookup(pairs.frame_index[keep])
    else:
        pose, width, has_pose = (
            np.zeros((len(keep), 7), np.float32),
            np.zeros(len(keep), np.float32),
            np.zeros(len(keep), bool),
        )
    first_needed = int(pairs.frame_index[keep].min()) if len(keep) else 0
    last_needed = int(pairs.frame_index[keep].max()) if len(keep) else -1
    writer = SamplesWriter(out_path, labels, row_group_rows)
    stream = VideoStream(
        video, start=first_needed, stop=last_needed + 1, pixels="i420"
    )  # lead-in decoded only; nothing after the last pair
    cursor = 0
    try:
        for frame in stream:
            while cursor < len(keep) and pairs.frame_index[keep[cursor]] < frame.index:
                cursor += 1  # rows naming a frame the stream skipped; counted below
                counts.rows_without_frame += 1
            jpeg = None
            while cursor < len(keep) and pairs.frame_index[keep[cursor]] == frame.index:
                row = keep[cursor]
                jpeg = jpeg or encode_jpeg_i420(prepare_i420(frame.image, prep), jpeg_quality)
                tactile = stack_pads(left[pairs.left_row[row]], right[pairs.right_row[row]])  # (24, 32)
                writer.add(
                    int(frame.index),
                    int(pairs.image_time_ns[row]),
                    int(pairs.tactile_time_ns[row]),
                    jpeg,
                    tactile,
                    pose[cursor],
                    bool(has_pose[cursor]),
                    float(width[cursor]),
                    bool(pairs.tactile_gap[row]),
                )
                counts.tactile_gap_samples += bool(pairs.tactile_gap[row])
                counts.samples_without_pose += not has_pose[cursor]
                cursor += 1
    finally:
        writer.close()
    counts.rows_without_frame += len(keep) - cursor
    counts.samples = writer.rows_written
    written = pairs.image_time_ns[keep[:cursor]]  # (samples,) the rows that became samples
    counts.duration_s = float(written[-1] - written[0]) / 1e9 if len(written) else 0.0
    counts.video_frames = stream.frames_read
    if stream.frames_read <= last_needed:
        counts.video_error = stream.error or (
            f"video ended after {stream.frames_read} frames but align paired frames up to {last_needed} "
            "(truncated MP4?)"
        )
    return counts
