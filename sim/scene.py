"""OpenCV drawing of a tabletop seen by the wrist camera: textured table, boxes, gripper fingers.

A pinhole camera over the table plane Z = 0 (world frame, metres). The table is one texture
warped by the plane's homography; boxes are drawn from their projected corners; the fingers are
fixed in the camera frame and open to the gripper width.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FRAME_WH = (640, 480)
FOCAL_PX = 420.0
TEXTURE_PX = 1024
TABLE_EXTENT_M = (-0.7, 0.7, -0.5, 0.9)  # x min, x max, y min, y max
FINGERTIP_CAM_M = np.array([0.0, 0.035, 0.14])  # the point between the pads, camera frame

ENVIRONMENTS = {  # base BGR, pattern, wall BGR, light gain
    "lab": ((200, 200, 195), "tiles", (90, 90, 95), 1.05),
    "kitchen": ((70, 110, 160), "wood", (60, 70, 80), 0.95),
    "market": ((60, 120, 90), "cloth", (40, 60, 70), 0.85),
    "office": ((150, 150, 160), "paper", (100, 95, 90), 1.0),
}


@dataclass(frozen=True)
class Box:
    center_m: np.ndarray  # (3,) world
    size_m: np.ndarray  # (3,) x, y, z extents
    color_bgr: tuple[int, int, int]


def intrinsics() -> np.ndarray:
    width, height = FRAME_WH
    return np.array([[FOCAL_PX, 0, width / 2], [0, FOCAL_PX, height / 2], [0, 0, 1]])


def camera_rotation(yaw_rad: float, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """(3, 3) camera -> world; columns: image right, image down, optical axis. Pitch is downwards."""
    forward = np.array(
        [np.sin(yaw_rad) * np.cos(pitch_rad), np.cos(yaw_rad) * np.cos(pitch_rad), -np.sin(pitch_rad)]
    )
    right = np.array([np.cos(yaw_rad), -np.sin(yaw_rad), 0.0])
    down = np.cross(forward, right)
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    return np.stack([c * right + s * down, -s * right + c * down, forward], axis=1)


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion x, y, z, w with w >= 0."""
    m = rotation
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def table_texture(environment: str, rng: np.random.Generator) -> np.ndarray:
    """(T, T, 3) uint8 BGR texture of the table for `environment`, with printed clutter."""
    base, pattern, _, _ = ENVIRONMENTS[environment]
    n = TEXTURE_PX
    low = cv2.resize(
        rng.normal(0, 1, (n // 32, n // 32)).astype(np.float32), (n, n), interpolation=cv2.INTER_CUBIC
    )
    fine = rng.normal(0, 1, (n, n)).astype(np.float32)
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    if pattern == "wood":
        shade = 18 * np.sin(yy / 9.0 + 3 * low) + 6 * fine
    elif pattern == "tiles":
        shade = -60 * ((xx % 128 < 3) | (yy % 128 < 3)) + 8 * low + 4 * fine
    elif pattern == "cloth":
        shade = 12 * np.sin(xx / 2.5) * np.sin(yy / 2.5) + 14 * low + 5 * fine
    else:
        shade = 10 * low + 4 * fine
    image = np.clip(np.float32(base)[None, None] + shade[..., None], 0, 255).astype(np.uint8)
    for _ in range(14):  # printed clutter: labels, stains, sheets, so motion is visible everywhere
        color = tuple(int(c) for c in rng.integers(20, 235, 3))
        x, y = (int(v) for v in rng.integers(0, n, 2))
        if rng.random() < 0.5:
            w, h = (int(v) for v in rng.integers(20, 140, 2))
            cv2.rectangle(image, (x, y), (x + w, y + h), color, -1 if rng.random() < 0.7 else 4)
        else:
            cv2.circle(image, (x, y), int(rng.integers(10, 60)), color, -1, lineType=cv2.LINE_AA)
    return image


def _texture_to_world() -> np.ndarray:
    """(3, 3) texture pixel (u, v, 1) -> world (X, Y, 1) on the table."""
    x0, x1, y0, y1 = TABLE_EXTENT_M
    return np.array([[(x1 - x0) / TEXTURE_PX, 0, x0], [0, (y1 - y0) / TEXTURE_PX, y0], [0, 0, 1]])


def project(points_m: np.ndarray, position_m: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 2) pixels (points behind the camera are pushed far away)."""
    cam = (points_m - position_m) @ rotation  # (N, 3) camera frame
    depth = np.maximum(cam[:, 2], 1e-3)
    k = intrinsics()
    return np.stack([k[0, 0] * cam[:, 0] / depth + k[0, 2], k[1, 1] * cam[:, 1] / depth + k[1, 2]], axis=1)


def _draw_box(
    image: np.ndarray, box: Box, position_m: np.ndarray, rotation: np.ndarray, light: float
) -> None:
    signs = np.array(
        [[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)], np.float64
    )  # (8, 3)
    corners = box.center_m + signs * box.size_m / 2  # (8, 3)
    pixels = project(corners, position_m, rotation).astype(np.int32)  # (8, 2)
    color = np.float32(box.color_bgr) * light
    cv2.fillConvexPoly(image, cv2.convexHull(pixels), tuple(float(c) for c in color * 0.6), cv2.LINE_AA)
    top = pixels[[4, 5, 7, 6]]
    cv2.fillConvexPoly(image, top, tuple(float(c) for c in np.minimum(color * 1.1, 255)), cv2.LINE_AA)
    cv2.polylines(image, [top], True, (20, 20, 20), 1, cv2.LINE_AA)


def _draw_fingers(image: np.ndarray, width_m: float) -> None:
    k = intrinsics()
    for side in (-1.0, 1.0):
        x = side * width_m / 2
        cam = np.array(
            [
                [x, 0.045, 0.16],
                [x + side * 0.012, 0.045, 0.16],
                [x + side * 0.03, 0.09, 0.04],
                [x + side * 0.005, 0.09, 0.04],
            ]
        )
        pixels = np.stack(
            [k[0, 0] * cam[:, 0] / cam[:, 2] + k[0, 2], k[1, 1] * cam[:, 1] / cam[:, 2] + k[1, 2]], axis=1
        )
        cv2.fillConvexPoly(image, pixels.astype(np.int32), (35, 35, 40), cv2.LINE_AA)
        pad = pixels[[0, 3]].mean(axis=0) * 0.3 + pixels[0] * 0.7
        cv2.circle(image, tuple(int(v) for v in pad), 6, (40, 150, 220), -1, cv2.LINE_AA)  # the tactile pad


def render_scene(
    texture: np.ndarray,
    environment: str,
    position_m: np.ndarray,
    rotation: np.ndarray,
    boxes: list[Box],
    width_m: float,
) -> np.ndarray:
    """(H, W, 3) uint8 BGR wrist-camera view."""
    _, _, wall, light = ENVIRONMENTS[environment]
    plane = intrinsics() @ np.column_stack([rotation.T[:, 0], rotation.T[:, 1], -rotation.T @ position_m])
    homography = plane @ _texture_to_world()
    image = cv2.warpPerspective(texture, homography, FRAME_WH, flags=cv2.INTER_LINEAR, borderValue=wall)
    if light != 1.0:
        image = cv2.convertScaleAbs(image, alpha=light)
    depth = [float(np.linalg.norm(b.center_m - position_m)) for b in boxes]
    for index in np.argsort(depth)[::-1]:  # far to near
        _draw_box(image, boxes[index], position_m, rotation, light)
    _draw_fingers(image, width_m)
    return image
