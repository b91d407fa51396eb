"""A cheap OpenCV-drawn DemoSource: reach an object, grasp it, move it, let go.

Deterministic from the DemoSpec's seed. The camera follows a minimum-jerk path; the gripper
closes on the object, the pads feel a contact blob whose force follows the squeeze (plus a
task-specific pattern while holding), the object moves with the fingers until released.
Task and environment names select the object, the force pattern and the table's look.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from touchwild.formats.pads import ADC_MAX, PAD_COLS, PAD_ROWS
from touchwild.sim.scene import (
    ENVIRONMENTS,
    FINGERTIP_CAM_M,
    Box,
    camera_rotation,
    quaternion_xyzw,
    render_scene,
    table_texture,
)
from touchwild.sim.source import DemoSpec

OPEN_WIDTH_M = 0.085
STIFFNESS_N_PER_M = 900.0  # pad + object compliance: force per metre of squeeze


@dataclass(frozen=True)
class TaskSpec:
    object_size_m: tuple[float, float, float]  # x (gripped across), y, z
    color_bgr: tuple[int, int, int]
    squeeze_m: float  # closing past first contact
    blob_sigma_taxels: tuple[float, float]  # rows, cols
    pattern: str  # force while holding: "steady", "push", "pulse"


TASKS = {
    "test_tube_collection": TaskSpec((0.016, 0.016, 0.11), (200, 220, 230), 0.008, (1.5, 6.0), "steady"),
    "pencil_insertion": TaskSpec((0.008, 0.008, 0.15), (40, 180, 230), 0.006, (1.0, 8.0), "push"),
    "fluid_transfer": TaskSpec((0.014, 0.014, 0.12), (220, 160, 60), 0.007, (1.5, 4.0), "pulse"),
    "cube_pick": TaskSpec((0.05, 0.05, 0.05), (60, 60, 200), 0.010, (3.5, 5.0), "steady"),
}


def _smoothstep(x: float) -> float:
    """Minimum-jerk profile on [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


class ProceduralDemo:
    """One demonstration; implements touchwild.sim.source.DemoSource."""

    def __init__(self, spec: DemoSpec):
        if spec.task not in TASKS or spec.environment not in ENVIRONMENTS:
            raise ValueError(
                f"procedural source knows tasks {sorted(TASKS)} and environments {sorted(ENVIRONMENTS)}; "
                f"got task {spec.task!r}, environment {spec.environment!r}; "
                "fix the sim: section of params.yaml"
            )
        rng = np.random.default_rng(spec.seed)
        self.spec, self.duration_s, self.task = spec, spec.duration_s, TASKS[spec.task]
        self._texture = table_texture(spec.environment, rng)
        size = np.array(self.task.object_size_m)
        self._target = Box(
            np.array([rng.uniform(-0.1, 0.1), rng.uniform(0.25, 0.4), size[2] / 2]), size, self.task.color_bgr
        )
        self._others = [
            Box(
                np.array([rng.uniform(-0.35, 0.35), rng.uniform(0.1, 0.6), s / 2]),
                np.array([s * 1.3, s, s]),
                tuple(int(c) for c in rng.integers(30, 230, 3)),
            )
            for s in rng.uniform(0.03, 0.07, 3)
        ]
        self._place = self._target.center_m + [rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.05), 0.0]
        self._angles = (
            rng.uniform(-0.15, 0.15),
            rng.uniform(0.95, 1.1),
            rng.uniform(-0.08, 0.08),
        )  # yaw, pitch, roll
        rotation = camera_rotation(*self._angles)
        self._grasp_cam = self._target.center_m - rotation @ FINGERTIP_CAM_M
        self._start_cam = self._grasp_cam + [rng.uniform(-0.08, 0.08), -0.12, 0.12]
        self._tremor = rng.uniform(0.3, 1.5, 3), rng.uniform(0, 2 * np.pi, 3)
        self._pattern_hz = rng.uniform(0.8, 2.0)
        self._baselines = np.stack([_pad_baseline(sid) for sid in spec.sensor_ids])  # (2, 12, 32)
        self._blob_center = rng.uniform([4.0, 10.0], [8.0, 22.0])  # rows, cols on the pad
        self._force_balance = rng.uniform(0.85, 1.15)  # left / right
        d = spec.duration_s
        self._phases = {
            "approach": 0.3 * d,
            "close": 0.55 * d,
            "move": 0.63 * d,
            "place": 0.85 * d,
            "release": 0.9 * d,
            "release_end": d,
        }
        self._t = 0.0

    # --- kinematics -------------------------------------------------------------------------
    def advance(self, t_s: float) -> None:
        if t_s < self._t - 1e-9:
            raise ValueError(f"advance({t_s}) went back from {self._t}: sources move forward in time only")
        self._t = min(max(t_s, 0.0), self.duration_s)

    def _progress(self, start: str, end: str) -> float:
        return _smoothstep((self._t - self._phases[start]) / (self._phases[end] - self._phases[start]))

    def _camera_position(self) -> np.ndarray:
        p = self._phases
        position = self._start_cam + (self._grasp_cam - self._start_cam) * self._progress("approach", "close")
        if self._t > p["move"]:
            carry = self._progress("move", "place")
            position = (
                position
                + (self._place - self._target.center_m) * carry
                + [0, 0, 0.08 * np.sin(np.pi * carry)]
            )
        if self._t > p["release"]:
            position = position + np.array([0, -0.05, 0.06]) * self._progress("release", "release_end")
        freq, phase = self._tremor
        return position + 0.003 * np.sin(2 * np.pi * freq * self._t + phase)  # hand tremor

    def gripper_width(self) -> float:
        closed = self.task.object_size_m[0] - self.task.squeeze_m
        closing = self._progress("close", "move") * (1.0 - self._progress("release", "release_end"))
        return float(OPEN_WIDTH_M - (OPEN_WIDTH_M - closed) * closing)

    def _force_n(self) -> float:
        squeeze = max(0.0, self.task.object_size_m[0] - self.gripper_width())
        force = STIFFNESS_N_PER_M * squeeze
        if force > 0 and self._phases["move"] < self._t < self._phases["release"]:
            wave = np.sin(2 * np.pi * self._pattern_hz * (self._t - self._phases["move"]))
            force *= {"steady": 1.0, "push": 1.0 + 0.6 * max(wave, 0.0), "pulse": 1.0 + 0.35 * wave}[
                self.task.pattern
            ]
        return float(force)

    def _grasped(self) -> bool:
        return self._force_n() > 0 or self._phases["move"] < self._t < self._phases["release"]

    def _object_center(self) -> np.ndarray:
        if self._t < self._phases["move"]:
            return self._target.center_m
        if self._t < self._phases["release"]:
            return self._camera_position() + camera_rotation(*self._angles) @ FINGERTIP_CAM_M
        return self._place

    # --- DemoSource -------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        target = Box(self._object_center(), self._target.size_m, self._target.color_bgr)
        return render_scene(
            self._texture,
            self.spec.environment,
            self._camera_position(),
            camera_rotation(*self._angles),
            [*self._others, target],
            self.gripper_width(),
        )

    def tactile_counts(self) -> np.ndarray:
        force = self._force_n()
        rows, cols = np.mgrid[0:PAD_ROWS, 0:PAD_COLS].astype(np.float64)
        (r0, c0), (sr, sc) = self._blob_center, self.task.blob_sigma_taxels
        blob = np.exp(-0.5 * (((rows - r0) / sr) ** 2 + ((cols - c0) / sc) ** 2))  # (12, 32)
        blob /= blob.sum()
        counts_per_n = 2600.0  # spread over the blob: ~10 N peaks near 600 counts per taxel for a thin object
        forces = np.array([force * self._force_balance, force / self._force_balance])
        pressure = forces[:, None, None] * blob[None] * counts_per_n  # (2, 12, 32)
        pressure[1] = pressure[1][:, ::-1]  # the right pad faces the left one: mirrored
        return np.clip(np.rint(self._baselines + pressure), 0, ADC_MAX).astype(np.uint16)

    def pose(self) -> np.ndarray:
        return np.concatenate([self._camera_position(), quaternion_xyzw(camera_rotation(*self._angles))])

    def state(self) -> dict[str, float]:
        force = self._force_n()
        center = self._object_center()
        return {
            "contact_force_left_n": force * self._force_balance,
            "contact_force_right_n": force / self._force_balance,
            "gripper_width_m": self.gripper_width(),
            "grasped": float(self._grasped()),
            "object_x_m": float(center[0]),
            "object_y_m": float(center[1]),
            "object_z_m": float(center[2]),
        }


def _pad_baseline(sensor_id: str) -> np.ndarray:
    """(12, 32) float64 no-contact counts: a fixed pattern per sensor, the same in every demo."""
    rng = np.random.default_rng(zlib.crc32(sensor_id.encode()))
    return 25.0 + 10.0 * rng.random((PAD_ROWS, PAD_COLS))


def make_source(spec: DemoSpec) -> ProceduralDemo:
    """SourceFactory of the procedural world."""
    return ProceduralDemo(spec)
