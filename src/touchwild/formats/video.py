"""Demonstration videos: streamed frames with the container's timestamps (camera clock).

Frames are read one at a time and never held as a whole video. A truncated or unreadable file
ends the stream early with the reason in `VideoStream.error`, so callers can quarantine it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np



class VideoFormatError(ValueError):
    """A video that cannot be opened at all."""


@dataclass(frozen=True)
class VideoFrame:
    index: int  # decode order within the file
    time_s: float  # container timestamp, camera clock, seconds from the first frame
    image: np.ndarray  # (H, W, 3) uint8 BGR


@dataclass(frozen=True)
class VideoInfo:
    fps: float
    frame_count: int  # as the container claims it; a truncated file delivers fewer
    width: int
    height: int


def probe_video(path: Path) -> VideoInfo:
    capture = _open(path)
    try:
        return VideoInfo(
            fps=float(capture.get(cv2.CAP_PROP_FPS)),
            frame_count=int(capture.get(cv2.CAP_PROP_FRAME_COUNT)),
            width=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
    finally:
        capture.release()


class VideoStream:
    """Iterate a video's frames in decode order, from frame `start` to before `stop`.

    Frames before `start` are only grabbed (decoded, never converted or copied out): cheaper than
    reading them, and exact, unlike seeking. `frames_read` counts them too.
    """

    def __init__(self, path: Path, stop: int | None = None, start: int = 0):
        self.path = Path(path)
        self.start = start
        self.stop = stop
        self.frames_read = 0
        self.error: str | None = None

    def __iter__(self) -> Iterator[VideoFrame]:
        capture = _open(self.path)
        expected = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(capture.get(cv2.CAP_PROP_FPS)) or 59.94
        try:
            while self.stop is None or self.frames_read < self.stop:
                if self.frames_read < self.start:
                    ok, image = capture.grab(), None
                else:
                    ok, image = capture.read()
                if not ok:
                    if self.stop is None and expected and self.frames_read < expected - 1:
                        self.error = f"video ended after {self.frames_read} of {expected} frames (truncated?)"
                    break
                if image is None:
                    self.frames_read += 1
                    continue
                time_ms = capture.get(cv2.CAP_PROP_POS_MSEC)
                time_s = time_ms / 1000.0 if time_ms > 0 or self.frames_read == 0 else self.frames_read / fps
                yield VideoFrame(self.frames_read, time_s, image)
                self.frames_read += 1
        finally:
            capture.release()


def _open(path: Path) -> cv2.VideoCapture:
    path = Path(path)
    if not path.is_file():
        raise VideoFormatError(f"{path}: video not found")
    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not capture.isOpened():
        capture.release()
        raise VideoFormatError(f"{path}: cannot be decoded (damaged or not an MP4); re-copy it from the camera")
    return capture


class VideoWriter:
    """Write an MP4 at a constant frame rate, atomically (the file appears only when closed)."""

    def __init__(self, path: Path, fps: float, size_wh: tuple[int, int]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.stem}.partial.mp4")  # OpenCV picks the container by suffix
        self._writer = cv2.VideoWriter(str(self._partial), cv2.VideoWriter_fourcc(*"mp4v"), fps, size_wh)
        if not self._writer.isOpened():
            raise VideoFormatError(f"{path}: OpenCV cannot write MP4 here (no mp4v encoder)")

    def write(self, image_bgr: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 BGR frame."""
        self._writer.write(image_bgr)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._writer.release()
        if exc_type is None:
            os.replace(self._partial, self.path)
        else:
            self._partial.unlink(missing_ok=True)
