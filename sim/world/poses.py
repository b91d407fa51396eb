"""Quaternion helpers in MuJoCo's (w, x, y, z) order, plain numpy."""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def axis_angle(axis, angle_rad: float) -> np.ndarray:
    """Rotation of ``angle_rad`` about ``axis``."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle_rad / 2)], np.sin(angle_rad / 2) * axis])


def yaw(angle_rad: float) -> np.ndarray:
    """Rotation about world z: a top-down gripper turned by ``angle_rad``."""
    return axis_angle((0, 0, 1), angle_rad)


def rotate(q: np.ndarray, v) -> np.ndarray:
    """Rotate vector ``v`` by unit quaternion ``q``."""
    qv = np.concatenate([[0.0], np.asarray(v, dtype=float)])
    conj = q * np.array([1, -1, -1, -1])
    return quat_mul(quat_mul(q, qv), conj)[1:]


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation from a (s=0) to b (s=1), shortest way."""
    dot = float(np.dot(a, b))
    if dot < 0:
        b, dot = -b, -dot
    if dot > 0.9995:
        out = a + s * (b - a)
        return out / np.linalg.norm(out)
    theta = np.arccos(dot)
    return (np.sin((1 - s) * theta) * a + np.sin(s * theta) * b) / np.sin(theta)


def to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo order to the raw format's (qx, qy, qz, qw)."""
    return np.array([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])
