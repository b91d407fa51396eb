"""A deployment's session folder, in the raw format, so it replays and ingests like a recording.

    <session>/session.yaml           the session's metadata (task, gripper, the pads' sensor ids)
    <session>/<episode>.MP4          per episode, the newest camera frame at every control step
    <session>/trajectory.csv         per video frame, the robot's camera pose and gripper width
    <session>/tactile_{left,right}.csv   every pad frame (the recorder's own reader and writer)
    <session>/capture_log.jsonl      the pads' link events (connects, disconnects, gaps)
    <session>/deploy/steps.jsonl     one JSON object a line, fsynced as it is written: `step` (each
                                     control step's sample times and ages, the robot's state and
                                     setpoint, the video frame), `chunk` (each policy call: its
                                     observation's times, the chunk, the rows' due times, what was
                                     dropped and sent, the budget), `stop`, `episode_start/end`
    <session>/deploy/summary.json    the episodes, their stops and the budget's percentiles

`deploy/` is a sub-folder, which the stages do not read as part of the session.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from touchwild.capture.capture_log import CaptureLog, read_capture_log
from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.session import TRAJECTORY_FILE, SessionMeta, write_session_meta
from touchwild.formats.trajectory import POSE_COLUMNS, TRAJECTORY_COLUMNS, write_trajectory
from touchwild.formats.video import VideoWriter
from touchwild.pipeline.deploy.robot import RobotState

DEPLOY_DIR = "deploy"
STEPS_FILE = "steps.jsonl"
SUMMARY_FILE = "summary.json"
SLAM_TRACKING = 2  # trajectory.csv's `state` of a tracked frame (UMI's)


def read_steps(session_dir: Path) -> list[dict]:
    """The events of a deployment's log, in order."""
    return read_capture_log(Path(session_dir) / DEPLOY_DIR / STEPS_FILE)


class DeployLog:
    def __init__(self, session_dir: Path, meta: SessionMeta, fps: float):
        self.session_dir, self.fps = Path(session_dir), fps
        if self.session_dir.exists() and any(self.session_dir.iterdir()):
            raise FileExistsError(
                f"{self.session_dir} is not empty: deploy into a new session folder (--session)"
            )
        write_session_meta(meta, self.session_dir)
        steps = self.session_dir / DEPLOY_DIR / STEPS_FILE
        self.events = CaptureLog(steps)
        self._rows: dict[str, list] = {name: [] for name in TRAJECTORY_COLUMNS}
        self._video: VideoWriter | None = None
        self._episode = ""
        self._frames = 0

    def event(self, name: str, **fields) -> None:
        self.events.event(name, **json.loads(json.dumps(fields, default=_json)))  # arrays as lists

    def start_episode(self, episode: str, **fields) -> None:
        self._episode, self._frames = episode, 0
        self.event("episode_start", episode=episode, **fields)

    def step(self, record: dict, frame_bgr: np.ndarray | None, state: RobotState | None) -> None:
        """One control step: its record, the newest camera frame (H, W, 3) BGR and the robot's state."""
        if frame_bgr is not None and state is not None:
            if self._video is None:
                path = self.session_dir / f"{self._episode}.MP4"
                self._video = VideoWriter(path, self.fps, (frame_bgr.shape[1], frame_bgr.shape[0]))
            self._video.write(frame_bgr)
            self._trajectory_row(state)
            record = {**record, "video_frame": self._frames}
            self._frames += 1
        self.event("step", episode=self._episode, **record)

    def _trajectory_row(self, state: RobotState) -> None:
        row = {
            "demo_id": self._episode,
            "frame_idx": self._frames,
            "timestamp": self._frames / self.fps,  # the video's own clock, as a recording's
            "state": SLAM_TRACKING,
            "is_lost": False,
            "is_keyframe": False,
            **dict(zip(POSE_COLUMNS, (float(v) for v in state.pose))),
            "gripper_width": float(state.width_m),
        }
        for name in TRAJECTORY_COLUMNS:
            self._rows[name].append(row[name])

    def end_episode(self, **fields) -> None:
        """Close the episode's video and rewrite trajectory.csv with every episode so far."""
        if self._video is not None:
            self._video.close()
            self._video = None
        types = {"frame_idx": pa.int32(), "state": pa.int32(), "gripper_width": pa.float32()}
        table = pa.table({name: pa.array(values, types.get(name)) for name, values in self._rows.items()})
        if table.num_rows:
            write_trajectory(self.session_dir / TRAJECTORY_FILE, table)
        self.event("episode_end", episode=self._episode, frames=self._frames, **fields)

    def close(self, summary: dict) -> Path:
        path = self.session_dir / DEPLOY_DIR / SUMMARY_FILE
        atomic_write_text(path, json.dumps(summary, indent=1, default=_json) + "\n")
        self.events.close()
        return path


def _json(value):
    """numpy values in a log record as JSON: arrays as lists, scalars as numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON")
