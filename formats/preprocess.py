"""Preprocessing shared by the dataset stage, training and a policy's live observations.

One set of functions, so what a policy sees when it acts equals what it was trained on:
image crop/resize/JPEG, pad stacking, tactile calibration (absolute scale), fixed colormap.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import simplejpeg

from touchwild.formats.pads import PAD_SHAPE

IMAGE_SIZE = 224
JPEG_QUALITY = 90
# Calibration defaults, shared by the dataset stage and live observations (one place holds them).
SCALE_COUNTS = 600.0  # counts above baseline that read 1.0 (saturation)
DEADBAND_COUNTS = 15.0  # counts above baseline still read as no contact
QUIET_SHARE = 0.2  # share of the quietest pad frames taken as contact-free


@dataclass(frozen=True)
class ImagePrep:
    """Square center crop (a share of the shorter side), then resize."""

    size_px: int = IMAGE_SIZE
    crop_fraction: float = 1.0


def prepare_image(image_bgr: np.ndarray, prep: ImagePrep = ImagePrep()) -> np.ndarray:
    """(H, W, 3) uint8 BGR camera frame -> (S, S, 3) uint8 RGB model input."""
    top, left, side = _center_square(*image_bgr.shape[:2], prep.crop_fraction)
    square = image_bgr[top : top + side, left : left + side]  # (side, side, 3)
    return cv2.cvtColor(_downscale(square, prep.size_px), cv2.COLOR_BGR2RGB)


def prepare_i420(planes: np.ndarray, prep: ImagePrep = ImagePrep()) -> np.ndarray:
    """(H * 3 // 2, W) uint8 planar YUV 4:2:0 video frame (Y, then U and V at half size) -> the
    (S * 3 // 2, S) planes of the model input: `prepare_image`'s crop and resize, on each plane.

    The dataset reads decoded video this way and JPEG-encodes the planes as they are
    (`encode_jpeg_i420`): converting whole frames to BGR first costs as much as decoding them.
    The colour keeps half the output's resolution, as a 4:2:0 JPEG of `prepare_image`'s stores it.
    """
    size = prep.size_px
    if size % 2:
        raise ValueError(
            f"image size {size} px is odd; 4:2:0 frames resize to even sizes only (use e.g. {size + 1})"
        )
    height, width = planes.shape[0] * 2 // 3, planes.shape[1]
    top, left, side = _center_square(height, width, prep.crop_fraction, even=True)
    chroma = planes[height:].reshape(2, height // 2, width // 2)  # (2, H/2, W/2) U, V
    out = np.empty((size * 3 // 2, size), np.uint8)
    _downscale(planes[top : top + side, left : left + side], size, out[:size])  # Y (S, S)
    for plane, target in zip(chroma, out[size:].reshape(2, size // 2, size // 2)):  # U, V (S/2, S/2)
        _downscale(plane[top // 2 : (top + side) // 2, left // 2 : (left + side) // 2], size // 2, target)
    return out


def _center_square(height: int, width: int, crop_fraction: float, even: bool = False) -> tuple[int, int, int]:
    """(top, left, side) of the centred square crop; with `even`, all three even (4:2:0 chroma)."""
    side = int(round(min(height, width) * crop_fraction))
    top, left = (height - side) // 2, (width - side) // 2
    if even:
        side, top, left = max(2, side & ~1), top & ~1, left & ~1
    return top, left, side


def _downscale(square: np.ndarray, size_px: int, out: np.ndarray | None = None) -> np.ndarray:
    """Anti-aliased resize of a square image: exact 2x area steps (fast), then one last step,
    into `out` ((size_px, size_px[, C]), contiguous) where given."""
    while square.shape[0] >= 2 * size_px:
        half = square.shape[0] // 2
        square = cv2.resize(square, (half, half), interpolation=cv2.INTER_AREA)  # (side/2, side/2[, C])
    interpolation = cv2.INTER_AREA if square.shape[0] >= 1.5 * size_px else cv2.INTER_LINEAR
    return cv2.resize(square, (size_px, size_px), dst=out, interpolation=interpolation)


def encode_jpeg(image_rgb: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    ok, data = cv2.imencode(
        ".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError("JPEG encoding failed")
    return data.tobytes()


def encode_jpeg_i420(planes: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    """(S * 3 // 2, S) video-range 4:2:0 planes -> JPEG bytes, with no colour conversion: a JPEG
    stores BT.601 YCbCr 4:2:0 too, at full range, so only the levels are stretched (lookup tables).
    Decodes to what the JPEG of the planes' RGB (BT.601) gives, within JPEG's own error."""
    size = planes.shape[1]
    y = cv2.LUT(planes[:size], _LUMA_TO_FULL)  # (S, S)
    u, v = cv2.LUT(planes[size:], _CHROMA_TO_FULL).reshape(2, size // 2, size // 2)
    return simplejpeg.encode_jpeg_yuv_planes(
        y, np.ascontiguousarray(u), np.ascontiguousarray(v), quality=quality
    )


_LEVELS = np.arange(256, dtype=np.float64)
_LUMA_TO_FULL = np.clip(np.round((_LEVELS - 16) * 255 / 219), 0, 255).astype(
    np.uint8
)  # video range 16..235 -> 0..255
_CHROMA_TO_FULL = np.clip(np.round((_LEVELS - 128) * 255 / 224 + 128), 0, 255).astype(
    np.uint8
)  # 16..240 -> 0..255


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG bytes -> (H, W, 3) uint8 RGB (libjpeg-turbo straight to RGB: half of OpenCV's
    decode-then-convert time, the same pixels)."""
    try:
        return simplejpeg.decode_jpeg(data, colorspace="RGB")
    except ValueError as error:
        raise ValueError(f"not a decodable JPEG ({error})") from None


@dataclass(frozen=True)
class PadCalibration:
    """Counts -> [0, 1] at an absolute scale: one baseline per taxel, one scale per sensor.

    value = clip((raw - baseline - deadband_counts) / scale_counts, 0, 1). The scale is fixed for
    the sensor (never the frame's own maximum), so a light touch stays light; 1.0 is saturation.
    """

    sensor_id: str
    baseline: np.ndarray  # (12, 32) float32 counts with no contact
    scale_counts: float
    deadband_counts: float

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """(..., 12, 32) ADC counts -> (..., 12, 32) float32 in [0, 1]."""
        above = raw.astype(np.float32) - self.baseline - self.deadband_counts
        return np.clip(above / self.scale_counts, 0.0, 1.0)

    def to_dict(self) -> dict:
        return {
            "sensor_id": self.sensor_id,
            "baseline": np.round(self.baseline, 3).tolist(),
            "scale_counts": self.scale_counts,
            "deadband_counts": self.deadband_counts,
        }

    @classmethod
    def from_dict(cls, data: dict) -> PadCalibration:
        baseline = np.asarray(data["baseline"], np.float32).reshape(PAD_SHAPE)
        return cls(data["sensor_id"], baseline, float(data["scale_counts"]), float(data["deadband_counts"]))


def fit_baseline(raw: np.ndarray, quiet_share: float = QUIET_SHARE) -> np.ndarray:
    """Per-taxel baseline from the quietest frames: (N, 12, 32) counts -> (12, 32) float32.

    The frames whose total count is in the lowest `quiet_share` are taken as contact-free (a
    demo opens with the QR lead-in, fingers open); their per-taxel median is the baseline.
    """
    if len(raw) == 0:
        raise ValueError("no frames to fit a baseline from")
    totals = raw.reshape(len(raw), -1).sum(axis=1)  # (N,)
    quiet = raw[totals <= np.quantile(totals, quiet_share)]  # (M, 12, 32)
    return np.median(quiet, axis=0).astype(np.float32)


def stack_pads(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(..., 12, 32) left and right -> (..., 24, 32): left in rows 0-11, right in rows 12-23."""
    return np.concatenate([left, right], axis=-2)


def _viridis_lut() -> np.ndarray:
    bgr = cv2.applyColorMap(
        np.arange(256, dtype=np.uint8).reshape(256, 1), cv2.COLORMAP_VIRIDIS
    )  # (256, 1, 3)
    return bgr[:, 0, ::-1].astype(np.float32) / 255.0  # (256, 3) RGB in [0, 1]


COLORMAP_LUT = _viridis_lut()


def colormap(tactile: np.ndarray) -> np.ndarray:
    """(..., H, W) values in [0, 1] -> (..., 3, H, W) float32 RGB through the fixed viridis table."""
    index = np.clip(np.rint(tactile * 255.0), 0, 255).astype(np.intp)
    rgb = COLORMAP_LUT[index]  # (..., H, W, 3)
    return np.moveaxis(rgb, -1, -3)
