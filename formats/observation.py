"""The observation a policy receives, and the one converter that makes it.

Both sides that feed a policy call :func:`policy_observation`: the dataset reader
(``touchwild.models.reader``, on rows of the dataset with their JPEG decoded) and the closed-loop
env (``touchwild.sim.env``, on its live steps), so what a policy sees when it acts is what it was
trained on. Their raw steps are already through the dataset's preprocessing
(``touchwild.formats.preprocess``), one per obs step:

- image: (H, W, 3) uint8 RGB, cropped and resized, JPEG round-tripped;
- tactile: (24, 32) float32 calibrated, left pad in rows 0-11 (or the dataset's 768 values);
- pose: (7,) x, y, z, qx, qy, qz, qw (the camera, OpenCV axes, as the dataset's ``pose``);
- gripper_width: metres, the gripper's own width reading (trajectory.csv's): at the finger bases,
  which close past an object the compliant fingers squeeze (in the sim the servo setpoint,
  ``World.finger_base_width``), so it is also the width to command.

The policy's observation stacks To steps (the obs horizon), oldest first, the current step last:

| key | shape | dtype | meaning |
| --- | --- | --- | --- |
| ``image`` | (To, 3, H, W) | float32 | RGB in [0, 1] |
| ``tactile`` | (To, 1, 24, 32) | float32 | calibrated, in [0, 1], absolute scale |
| ``pose`` | (To, 9) | float32 | each step's pose in the current step's frame: xyz (m), rotation 6D |
| ``gripper_width`` | (To, 1) | float32 | metres |

The pose is relative, as UMI's proprioception is: the current step reads (0, 0, 0, 1, 0, 0, 0, 1, 0)
and earlier steps say how the camera moved since (``touchwild.formats.actions.relative_pose``, the
form of the actions). Images are optional (``image=None``) for tactile- or pose-only readers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.formats.actions import POSE_DIM, RELATIVE_POSE_DIM, relative_pose
from touchwild.formats.pads import TACTILE_SHAPE, TACTILE_TAXELS
from touchwild.formats.preprocess import IMAGE_SIZE


@dataclass(frozen=True)
class ObsKey:
    """One key of the policy's observation: a step's shape (after the leading To) and dtype."""

    shape: tuple[int, ...]
    dtype: type
    meaning: str


def observation_spec(image_size_px: int = IMAGE_SIZE) -> dict[str, ObsKey]:
    """The keys a policy receives, for images of `image_size_px` (the dataset's `image_size_px`)."""
    return {
        "image": ObsKey((3, image_size_px, image_size_px), np.float32, "RGB in [0, 1]"),
        "tactile": ObsKey((1, *TACTILE_SHAPE), np.float32, "calibrated pads in [0, 1], left on top"),
        "pose": ObsKey((RELATIVE_POSE_DIM,), np.float32, "pose in the current step's frame: xyz, rot6d"),
        "gripper_width": ObsKey((1,), np.float32, "gripper width, metres"),
    }


def image_obs(rgb: np.ndarray) -> np.ndarray:
    """(..., H, W, 3) uint8 RGB -> (..., 3, H, W) float32 in [0, 1]."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim < 3 or rgb.shape[-1] != 3:
        raise ValueError(f"images are (..., H, W, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
    return np.moveaxis(rgb, -1, -3).astype(np.float32) * np.float32(1 / 255)


def tactile_obs(tactile: np.ndarray) -> np.ndarray:
    """(N, 24, 32) stacked pads or (N, 768) dataset rows -> (N, 1, 24, 32) float32."""
    tactile = np.asarray(tactile)
    if tactile.shape[-2:] != TACTILE_SHAPE and tactile.shape[-1:] != (TACTILE_TAXELS,):
        raise ValueError(
            f"tactile is (N, {TACTILE_SHAPE[0]}, {TACTILE_SHAPE[1]}) or (N, {TACTILE_TAXELS}), "
            f"got {tactile.shape}"
        )
    return tactile.astype(np.float32, copy=False).reshape(-1, 1, *TACTILE_SHAPE)


def proprio_obs(pose: np.ndarray, gripper_width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(To, 7) absolute poses and (To,) widths -> (To, 9) poses in the last step's frame, (To, 1)."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 2 or pose.shape[1] != POSE_DIM:
        raise ValueError(f"poses are (To, {POSE_DIM}) x, y, z, qx, qy, qz, qw, got {pose.shape}")
    relative = np.stack([relative_pose(pose[-1], p) for p in pose]).astype(np.float32)  # (To, 9)
    width = np.asarray(gripper_width, dtype=np.float32).reshape(len(pose), 1)  # (To, 1)
    return relative, width


def policy_observation(
    tactile: np.ndarray, pose: np.ndarray, gripper_width: np.ndarray, image: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """To raw steps, oldest first -> the policy's observation (keys of :func:`observation_spec`).

    `tactile` (To, 24, 32) or (To, 768); `pose` (To, 7); `gripper_width` (To,); `image`
    (To, H, W, 3) uint8 RGB or None (then the observation has no ``image``).
    """
    obs = {"tactile": tactile_obs(tactile)}  # (To, 1, 24, 32)
    obs["pose"], obs["gripper_width"] = proprio_obs(pose, gripper_width)  # (To, 9), (To, 1)
    if image is not None:
        obs["image"] = image_obs(image)  # (To, 3, H, W)
    steps = {key: len(value) for key, value in obs.items()}
    if len(set(steps.values())) != 1:
        raise ValueError(f"every key needs the same number of steps, got {steps}")
    return obs
