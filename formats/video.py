"""Demonstration videos: streamed frames with the container's timestamps (camera clock).

Frames are decoded with PyAV (FFmpeg) one at a time and never held as a whole video. A truncated
or unreadable file ends the stream early with the reason in `VideoStream.error`, so callers can
quarantine it. A stream hands frames out in the pixel layout its caller needs (`PIXELS`): the
decoder's own planar YUV costs one copy, while BGR costs a full-size colour conversion, which
at 640x480 is as dear as the decoding itself.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Literal, get_args

import av
import cv2
import numpy as np
from av.video.reformatter import VideoReformatter

# What `VideoFrame.image` holds: "bgr" (H, W, 3) uint8 BGR; "luma" (H, W) uint8 Y plane (video
# range, 16..235: the grayscale a QR decoder needs, no conversion); "i420" (H * 3 // 2, W) uint8
# planar Y, then U and V at half size (`formats.preprocess.prepare_i420` reads it).
Pixels = Literal["bgr", "luma", "i420"]
PIXELS = get_args(Pixels)


class VideoFormatError(ValueError):
    """A video that cannot be opened at all."""


@dataclass(frozen=True)
class VideoFrame:
    index: int  # presentation order within the file
    time_s: float  # container timestamp, camera clock, seconds from the first frame
    image: np.ndarray  # as the stream's `pixels` says (see PIXELS)


@dataclass(frozen=True)
class VideoInfo:
    fps: float
    frame_count: int  # as the container claims it; a truncated file delivers fewer
    width: int
    height: int
    codec: str = ""  # FFmpeg's name, e.g. h264, hevc, mpeg4


def probe_video(path: Path) -> VideoInfo:
    with _open(path) as container:
        stream = container.streams.video[0]
        fps = _rate(stream)
        frames = stream.frames or int(round(float(_duration_s(stream) or 0.0) * fps))
        context = stream.codec_context
        return VideoInfo(
            fps=fps, frame_count=frames, width=context.width, height=context.height, codec=context.name
        )


class VideoStream:
    """Iterate a video's frames in presentation order, from frame `start` to before `stop`.

    Frames before `start` are only decoded (never converted or copied out): exact, unlike
    seeking. `frames_read` counts them too.
    """

    def __init__(self, path: Path, stop: int | None = None, start: int = 0, pixels: Pixels = "bgr"):
        if pixels not in PIXELS:
            raise ValueError(f"pixels={pixels!r}: choose one of {sorted(PIXELS)}")
        self.path = Path(path)
        self.start = start
        self.stop = stop
        self.pixels = pixels
        self.frames_read = 0
        self.error: str | None = None

    def __iter__(self) -> Iterator[VideoFrame]:
        with _open(self.path) as container:
            stream = container.streams.video[0]
            stream.thread_type, stream.thread_count = (
                "NONE",
                1,
            )  # least CPU where every core runs a stream of its own (the stages)
            fps, origin = _rate(stream), stream.start_time or 0
            expected = stream.frames  # as the container claims it (0: unknown)
            reformatter = VideoReformatter()  # this stream's own: see _pixels
            frames = container.decode(stream)
            while self.stop is None or self.frames_read < self.stop:
                try:
                    frame = next(frames, None)
                except av.FFmpegError as error:  # a damaged packet: what follows cannot be timed by index
                    self.error = (
                        f"frame {self.frames_read} of {expected or '?'} cannot be decoded ({error}): "
                        "the file is truncated or damaged from there on"
                    )
                    break
                if frame is None:
                    if self.stop is None and expected and self.frames_read < expected - 1:
                        self.error = f"video ended after {self.frames_read} of {expected} frames (truncated?)"
                    break
                if self.frames_read >= self.start:
                    time_s = (
                        float((frame.pts - origin) * stream.time_base)
                        if frame.pts is not None
                        else self.frames_read / fps
                    )
                    yield VideoFrame(self.frames_read, time_s, _pixels(frame, self.pixels, reformatter))
                self.frames_read += 1


def last_frame_time(path: Path) -> float:
    """Container time (s from the first frame) of the last frame, decoded from the last keyframe on.

    Cheap (one group of pictures is decoded) and it finds a file whose end is cut or damaged
    though its index claims every frame; raises `VideoFormatError` saying which.
    """
    with _open(path) as container:
        stream = container.streams.video[0]
        origin, end = stream.start_time or 0, _duration_s(stream)
        if not end:
            raise VideoFormatError(f"{path}: the container reports no duration; re-copy it from the camera")
        last = None
        try:
            container.seek(origin + int(end / stream.time_base), stream=stream, backward=True)
            for frame in container.decode(stream):
                last = frame.pts if frame.pts is not None else last
        except av.FFmpegError as error:
            raise VideoFormatError(
                f"{path}: its last frames cannot be decoded ({error}); truncated or damaged end"
            ) from error
        if last is None:
            raise VideoFormatError(
                f"{path}: no frame decodes after its last keyframe; truncated or damaged end"
            )
        return float((last - origin) * stream.time_base)


def _pixels(frame: av.VideoFrame, pixels: str, reformatter: VideoReformatter) -> np.ndarray:
    """The frame in the stream's layout, converted (where it must be) with one thread by the
    stream's own reformatter: stage workers are forked, and a worker that reuses swscale state
    inherited with its slice threads (PyAV's shared reformatter, after any conversion in the
    parent) hangs freeing threads that do not exist in it."""
    target = (
        "bgr24" if pixels == "bgr" else "yuv420p"
    )  # 4:2:0 needs even sides: an odd one is rescaled to the even size below
    width, height = (frame.width, frame.height) if pixels == "bgr" else (frame.width & ~1, frame.height & ~1)
    if (frame.format.name, frame.width, frame.height) != (target, width, height):
        frame = reformatter.reformat(frame, width=width, height=height, format=target, threads=1)
    image = frame.to_ndarray()  # (H, W, 3) bgr24 or (H * 3 // 2, W) yuv420p
    return image[: frame.height] if pixels == "luma" else image


def _rate(stream: av.video.stream.VideoStream) -> float:
    rate = stream.guessed_rate or stream.average_rate
    return float(rate) if rate else 59.94


def _duration_s(stream: av.video.stream.VideoStream) -> Fraction | None:
    if stream.duration is not None:
        return stream.duration * stream.time_base
    container_duration = stream.container.duration  # microseconds (AV_TIME_BASE)
    return Fraction(container_duration, 1_000_000) if container_duration else None


# ISO base media (MP4, MOV, M4V): the file opens with a box whose 4-byte type follows its size
_ISO_BOXES = {b"ftyp", b"moov", b"mdat", b"free", b"skip", b"wide", b"pnot", b"uuid"}
_ISO_SUFFIXES = {".mp4", ".mov", ".m4v"}
_NOT_VIDEO = [  # (leading bytes, what the file is)
    (b"\x89PNG", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"RIFF", "a RIFF file (WAV or AVI)"),
]


def container_problem(path: Path) -> str | None:
    """Why a file named .mp4/.mov/.m4v is not such a video at all (empty, an image, ...), or None.

    FFmpeg opens a PNG as a one-frame "video", which would then read as a truncated MP4; the
    first bytes tell the two apart.
    """
    path = Path(path)
    if path.suffix.lower() not in _ISO_SUFFIXES:
        return None
    with open(path, "rb") as handle:
        head = handle.read(12)
    if not head:
        return "not a video: the file is empty (0 bytes)"
    if len(head) >= 8 and head[4:8] in _ISO_BOXES:
        return None
    what = next((name for magic, name in _NOT_VIDEO if head.startswith(magic)), None)
    if what is None:
        printable = all(32 <= b < 127 or b in (9, 10, 13) for b in head)
        what = "text" if printable else f"unknown data (first bytes {head[:8].hex(' ')})"
    return f"not a video: the file holds {what}, not an MP4/MOV container, though named {path.suffix}"


def _open(path: Path) -> av.container.InputContainer:
    path = Path(path)
    if not path.is_file():
        raise VideoFormatError(f"{path}: video not found")
    problem = container_problem(path)
    if problem is not None:
        raise VideoFormatError(f"{path}: {problem}; copy the camera's video file again")
    try:
        container = av.open(str(path))
    except av.FFmpegError as error:
        raise VideoFormatError(
            f"{path}: cannot be decoded (damaged or not an MP4: {error}); re-copy it from the camera"
        ) from error
    if not container.streams.video:
        container.close()
        raise VideoFormatError(f"{path}: holds no video stream; is it the camera's MP4?")
    return container


class VideoWriter:
    """Write an MP4 at a constant frame rate, atomically (the file appears only when closed)."""

    def __init__(self, path: Path, fps: float, size_wh: tuple[int, int]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(
            f".{self.path.stem}.partial.mp4"
        )  # OpenCV picks the container by suffix
        self._writer = cv2.VideoWriter(str(self._partial), cv2.VideoWriter_fourcc(*"mp4v"), fps, size_wh)
        if not self._writer.isOpened():
            raise VideoFormatError(f"{path}: OpenCV cannot write MP4 here (no mp4v encoder)")

    def write(self, image_bgr: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 BGR frame."""
        self._writer.write(image_bgr)

    def __enter__(self) -> VideoWriter:
        return self

    def close(self) -> None:
        """Finish the file: it appears at `path` with every frame written so far."""
        self._writer.release()
        os.replace(self._partial, self.path)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._writer.release()
            self._partial.unlink(missing_ok=True)
