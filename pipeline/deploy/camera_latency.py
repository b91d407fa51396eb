"""The camera's latency, measured once with the QR clock page (`touchwild capture qr-clock`).

Hold the page before the gripper's camera; each frame that shows a code arrived at host time a
and shows the code drawn at e (the host clock, the code's payload), lit from e + L (L the
display's `qr_display_latency_ms`) until the next code, one code period P later (the page draws
30 codes a second). So a - (e + L) = latency + u, u in [0, P]: over many frames, the latency is
the median less P / 2 (the arrival of a frame is its capture plus the latency, as `camera.py`
stamps it). What it prints is `latency.camera_ms` of a deployment's --config.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from touchwild.formats.qr_payload import decode_payload
from touchwild.pipeline.deploy.camera import open_capture
from touchwild.pipeline.sync.qr_scan import QrScanParams, decode_frame

PAGE_CODE_PERIOD_MS = 1000 / 30  # capture/qr_clock.html's REFRESH_HZ


@dataclass(frozen=True)
class LatencyEstimate:
    latency_ms: float  # the camera's: arrival minus capture
    frames: int  # frames that showed a code
    spread_ms: tuple[float, float]  # p10, p90 of arrival minus lit time (latency + up to a period)


def code_time_ns(frame_bgr: np.ndarray, params: QrScanParams = QrScanParams()) -> int | None:
    """The host time the QR clock code in (H, W, 3) BGR `frame_bgr` encodes, or None."""
    found, _, _ = decode_frame(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY), params)
    times = [decode_payload(text) for text, _ in found]
    times = [t for t in times if t is not None]
    return times[0] if times else None


def estimate(
    sightings: list[tuple[int, int]],
    display_latency_ms: float = 0.0,
    code_period_ms: float = PAGE_CODE_PERIOD_MS,
) -> LatencyEstimate:
    """(arrival_ns, code_time_ns) per frame that showed a code -> the camera's latency."""
    if len(sightings) < 5:
        raise ValueError(
            f"{len(sightings)} frames showed a QR clock code; hold the page (touchwild capture qr-clock) "
            "before the camera, filling a third of the frame, in even light"
        )
    lag_ms = np.array([(a - e) / 1e6 - display_latency_ms for a, e in sightings])  # (N,) latency + u
    low, high = np.percentile(lag_ms, [10, 90])
    return LatencyEstimate(
        float(np.median(lag_ms) - code_period_ms / 2), len(lag_ms), (float(low), float(high))
    )


def measure(source: str, seconds: float, display_latency_ms: float = 0.0) -> LatencyEstimate:
    """Read `source` (a device or file, as --camera) for `seconds`, decoding every frame."""
    capture = open_capture(source)
    sightings = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ok, frame = capture.read()  # (H, W, 3) BGR
            arrival = time.time_ns()
            if not ok:
                break
            code = code_time_ns(frame)
            if code is not None:
                sightings.append((arrival, code))
    finally:
        capture.release()
    return estimate(sightings, display_latency_ms)
