"""The handheld gripper: a free wrist welded softly to a mocap target, two fin fingers, two pads.

Wrist frame: the fingers point along -z, they open along x, the camera sits behind them at +y
looking down -z (the fingers appear in the lower part of the image, as on UMI's gripper).
Each finger's own frame has +x along its pad's inward normal (the right finger is the left one
turned 180 degrees about z, as two identical pads mounted face to face), so pad coordinates are
the same code for both: taxel rows run along the pad's local y, columns along its local z, column 0
at the fingertip. The weld to the mocap target is the hand's compliance: a target 3 mm inside
a surface presses it with roughly 10 N, and the wrist lags a moving target a little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.formats.pads import PAD_COLS, PAD_ROWS
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import axis_angle

PAD_PITCH_M = 0.002
PAD_HALF_THICKNESS_M = 0.0008
PAD_CENTER_Z_M = -0.085  # pad centre below the wrist origin, along the finger
FINGER_NAMES = ("finger_left", "finger_right")
PAD_GEOMS = ("pad_left", "pad_right")
CAMERA_NAME = "wrist_cam"
CAMERA_OFFSET_M = (0.0, 0.04, -0.012)  # in the wrist frame
CAMERA_TILT_RAD = 0.35  # optical axis tipped toward the fingers
WRIST_BODY = "wrist"
TARGET_BODY = "wrist_target"
FINGER_RANGE_M = 0.045  # each finger's travel; the width is the sum of both


@dataclass(frozen=True)
class GripperConfig:
    """Finger servo and wrist compliance; the grip force is about kp * (width error) / 2."""

    finger_kp_n_per_m: float = 1200.0
    finger_force_limit_n: float = 30.0
    finger_damping_ns_per_m: float = 12.0
    weld_timeconst_s: float = 0.03
    pad_friction: float = 1.4
    finger_rgba: tuple[float, float, float, float] = (0.92, 0.92, 0.88, 1.0)
    pad_rgba: tuple[float, float, float, float] = (0.12, 0.14, 0.18, 1.0)


def _finger_xml(name: str, pad: str, quat: str, cfg: GripperConfig) -> str:
    half_pad = (PAD_HALF_THICKNESS_M, PAD_ROWS * PAD_PITCH_M / 2, PAD_COLS * PAD_PITCH_M / 2)
    back = 2 * PAD_HALF_THICKNESS_M
    return f"""
  <body name="{name}" quat="{quat}" gravcomp="1">
    <joint name="{name}_slide" type="slide" axis="-1 0 0" range="0 {FINGER_RANGE_M}"
           damping="{cfg.finger_damping_ns_per_m}" ref="0"/>
    <inertial pos="-0.008 0 -0.07" mass="0.03" diaginertia="2e-5 2e-5 5e-6"/>
    <geom name="{name}_fin" type="box" pos="{-back - 0.006} 0 -0.07" size="0.006 0.0125 0.05"
          rgba="{vec(cfg.finger_rgba)}" friction="{cfg.pad_friction} 0.02 0.001"/>
    <geom name="{name}_tip" type="box" pos="{-back - 0.012} 0 -0.03" size="0.006 0.0125 0.012"
          quat="0.985 0 0.174 0" rgba="{vec(cfg.finger_rgba)}" contype="0" conaffinity="0"/>
    <geom name="{pad}" type="box" pos="{-PAD_HALF_THICKNESS_M} 0 {PAD_CENTER_Z_M}"
          size="{vec(half_pad)}" rgba="{vec(cfg.pad_rgba)}" condim="4"
          friction="{cfg.pad_friction} 0.02 0.001" priority="2" solref="0.006 1"
          solimp="0.9 0.97 0.002"/>
  </body>"""


def gripper_part(pos_m: np.ndarray, quat_wxyz: np.ndarray, cfg: GripperConfig = GripperConfig()) -> Part:
    """The gripper at an initial wrist pose, with its mocap target (fingers set at reset)."""
    pose = f'pos="{vec(pos_m)}" quat="{vec(quat_wxyz)}"'
    wrist = f"""
<body name="{TARGET_BODY}" mocap="true" {pose}/>
<body name="{WRIST_BODY}" {pose} gravcomp="1">
  <freejoint name="wrist_free"/>
  <inertial pos="0 0.02 0" mass="0.35" diaginertia="6e-4 6e-4 4e-4"/>
  <geom name="palm" type="box" pos="0 0 -0.008" size="0.05 0.02 0.012" rgba="0.2 0.2 0.22 1"/>
  <geom name="gopro" type="box" pos="0 0.05 0.01" size="0.031 0.017 0.022" rgba="0.05 0.05 0.05 1"
        contype="0" conaffinity="0"/>
  <geom name="lens" type="cylinder" pos="{vec(CAMERA_OFFSET_M)}" size="0.009 0.003"
        rgba="0.02 0.02 0.03 1" contype="0" conaffinity="0"/>
  <camera name="{CAMERA_NAME}" pos="{vec(np.add(CAMERA_OFFSET_M, (0, 0, -0.004)))}"
          quat="{vec(axis_angle((1, 0, 0), -CAMERA_TILT_RAD))}"/>
  {_finger_xml(FINGER_NAMES[0], PAD_GEOMS[0], "1 0 0 0", cfg)}
  {_finger_xml(FINGER_NAMES[1], PAD_GEOMS[1], "0 0 0 1", cfg)}
</body>"""
    actuators = [
        f'<position name="{name}_servo" joint="{name}_slide" kp="{cfg.finger_kp_n_per_m}" '
        f'ctrlrange="0 {FINGER_RANGE_M}" forcerange="-{cfg.finger_force_limit_n} '
        f'{cfg.finger_force_limit_n}"/>'
        for name in FINGER_NAMES
    ]
    return Part(
        bodies=[wrist],
        equality=[f'<weld body1="{TARGET_BODY}" body2="{WRIST_BODY}" solref="{cfg.weld_timeconst_s} 1"/>'],
        actuators=actuators,
        contact=[
            f'<exclude body1="{FINGER_NAMES[0]}" body2="{FINGER_NAMES[1]}"/>',
            f'<exclude body1="{WRIST_BODY}" body2="{FINGER_NAMES[0]}"/>',
            f'<exclude body1="{WRIST_BODY}" body2="{FINGER_NAMES[1]}"/>',
        ],
    )
