"""The wrist camera as a GoPro-like fisheye: render a wide pinhole view, warp it once per frame.

Model: equidistant fisheye, ``r = f * theta``, with ``f`` set by the horizontal field of view.
The pinhole render covers a narrower cone than the fisheye's corners, so the corners stay
black, as a fisheye lens's image circle leaves them. The remap tables are computed once.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import mujoco
import numpy as np


@dataclass(frozen=True)
class FisheyeConfig:
    width_px: int = 288  # the dataset crops and resizes to 224
    height_px: int = 216
    hfov_deg: float = 120.0  # fisheye horizontal field of view (a GoPro 9 "wide" is ~118)
    render_width_px: int = 352  # pinhole render, before the warp: its pixel count is the cost
    render_height_px: int = 264
    render_vfov_deg: float = 105.0  # pinhole vertical field of view (MuJoCo's fovy)
    multisamples: int = 0  # MSAA off: it doubles the software renderer's time


def fisheye_maps(cfg: FisheyeConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel lookup from the fisheye image into the pinhole render, plus the valid mask.

    Returns map_x, map_y (H, W) float32 and mask (H, W) bool.
    """
    f_fish = (cfg.width_px / 2) / np.radians(cfg.hfov_deg / 2)
    f_pin = (cfg.render_height_px / 2) / np.tan(np.radians(cfg.render_vfov_deg / 2))
    u, v = np.meshgrid(
        np.arange(cfg.width_px) + 0.5 - cfg.width_px / 2, np.arange(cfg.height_px) + 0.5 - cfg.height_px / 2
    )  # (H, W)
    r = np.hypot(u, v)
    theta = r / f_fish
    valid = theta < np.radians(89.0)
    scale = np.where(r > 0, f_pin * np.tan(np.minimum(theta, np.radians(89.0))) / np.maximum(r, 1e-9), 0)
    map_x = (u * scale + cfg.render_width_px / 2 - 0.5).astype(np.float32)
    map_y = (v * scale + cfg.render_height_px / 2 - 0.5).astype(np.float32)
    inside = (
        (map_x >= 0) & (map_x <= cfg.render_width_px - 1) & (map_y >= 0) & (map_y <= cfg.render_height_px - 1)
    )
    return map_x, map_y, valid & inside


class FisheyeCamera:
    """Offscreen renderer of one named MuJoCo camera, warped to a fisheye BGR image."""

    def __init__(self, model: mujoco.MjModel, camera: str, cfg: FisheyeConfig = FisheyeConfig()):
        self.cfg = cfg
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise KeyError(f"no camera named {camera!r} in the model")
        model.cam_fovy[cam_id] = cfg.render_vfov_deg
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = cfg.multisamples
        self.camera = camera
        try:
            self.renderer = mujoco.Renderer(model, cfg.render_height_px, cfg.render_width_px)
        except Exception as err:  # MuJoCo raises FatalError/RuntimeError without a GL backend
            raise RuntimeError(
                f"no offscreen OpenGL for the wrist camera ({err}); set "
                "MUJOCO_GL=egl (libegl1) or MUJOCO_GL=osmesa (libosmesa6) "
                "before mujoco is imported"
            ) from err
        self.scene_option = mujoco.MjvOption()
        self.scene_option.flags[mujoco.mjtVisFlag.mjVIS_STATIC] = True
        map_x, map_y, mask = fisheye_maps(cfg)
        map_x[~mask] = -1.0  # outside the image circle: the constant border, black
        map_y[~mask] = -1.0
        self.map_x, self.map_y = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)  # fixed-point: faster

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8 BGR fisheye view of the current state."""
        self.renderer.update_scene(data, camera=self.camera, scene_option=self.scene_option)
        rgb = self.renderer.render()  # (h, w, 3) RGB
        warped = cv2.remap(
            rgb, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
        return cv2.cvtColor(warped, cv2.COLOR_RGB2BGR)

    def close(self) -> None:
        self.renderer.close()
