"""One dataset episode as Rerun streams, all on the host clock's timeline (`host_time`).

| entity | what | time of each row |
| --- | --- | --- |
| `camera` | the dataset's JPEG frames | `image_time_ns` |
| `tactile/{left,right}` | each pad's calibrated 12x32 image, in the fixed colormap | `tactile_time_ns` |
| `force/{left,right,total}` | sum of the calibrated taxels (absolute scale) | `tactile_time_ns` |
| `world/trajectory` | the whole pose path, a static 3-D line | — |
| `world/gripper` | the pose (translation, quaternion) with axes | `image_time_ns` |
| `gripper_width` | the gripper opening | `image_time_ns` |
| `qr/{first,last}_sighting_ms`, `qr/lit_ms` | the lead-in's QR clock fit, per code | its `encoded_ns` |

A pad sample paired with several frames is logged once. Rows without a pose or width (a session
without a trajectory) log neither. `log_pads` and `log_pose` serve a replayed rollout too
(`pipeline.view.rollout`).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute

from touchwild.formats.pads import PAD_COLS, PAD_ROWS, PAD_SIDES, TACTILE_SHAPE
from touchwild.formats.preprocess import colormap

TIMELINE = "host_time"
COLUMNS = [
    "frame_index",
    "image_time_ns",
    "tactile_time_ns",
    "image_jpeg",
    "tactile",
    "pose",
    "gripper_width",
]
AXIS_LENGTH_M = 0.05


def host_times(ns: np.ndarray):
    """Rows' times on the dataset's timeline, from nanoseconds on the host clock."""
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, timestamp=ns.astype("datetime64[ns]"))]


def blueprint(*extra):
    """The viewer's layout: camera above both pads on the left; pose, forces and width on the right,
    then the `extra` views (a rollout's stages and events)."""
    import rerun.blueprint as rrb

    pads = rrb.Horizontal(
        *(rrb.Spatial2DView(origin=f"/tactile/{side}", name=f"{side} pad") for side in PAD_SIDES)
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="/camera", name="camera"), pads, row_shares=[3, 1]),
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="pose"),
                rrb.TimeSeriesView(origin="/force", name="force (sum of calibrated taxels)"),
                rrb.TimeSeriesView(origin="/gripper_width", name="gripper width"),
                *extra,
            ),
        ),
        collapse_panels=True,
    )


def log_episode(rows: pa.Table, recording) -> None:
    """Send one episode's `rows` (the dataset's samples, frame order, `COLUMNS`) to `recording`."""
    import rerun as rr

    image_ns = rows["image_time_ns"].to_numpy()
    jpegs = rows["image_jpeg"].to_pylist()
    rr.send_columns(
        "camera",
        host_times(image_ns),
        rr.EncodedImage.columns(blob=jpegs, media_type=["image/jpeg"] * len(jpegs)),
        recording=recording,
    )
    tactile_ns, first = np.unique(rows["tactile_time_ns"].to_numpy(), return_index=True)
    tactile = np.stack(rows["tactile"].to_numpy(zero_copy_only=False)[first]).reshape(-1, *TACTILE_SHAPE)
    log_pads(host_times(tactile_ns), tactile, recording)
    has_pose = pa.compute.and_(rows["pose"].is_valid(), rows["gripper_width"].is_valid()).to_numpy(
        zero_copy_only=False
    )
    if has_pose.any():
        pose = np.stack(rows["pose"].filter(has_pose).to_numpy(zero_copy_only=False))  # (T, 7) xyz + xyzw
        width = rows["gripper_width"].filter(has_pose).to_numpy(zero_copy_only=False)  # (T,)
        log_pose(host_times(image_ns[has_pose]), pose, width, recording)


def log_pads(times: list, tactile: np.ndarray, recording) -> None:
    """Both pads of `tactile` (T, 24, 32), left on top, as colormapped images and force sums."""
    import rerun as rr

    pad_format = rr.components.ImageFormat(
        width=PAD_COLS, height=PAD_ROWS, color_model="RGB", channel_datatype="U8"
    )
    forces = {}
    for n, side in enumerate(PAD_SIDES):
        pad = tactile[:, n * PAD_ROWS : (n + 1) * PAD_ROWS]  # (T, 12, 32)
        rgb = np.rint(np.moveaxis(colormap(pad), -3, -1) * 255).astype(np.uint8)  # (T, 12, 32, 3)
        images = rr.Image.columns(buffer=[image.tobytes() for image in rgb], format=[pad_format] * len(rgb))
        rr.send_columns(f"tactile/{side}", times, images, recording=recording)
        forces[side] = pad.sum(axis=(1, 2))  # (T,)
    forces["total"] = sum(forces[side] for side in PAD_SIDES)
    for name, force in forces.items():
        rr.send_columns(f"force/{name}", times, rr.Scalars.columns(scalars=force), recording=recording)


def log_pose(times: list, pose: np.ndarray, width: np.ndarray, recording) -> None:
    """The pose path `pose` (T, 7: x y z qx qy qz qw) as a static line and a moving frame, and the
    gripper `width` (T,)."""
    import rerun as rr

    rr.log("world/trajectory", rr.LineStrips3D([pose[:, :3]]), static=True, recording=recording)
    rr.log("world/gripper", rr.TransformAxes3D(AXIS_LENGTH_M), static=True, recording=recording)
    rr.send_columns(
        "world/gripper",
        times,
        rr.Transform3D.columns(translation=pose[:, :3], quaternion=pose[:, 3:]),
        recording=recording,
    )
    rr.send_columns("gripper_width", times, rr.Scalars.columns(scalars=width), recording=recording)


def qr_views() -> tuple:
    """The view the QR clock fit adds to `blueprint`'s."""
    import rerun.blueprint as rrb

    return (rrb.TimeSeriesView(origin="/qr", name="QR clock fit: fitted frame time - code lit (ms)"),)


def log_qr_fit(clock: dict, recording) -> None:
    """A demo's QR clock fit (qr_decode's `<demo>.clock.json`), at each code's encoded host time: the
    fitted times of its first and last sightings and the end of its lit interval, each relative to
    the code's lit start (a good fit keeps both sightings within 0..lit, as the sync figure draws)."""
    import rerun as rr

    codes = clock["codes"]
    lit = np.array(codes["lit_ms"], float)  # (C,)
    streams = {
        "first_sighting_ms": np.array(codes["first_ms"], float) - lit,
        "last_sighting_ms": np.array(codes["last_ms"], float) - lit,
        "lit_ms": np.array([np.nan if end is None else end for end in codes["lit_end_ms"]], float) - lit,
    }
    encoded_ns = np.array(codes["encoded_ns"], np.int64)
    for name, values in streams.items():
        kept = np.isfinite(values)  # a code still lit at the lead-in's end has no lit end
        rr.send_columns(
            f"qr/{name}",
            host_times(encoded_ns[kept]),
            rr.Scalars.columns(scalars=values[kept]),
            recording=recording,
        )
