"""The Parquet dataset -> a LeRobotDataset v3.0, written by the `lerobot` package itself.

Features (docs/interop.md): the camera as a video (`observation.images.camera0`, the samples'
JPEG decoded and re-encoded by lerobot), both pads as `observation.tactile` float32 (24, 32),
`observation.state` float32 (8,) = pose (x, y, z, qx, qy, qz, qw) + gripper width, and `action`
float32 (10,) = `formats.actions.relative_action` from a frame's pose to the next frame's pose and
width (the last frame's: to itself); the task as text. Sample i of an episode sits at i / fps.
Lost poses are filled from the nearest earlier valid one, as the policies' reader fills them;
episodes without any pose cannot give a state or an action and are left out, by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
from tqdm import tqdm

from touchwild.formats.actions import relative_action
from touchwild.formats.atomic import atomic_dir
from touchwild.formats.dataset import DatasetHandle, open_dataset
from touchwild.formats.pads import TACTILE_SHAPE
from touchwild.formats.preprocess import decode_jpeg
from touchwild.models.reader import filled_pose_and_width

IMAGE_KEY = "observation.images.camera0"
TACTILE_KEY = "observation.tactile"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper_width"]
ACTION_NAMES = ["x", "y", "z", "r00", "r10", "r20", "r01", "r11", "r21", "gripper_width"]  # rotation 6D
ROBOT_TYPE = "touchwild_gripper"
_COLUMNS = ["frame_index", "image_jpeg", "tactile", "pose", "gripper_width", "task"]


@dataclass
class ExportResult:
    root: Path
    fps: int
    episodes: list[str]  # dataset keys exported, in LeRobot's episode order
    frames: int
    skipped: dict[str, str] = field(default_factory=dict)  # key -> why it was left out
    poses_filled: int = 0  # samples whose lost pose took the nearest earlier valid one
    frame_gaps: dict[str, int] = field(default_factory=dict)  # key -> video frames missing inside it


def dataset_fps(data: DatasetHandle, keys: list[str]) -> int:
    """The dataset's frame rate, rounded to LeRobot's integer fps; an error where rounding would skew it."""
    diffs = [
        np.diff(data.episode(k, ["frame_index", "image_time_ns"])["image_time_ns"].to_numpy()) for k in keys
    ]
    diffs = np.concatenate(diffs) if diffs else np.array([])
    if not len(diffs):
        raise ValueError(
            f"{data.root}: no episode has two samples to measure the frame rate from; give --fps"
        )
    rate_hz = 1e9 / float(np.median(diffs))
    fps = round(rate_hz)
    if fps < 1 or abs(rate_hz - fps) > 0.01 * rate_hz:
        raise ValueError(
            f"{data.root}: frames come at {rate_hz:.3f} Hz, which LeRobot's integer fps cannot carry "
            "within 1 %; give --fps (timestamps are then sample index / fps)"
        )
    return fps


def _features(image_shape: tuple[int, ...]) -> dict:
    return {
        IMAGE_KEY: {"dtype": "video", "shape": image_shape, "names": ["height", "width", "channels"]},
        TACTILE_KEY: {"dtype": "float32", "shape": TACTILE_SHAPE, "names": ["row", "column"]},
        STATE_KEY: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        ACTION_KEY: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }


def episode_arrays(data: DatasetHandle, key: str) -> dict | None:
    """One episode as the export's per-frame arrays (None without any pose): frame_index (L,),
    jpeg (L,) bytes, tactile (L, 24, 32), state (L, 8), action (L, 10), pose_valid (L,), task."""
    table = data.episode(key, _COLUMNS)
    filled = filled_pose_and_width(table)
    if filled is None:
        return None
    pose, width, valid = filled  # (L, 7), (L,), (L,)
    following = np.minimum(np.arange(len(table)) + 1, len(table) - 1)  # the next frame; the last: itself
    action = np.stack([relative_action(pose[i], pose[j], width[j]) for i, j in enumerate(following)])
    tactile = pc.list_flatten(table["tactile"]).to_numpy().astype(np.float32)
    return {
        "frame_index": table["frame_index"].to_numpy(),
        "jpeg": table["image_jpeg"].to_pylist(),
        "tactile": tactile.reshape(len(table), *TACTILE_SHAPE),  # (L, 24, 32)
        "state": np.concatenate([pose, width[:, None]], axis=1).astype(np.float32),  # (L, 8)
        "action": action.astype(np.float32),  # (L, 10)
        "pose_valid": valid,
        "task": table["task"][0].as_py(),
    }


def export_lerobot(
    dataset_dir: Path, out: Path, repo_id: str, fps: int | None = None, vcodec: str = "libsvtav1"
) -> ExportResult:
    """Write the dataset at `dataset_dir` as the LeRobotDataset `repo_id` in `out` (replaced whole,
    atomically)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    data = open_dataset(dataset_dir)
    keys = data.keys
    if not keys:
        raise ValueError(f"{data.root}: no episodes to export")
    fps = fps or dataset_fps(data, keys)
    first = data.episode(keys[0], ["frame_index", "image_jpeg"])["image_jpeg"][0].as_py()
    result = ExportResult(Path(out), fps, [], 0)
    with atomic_dir(Path(out)) as tmp:
        tmp.rmdir()  # lerobot creates its root itself and refuses an existing one
        target = LeRobotDataset.create(
            repo_id, fps, _features(decode_jpeg(first).shape), root=tmp, robot_type=ROBOT_TYPE, vcodec=vcodec
        )
        for key in tqdm(keys, unit="episode", desc="export lerobot"):
            episode = episode_arrays(data, key)
            if episode is None:
                result.skipped[key] = "no pose in any sample: no state or action to give"
                continue
            for i, jpeg in enumerate(episode["jpeg"]):
                target.add_frame(
                    {
                        IMAGE_KEY: decode_jpeg(jpeg),
                        TACTILE_KEY: episode["tactile"][i],
                        STATE_KEY: episode["state"][i],
                        ACTION_KEY: episode["action"][i],
                        "task": episode["task"],
                    }
                )
            target.save_episode()
            result.episodes.append(key)
            result.frames += len(episode["jpeg"])
            result.poses_filled += int((~episode["pose_valid"]).sum())
            gaps = int(np.sum(np.diff(episode["frame_index"]) - 1))
            if gaps:
                result.frame_gaps[key] = gaps
        target.finalize()
        if not result.episodes:
            raise ValueError(f"{data.root}: every episode was left out ({result.skipped}); nothing to export")
    return result
