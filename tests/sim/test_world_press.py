"""Pressing a known object at a known place on the left pad: location and force come out right."""

import numpy as np
import pytest

from touchwild.sim.world.experts import Command
from touchwild.sim.world.gripper import PAD_PITCH_M
from touchwild.sim.world.mjcf import Part
from touchwild.sim.world.poses import yaw
from touchwild.sim.world.sim import World
from touchwild.sim.world.tactile import TactileSensor, force_map, taxel_centres_m

RADIUS_M = 0.004
INDENTER = Part(
    bodies=[
        f'<body name="indenter" mocap="true" pos="0 0.3 0.3">'
        f'<geom type="sphere" size="{RADIUS_M}" rgba="1 0 0 1"/></body>'
    ]
)


@pytest.fixture(scope="module")
def world():
    start = Command(np.array([0.0, 0.0, 0.3]), yaw(0.0), 0.07)
    return World([INDENTER], "lab", start, None, np.random.default_rng(0))


def _press(world: World, pad_yz: np.ndarray, depth_m: float) -> tuple[np.ndarray, float]:
    """Hold the sphere ``depth_m`` into the left pad at pad-frame (y, z); settle; read it."""
    geom = world.pad_geoms[0]
    rot = world.data.geom_xmat[geom].reshape(3, 3)
    surface = world.data.geom_xpos[geom] + rot @ np.array([0.0008, *pad_yz])  # pad face, local +x
    world.data.mocap_pos[world.mocap_index("indenter")] = surface + rot[:, 0] * (RADIUS_M - depth_m)
    world.step(150)
    load = world.pad_load(0)
    sensor = TactileSensor("pad-L0")
    counts = sensor.read(force_map(load.yz_m, load.normal_n), None).astype(float)  # (12, 32)
    return counts - sensor.baseline, float(load.normal_n.sum())


def test_press_location_and_rising_force(world):
    rows, cols = taxel_centres_m()
    target_row, target_col = 8, 21
    pad_yz = np.array([rows[target_row], cols[target_col]])
    signals, forces = [], []
    for depth in (0.0005, 0.0015, 0.003):
        signal, force = _press(world, pad_yz, depth)
        signals.append(signal.sum())
        forces.append(force)
        weights = np.where(signal > 0.3 * signal.max(), signal, 0.0)  # above crosstalk and noise
        r, c = np.indices(signal.shape)
        centroid = (float((weights * r).sum() / weights.sum()), float((weights * c).sum() / weights.sum()))
        assert centroid == pytest.approx((target_row, target_col), abs=0.5)
        assert np.unravel_index(signal.argmax(), signal.shape) == (target_row, target_col)
    assert forces[0] > 0.05 and forces[0] < forces[1] < forces[2]
    assert signals[0] < signals[1] < signals[2]


def test_no_contact_no_signal(world):
    world.data.mocap_pos[world.mocap_index("indenter")] = [0.3, 0.3, 0.3]
    world.step(100)
    load = world.pad_load(0)
    assert load.normal_n.size == 0
    sensor = TactileSensor("pad-L0")
    np.testing.assert_array_equal(
        sensor.read(force_map(load.yz_m, load.normal_n), None), np.rint(sensor.baseline)
    )
    assert PAD_PITCH_M == 0.002
