"""A deployment's session folder, in the raw format, so it replays and ingests like a recording.

    <session>/session.yaml           the session's metadata (task, gripper, the pads' sensor ids)
    <session>/<episode>.MP4          per episode at 30 fps: a QR clock lead-in drawn with each frame's
                                     host time (1.5 s), then the newest camera frame every 1/30 s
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

import cv2
import numpy as np
import pyarrow as pa

from touchwild.capture.capture_log import CaptureLog, read_capture_log
from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.session import TRAJECTORY_FILE, SessionMeta, write_session_meta
from touchwild.formats.trajectory import POSE_COLUMNS, TRAJECTORY_COLUMNS, write_trajectory
from touchwild.formats.video import VideoWriter
from touchwild.pipeline.deploy.robot import RobotState
from touchwild.sim.qr_screen import code_image

DEPLOY_DIR = "deploy"
# The video runs at the QR clock page's code rate and opens with a lead-in of the page, drawn with
# each frame's host time: `qr_decode` fits its clock as a recording's, every code one frame.
VIDEO_FPS = 30.0
CODE_PERIOD_NS = 1e9 / VIDEO_FPS
LEAD_IN_S = 1.5
STEPS_FILE = "steps.jsonl"
SUMMARY_FILE = "summary.json"
SLAM_TRACKING = 2  # trajectory.csv's `state` of a tracked frame (UMI's)


def clock_frame(frame_bgr: np.ndarray, code_ns: int) -> np.ndarray:
    """(H, W, 3) BGR: `frame_bgr` dimmed behind the QR clock page showing the code drawn at `code_ns`."""
    screen = code_image(code_ns)  # (340, 256) float in [0, 1], the page as the simulator draws it
    height, width = frame_bgr.shape[:2]
    scale = min(0.95 * height / screen.shape[0], 0.95 * width / screen.shape[1])
    page = cv2.resize(screen, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)  # (h, w)
    out = frame_bgr // 3
    top, left = (height - page.shape[0]) // 2, (width - page.shape[1]) // 2
    out[top : top + page.shape[0], left : left + page.shape[1]] = (page * 255).astype(np.uint8)[..., None]
    return out


def read_steps(session_dir: Path) -> list[dict]:
    """The events of a deployment's log, in order."""
    return read_capture_log(Path(session_dir) / DEPLOY_DIR / STEPS_FILE)


class DeployLog:
    def __init__(self, session_dir: Path, meta: SessionMeta):
        self.session_dir = Path(session_dir)
        if self.session_dir.exists() and any(self.session_dir.iterdir()):
            raise FileExistsError(
                f"{self.session_dir} is not empty: deploy into a new session folder (--session)"
            )
        write_session_meta(meta, self.session_dir)
        self.events = CaptureLog(self.session_dir / DEPLOY_DIR / STEPS_FILE)
        self._rows: dict[str, list] = {name: [] for name in TRAJECTORY_COLUMNS}
        self._video: VideoWriter | None = None
        self._episode = ""
        self.frames = 0  # of the episode's video, its lead-in included

    def event(self, name: str, **fields) -> None:
        self.events.event(name, **json.loads(json.dumps(fields, default=_json)))  # arrays as lists

    def start_episode(self, episode: str, **fields) -> None:
        self._episode, self.frames = episode, 0
        self.event("episode_start", episode=episode, **fields)

    def step(self, record: dict) -> None:
        """One control step's record, with the video frame written last (None before the first)."""
        self.event(
            "step", episode=self._episode, **record, video_frame=self.frames - 1 if self.frames else None
        )

    def frame(self, time_ns: int, frame_bgr: np.ndarray, state: RobotState) -> None:
        """The video's next frame, due at host time `time_ns`: the newest camera frame (H, W, 3) BGR
        and the robot's state then. The first is preceded by the QR clock lead-in."""
        if self._video is None:
            path = self.session_dir / f"{self._episode}.MP4"
            self._video = VideoWriter(path, VIDEO_FPS, (frame_bgr.shape[1], frame_bgr.shape[0]))
            count = int(round(LEAD_IN_S * VIDEO_FPS))
            for i in range(count):  # frame i's host time, the code drawn half a code before it
                frame_ns = time_ns - int(round((count - i) * 1e9 / VIDEO_FPS))
                self._write(clock_frame(frame_bgr, frame_ns - int(CODE_PERIOD_NS / 2)), state)
        self._write(frame_bgr, state)

    def _write(self, frame_bgr: np.ndarray, state: RobotState) -> None:
        self._video.write(frame_bgr)
        row = {
            "demo_id": self._episode,
            "frame_idx": self.frames,
            "timestamp": self.frames / VIDEO_FPS,  # the video's own clock, as a recording's
            "state": SLAM_TRACKING,
            "is_lost": False,
            "is_keyframe": False,
            **dict(zip(POSE_COLUMNS, (float(v) for v in state.pose))),
            "gripper_width": float(state.width_m),
        }
        for name in TRAJECTORY_COLUMNS:
            self._rows[name].append(row[name])
        self.frames += 1

    def end_episode(self, **fields) -> None:
        """Close the episode's video and rewrite trajectory.csv with every episode so far."""
        if self._video is not None:
            self._video.close()
            self._video = None
        types = {"frame_idx": pa.int32(), "state": pa.int32(), "gripper_width": pa.float32()}
        table = pa.table({name: pa.array(values, types.get(name)) for name, values in self._rows.items()})
        if table.num_rows:
            write_trajectory(self.session_dir / TRAJECTORY_FILE, table)
        self.event("episode_end", episode=self._episode, frames=self.frames, **fields)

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
