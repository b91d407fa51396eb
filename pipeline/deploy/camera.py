"""The gripper's camera through OpenCV: a UVC/V4L2 device (a GoPro on a capture card) or a video file.

A reader thread takes every frame as it comes and pushes it, stamped with its arrival time minus
the camera's latency (measured with the QR clock page), to a :class:`Stream`; the loop reads the
newest. A video file plays at its own frame rate, for tests and dry runs; at its end, or when a
device stops delivering, the thread says so in the stream's note and the stream goes stale, which
the safety monitor stops on.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2

from touchwild.pipeline.deploy.streams import Stream


class CameraError(RuntimeError):
    """A camera that cannot be opened."""


def open_capture(source: str) -> cv2.VideoCapture:
    """`source`: a device index ("0"), a device path (/dev/video0) or a video file."""
    if source.isdigit():
        capture = cv2.VideoCapture(int(source), cv2.CAP_V4L2)
    elif source.startswith("/dev/"):
        capture = cv2.VideoCapture(source, cv2.CAP_V4L2)
    else:
        if not Path(source).is_file():
            raise CameraError(f"camera {source}: no such device or video file; give /dev/videoN or a file")
        capture = cv2.VideoCapture(source)
    if not capture.isOpened():
        raise CameraError(
            f"camera {source}: OpenCV cannot open it; check the capture card is plugged in "
            "(v4l2-ctl --list-devices) and no other program holds it"
        )
    return capture


class OpenCvCamera(threading.Thread):
    """Reads `source` until `stop` is set, into `stream`."""

    def __init__(self, source: str, stream: Stream, latency_ms: float, stop: threading.Event) -> None:
        super().__init__(name="camera", daemon=True)
        self.source, self.stream, self.stop = source, stream, stop
        self.latency_ns = int(round(latency_ms * 1e6))
        self.capture = open_capture(source)
        self.is_file = not (source.isdigit() or source.startswith("/dev/"))
        fps = self.capture.get(cv2.CAP_PROP_FPS)
        self.period_s = 1.0 / fps if self.is_file and fps > 0 else 0.0  # a file is paced as a camera

    def run(self) -> None:
        next_s = time.monotonic()
        try:
            while not self.stop.is_set():
                ok, frame = self.capture.read()  # (H, W, 3) uint8 BGR
                if not ok:
                    end = "the file ended" if self.is_file else "the device stopped delivering frames"
                    self.stream.note = f"camera {self.source}: {end}"
                    return
                if self.period_s:
                    next_s += self.period_s
                    self.stop.wait(max(next_s - time.monotonic(), 0.0))
                self.stream.push(time.time_ns() - self.latency_ns, frame)
        finally:
            self.capture.release()
