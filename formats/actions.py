"""UMI's relative action representation: target pose in the current pose's frame, plus width.

An action is a (10,) float vector: the target's position in the reference frame (3, metres),
the target's rotation in that frame as 6D (its matrix's first two columns, Zhou et al. 2019, as
UMI and diffusion_policy use; decoded by Gram-Schmidt), and the gripper width command (metres).
Poses are (7,) x, y, z, qx, qy, qz, qw, the dataset's ``pose`` column (the camera, OpenCV axes).
A policy's proprioception uses the same form without the width: each observed pose in the
current pose's frame (:func:`relative_pose`, (9,)). The dataset, the models and the env share it.
A policy's action chunk is relative to one anchor (the pose it observed); :func:`rebase_action`
expresses each of its targets relative to another reference (a controller's own setpoint).
"""

from __future__ import annotations

import numpy as np

POSE_DIM = 7  # x, y, z, qx, qy, qz, qw
RELATIVE_POSE_DIM = 9  # position (3) + rotation 6D (6)
ACTION_DIM = RELATIVE_POSE_DIM + 1  # + gripper width


def quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat_xyzw(m: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) x, y, z, w (w >= 0), Shepperd's method."""
    t = np.trace(m)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    q = np.array(q)
    return q if q[3] >= 0 else -q


def axis_angle_to_quat_xyzw(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle (unit axis times angle in radians, UMI's `eef_rot_axis_angle`) ->
    (..., 4) x, y, z, w with w >= 0, as :func:`mat_to_quat_xyzw` gives."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)  # (..., 1)
    # sin(angle / 2) / angle, its limit 1/2 (within float64) below 1e-8 rad
    scale = np.where(angle > 1e-8, np.sin(angle / 2) / np.maximum(angle, 1e-300), 0.5)
    quat = np.concatenate([rotvec * scale, np.cos(angle / 2)], axis=-1)  # (..., 4)
    return np.where(quat[..., 3:] < 0, -quat, quat)


def pose_to_mat(pose: np.ndarray) -> np.ndarray:
    """(7,) pose -> (4, 4) homogeneous transform."""
    out = np.eye(4)
    out[:3, :3] = quat_xyzw_to_mat(pose[3:7])
    out[:3, 3] = pose[:3]
    return out


def mat_to_pose(m: np.ndarray) -> np.ndarray:
    return np.concatenate([m[:3, 3], mat_to_quat_xyzw(m[:3, :3])])


def rot6d_to_mat(r6: np.ndarray) -> np.ndarray:
    """(6,) first two columns -> (3, 3) rotation (Gram-Schmidt)."""
    a, b = np.asarray(r6[:3], float), np.asarray(r6[3:6], float)
    x = a / np.linalg.norm(a)
    y = b - np.dot(x, b) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def relative_pose(reference: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(7,) reference and target poses -> (9,) target in the reference's frame: xyz, rotation 6D."""
    rel = np.linalg.inv(pose_to_mat(reference)) @ pose_to_mat(target)  # (4, 4)
    return np.concatenate([rel[:3, 3], rel[:3, 0], rel[:3, 1]])


def relative_action(reference: np.ndarray, target: np.ndarray, width_m: float) -> np.ndarray:
    """(7,) reference and target poses -> (10,) action that reaches ``target`` from ``reference``."""
    return np.concatenate([relative_pose(reference, target), [width_m]])


def apply_action(reference: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, float]:
    """(7,) reference pose and (10,) action -> target pose (7,) and width command."""
    action = np.asarray(action, dtype=float)
    if action.shape != (ACTION_DIM,) or not np.all(np.isfinite(action)):
        raise ValueError(
            f"an action is {ACTION_DIM} finite floats (xyz, rot6d, width), got shape {action.shape}"
        )
    rel = np.eye(4)
    rel[:3, :3] = rot6d_to_mat(action[3:9])
    rel[:3, 3] = action[:3]
    return mat_to_pose(pose_to_mat(reference) @ rel), float(action[9])


def rebase_action(anchor_pose: np.ndarray, action: np.ndarray, reference_pose: np.ndarray) -> np.ndarray:
    """(10,) action relative to ``anchor_pose`` -> the same target relative to ``reference_pose``.

    The width is unchanged; ``apply_action(reference_pose, out)`` reaches the target of
    ``apply_action(anchor_pose, action)``. Rebasing onto the anchor itself returns the action (its
    rotation 6D Gram-Schmidt-normalised, as ``apply_action`` decodes it). For an action chunk
    predicted relative to the pose the policy observed, run by a controller whose actions are
    relative to its own setpoint.
    """
    target, width = apply_action(anchor_pose, action)
    return relative_action(reference_pose, target, width)


def lead_chunk(chunk: np.ndarray, rows: float) -> np.ndarray:
    """(Ta, 10) chunk -> row j replaced by the chunk at row j + ``rows`` (linear between rows, the
    last row held): commands that lead a lagging hand. Linear in the rotation 6D too, which
    ``apply_action`` decodes by Gram-Schmidt. ``rows`` 0 returns the chunk."""
    if rows < 0:
        raise ValueError(f"a chunk is led by rows >= 0, got {rows}")
    at = np.minimum(np.arange(len(chunk)) + rows, len(chunk) - 1)  # (Ta,)
    low = np.floor(at).astype(int)
    high = np.minimum(low + 1, len(chunk) - 1)
    share = (at - low)[:, None]  # (Ta, 1)
    return (1 - share) * chunk[low] + share * chunk[high]
