"""Scan a demo's QR lead-in: which clock code each frame shows, and the first/last frame of each.

Only the lead-in is read: frames stream one at a time and the scan stops once codes stop
(`stop_after_missing_frames` consecutive frames without a clock code after at least one was
read) or after `max_lead_in_s`. Each frame is decoded with pyzbar on a downscaled grayscale
copy, with OpenCV's `QRCodeDetector` as the fallback; both payload formats are read
(`formats.qr_payload`). QR codes whose text is not a clock payload are counted, not used.

Speed: once a code was read, the next frames are decoded in a window around it (`roi_margin`
of the code's size on each side, shrunk so the code spans at most `roi_code_px`: several times
fewer pixels than the frame). Where the window
fails, OpenCV's detector tries it (within `fallback_window_frames` of the last code; on the
whole frame before the first code); the first miss after a read is usually a blended frame
(the screen switched during the exposure), so the whole frame is searched from the second
consecutive miss on, and after `full_frame_window` misses (the screen is leaving) only on
every `full_frame_every`-th frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from pydantic import Field
from pyzbar import pyzbar

from touchwild.formats.params import Params
from touchwild.formats.qr_payload import decode_payload
from touchwild.formats.video import VideoFormatError, VideoStream, last_frame_time, probe_video
from touchwild.pipeline.sync.qr_blend import FrameCode, rectify


class QrScanParams(Params):
    decode_width_px: int = Field(640, ge=64, le=8192)  # frames wider than this are downscaled before decoding
    stop_after_missing_frames: int = Field(30, ge=1)  # codes have stopped after this many frames without one
    max_lead_in_s: float = Field(30.0, gt=0, le=3600)  # give up looking for codes after this much video
    opencv_fallback: bool = True
    roi_margin: float = Field(
        0.5, ge=0, le=10
    )  # window around the last code: this share of its size each side
    roi_code_px: int = Field(
        100, ge=32
    )  # the window is shrunk so the code spans at most this (>= 3 px a module)
    full_frame_window: int = Field(
        3, ge=1
    )  # after this many frames without a code, search the whole frame ...
    full_frame_every: int = Field(4, ge=1)  # ... only on every this-many-th frame (the window on every frame)
    fallback_window_frames: int = Field(
        3, ge=0
    )  # OpenCV detector: before the first code and this many after the last


@dataclass
class CodeSighting:
    """One clock code: its payload time and the frames (first..last) where it was read."""

    encoded_ns: int
    first_frame: int
    last_frame: int
    first_time_s: float
    last_time_s: float
    frames_seen: int = 1


@dataclass
class QrScan:
    path: str
    fps: float
    frame_count: int  # as the container claims it
    frames_scanned: int
    lead_in_end_frame: int  # first frame after the last one that showed a code (0: none)
    sightings: list[CodeSighting] = field(default_factory=list)  # sorted by encoded time
    decoded_frames: int = 0  # frames where at least one clock code was read
    fallback_decodes: int = 0  # of those, read by OpenCV after pyzbar found nothing
    foreign_codes: int = 0  # QR texts that are not clock payloads
    error: str | None = None  # the stream ended early (truncated file)
    frames: list[FrameCode] = field(default_factory=list)  # decoded frames with their code patch


@dataclass(frozen=True)
class Window:
    """Where to look first: a box (downscaled-frame pixels) and the extra shrink applied to it."""

    x0: int
    y0: int
    x1: int
    y1: int
    scale: float  # <= 1


def decode_frame(
    gray: np.ndarray,
    params: QrScanParams,
    roi: Window | None = None,
    full_frame: bool = True,
    fallback: bool | None = None,
) -> tuple[list[tuple[str, np.ndarray | None]], bool, np.ndarray]:
    """QR (text, corners (4, 2)) in one (H, W) luma frame, whether the OpenCV fallback read them,
    and the downscaled grayscale image the corners refer to.

    `roi` is searched first; the whole frame after it only
    when `full_frame`; OpenCV's detector last (in `roi` where given) when `fallback` (default:
    `params.opencv_fallback`).
    """
    if gray.shape[1] > params.decode_width_px:
        scale = params.decode_width_px / gray.shape[1]
        gray = cv2.resize(
            gray, (params.decode_width_px, max(1, round(gray.shape[0] * scale))), interpolation=cv2.INTER_AREA
        )
    if roi is not None:
        crop = gray[roi.y0 : roi.y1, roi.x0 : roi.x1]  # (h, w)
        if roi.scale < 1.0:  # bilinear is as good as area down to half size, and several times cheaper
            crop = cv2.resize(
                crop,
                None,
                fx=roi.scale,
                fy=roi.scale,
                interpolation=cv2.INTER_LINEAR if roi.scale >= 0.5 else cv2.INTER_AREA,
            )
        found = _pyzbar(crop, (roi.x0, roi.y0), 1.0 / roi.scale)
        if found:
            return found, False, gray
    if full_frame or roi is None:
        found = _pyzbar(gray, (0, 0))
        if found:
            return found, False, gray
    if not (params.opencv_fallback if fallback is None else fallback):
        return [], False, gray
    x0, y0, x1, y1 = (
        (roi.x0, roi.y0, roi.x1, roi.y1) if roi is not None else (0, 0, gray.shape[1], gray.shape[0])
    )
    text, points, _ = _detector().detectAndDecode(gray[y0:y1, x0:x1])
    if not text:
        return [], False, gray
    return [(text, None if points is None else points.reshape(-1, 2) + np.float32([x0, y0]))], True, gray


def _pyzbar(gray: np.ndarray, origin: tuple[int, int], unscale: float = 1.0) -> list[tuple[str, np.ndarray]]:
    """pyzbar's QR codes in `gray` (h, w): (text, corners (4, 2) times `unscale`, shifted by `origin`)."""
    return [
        (
            s.data.decode("utf-8", "replace"),
            np.array([(p.x * unscale + origin[0], p.y * unscale + origin[1]) for p in s.polygon], np.float32),
        )
        for s in pyzbar.decode(gray, symbols=[pyzbar.ZBarSymbol.QRCODE])
    ]


def code_window(corners: np.ndarray, shape_hw: tuple[int, int], params: QrScanParams) -> Window:
    """The corners' (4, 2) bounding box grown by `roi_margin` of its size, inside the image, and its
    shrink."""
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    side = float(max(hi - lo))
    pad = params.roi_margin * side
    x0, y0 = (max(0, int(v - pad)) for v in lo)
    x1, y1 = min(shape_hw[1], int(np.ceil(hi[0] + pad))), min(shape_hw[0], int(np.ceil(hi[1] + pad)))
    return Window(x0, y0, x1, y1, min(1.0, params.roi_code_px / max(side, 1.0)))


_DETECTOR: list[cv2.QRCodeDetector] = []


def _detector() -> cv2.QRCodeDetector:
    if not _DETECTOR:
        _DETECTOR.append(cv2.QRCodeDetector())
    return _DETECTOR[0]


def scan_lead_in(path: Path, params: QrScanParams = QrScanParams()) -> QrScan:
    """Read the lead-in of one video; raises `VideoFormatError` when it cannot be opened."""
    info = probe_video(path)
    fps = info.fps if info.fps > 0 else 59.94
    stream = VideoStream(path, stop=max(1, int(np.ceil(params.max_lead_in_s * fps))), pixels="luma")
    scan = QrScan(str(path), fps, info.frame_count, 0, 0)
    codes: dict[int, CodeSighting] = {}
    missing, stopped, roi = 0, False, None
    for frame in stream:
        scan.frames_scanned = frame.index + 1
        full = roi is None or (
            missing >= 1
            and (missing < params.full_frame_window or missing % max(1, params.full_frame_every) == 0)
        )
        fallback = params.opencv_fallback and (not codes or missing < params.fallback_window_frames)
        found, by_fallback, gray = decode_frame(frame.image, params, roi, full, fallback)
        clock = [(t, corners) for t, corners in ((decode_payload(x), c) for x, c in found) if t is not None]
        scan.foreign_codes += len(found) - len(clock)
        if not clock:
            missing += 1
            if codes and missing >= params.stop_after_missing_frames:
                stopped = True
                break
            continue
        missing = 0
        located = [c for _, c in clock if c is not None and len(c) >= 3]
        roi = code_window(np.concatenate(located), gray.shape, params) if located else None
        scan.decoded_frames += 1
        scan.fallback_decodes += by_fallback
        scan.lead_in_end_frame = frame.index + 1
        for encoded, corners in clock:
            patch = rectify(gray, corners) if corners is not None and len(clock) == 1 else None
            if patch is not None:
                scan.frames.append(FrameCode(frame.index, frame.time_s, encoded, patch))
            seen = codes.get(encoded)
            if seen is None:
                codes[encoded] = CodeSighting(encoded, frame.index, frame.index, frame.time_s, frame.time_s)
            else:
                seen.last_frame, seen.last_time_s = frame.index, frame.time_s
                seen.frames_seen += 1
    if not stopped and scan.frames_scanned < min(stream.stop, info.frame_count) - 1:
        scan.error = f"video ended after {scan.frames_scanned} of {info.frame_count} frames (truncated?)"
    scan.sightings = sorted(codes.values(), key=lambda s: s.encoded_ns)
    return scan


def check_tail(path: Path, frame_count: int) -> tuple[float | None, str | None]:
    """The container time (s) of the last frame, decoded from the last keyframe.

    Returns (it, None) or (None, why not). A file cut short after its index was written (or with a
    damaged end) claims frames it cannot deliver; decoding only the end is cheap, unlike decoding the
    whole video.
    """
    if frame_count <= 0:
        return None, "container reports no frames"
    try:
        return last_frame_time(path), None
    except VideoFormatError as error:
        return None, str(error)
