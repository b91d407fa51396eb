"""Each safety limit fires on its own and says which it is, what was seen and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from touchwild.formats.preprocess import PadCalibration
from touchwild.pipeline.deploy.config import SafetyLimits
from touchwild.pipeline.deploy.robot import Waypoint
from touchwild.pipeline.deploy.safety import SafetyMonitor, Stops
from touchwild.pipeline.deploy.streams import Stream

MS = 1_000_000
STEP = 100 * MS  # a control period at 10 Hz
HOME = np.array([0.1, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0])


def _monitor(**limits) -> SafetyMonitor:
    calibration = PadCalibration("pad", np.full((12, 32), 100, np.float32), 600.0, 0.0)
    return SafetyMonitor(SafetyLimits(**limits), (calibration, calibration))


def _streams(now_ns: int, camera_ms=10, pad_ms=10, robot_ms=10, counts=100):
    camera, robot = Stream("camera /dev/video0"), Stream("robot")
    pads = {side: Stream(f"pad {side} (/dev/pad-{side})") for side in ("left", "right")}
    camera.push(now_ns - camera_ms * MS, None)
    robot.push(now_ns - robot_ms * MS, None)
    for stream in pads.values():
        stream.push(now_ns - pad_ms * MS, np.full((12, 32), counts, np.uint16))
    return camera, pads, robot


def _check(monitor, now_ns, streams, state="connected"):
    camera, pads, robot = streams
    return monitor.streams(now_ns, camera, pads, robot, lambda side: state)


def test_fresh_streams_and_light_pads_pass():
    now = 10_000 * MS
    assert _check(_monitor(), now, _streams(now)) is None


@pytest.mark.parametrize(
    ("ages", "limit", "names"),
    [
        ({"camera_ms": 500}, "stale_camera", "camera /dev/video0"),
        ({"pad_ms": 500}, "stale_pad", "pad left (/dev/pad-left)"),
        ({"robot_ms": 500}, "stale_robot", "robot"),
    ],
)
def test_a_stale_source_stops_naming_it_and_its_age(ages, limit, names):
    now = 10_000 * MS
    stop = _check(_monitor(), now, _streams(now, **ages), state="port /dev/pad-left disconnected")
    assert stop.limit == limit
    assert names in stop.message and "500 ms old (limit 400 ms)" in stop.message
    if limit == "stale_pad":
        assert "disconnected" in stop.message


def test_the_pads_force_limit_fires_on_a_hard_squeeze():
    now = 10_000 * MS
    stop = _check(_monitor(max_pad_load=0.5), now, _streams(now, counts=100 + 420))  # 420 / 600 = 0.7
    assert stop.limit == "gripper_force"
    assert "mean load 0.70 over the limit 0.50" in stop.message


def test_a_target_outside_the_workspace_stops():
    far = Waypoint(0, np.array([2.0, 0.0, 0.3, 0, 0, 0, 1.0]), 0.05)
    stop = _monitor(max_step_m=10).plan([far], HOME, 0, STEP)
    assert stop.limit == "workspace" and "[2.0, 0.0, 0.3]" in stop.message


def test_a_fast_target_stops_on_the_speed_limit_in_metres_or_degrees():
    near = Waypoint(STEP, HOME + np.array([0.01, 0, 0, 0, 0, 0, 0]), 0.05)
    jump = Waypoint(2 * STEP, HOME + np.array([0.09, 0, 0, 0, 0, 0, 0]), 0.05)
    assert _monitor().plan([near], HOME, 0, STEP) is None
    stop = _monitor().plan([near, jump], HOME, 0, STEP)
    assert stop.limit == "speed" and "target 1 moves 80 mm" in stop.message
    turn = Waypoint(
        STEP, np.array([0.1, 0.0, 0.3, 0.0, 0.0, np.sin(0.5), np.cos(0.5)]), 0.05
    )  # 57 deg about z
    stop = _monitor().plan([turn], HOME, 0, STEP)
    assert stop.limit == "speed" and "57.3 deg" in stop.message


def test_the_first_target_may_cover_the_steps_between_now_and_its_time():
    later = Waypoint(3 * STEP, HOME + np.array([0.12, 0, 0, 0, 0, 0, 0]), 0.05)  # 40 mm a step over 3
    assert _monitor().plan([later], HOME, 0, STEP) is None
    stop = _monitor().plan([later], HOME, 2 * STEP, STEP)  # one step away: 120 mm in one
    assert stop.limit == "speed" and "target 0 moves 120 mm" in stop.message


def test_proprioception_outside_the_training_range_stops_naming_the_value_and_range():
    offset, scale = np.zeros(10), np.ones(10)
    offset[9], scale[9] = 0.05, 0.03  # widths 0.02 .. 0.08 in training
    proprio = np.zeros((2, 10))
    proprio[:, 9] = 0.09  # within the 25 % margin (0.095)
    assert _monitor().observation(proprio, offset, scale) is None
    proprio[1, 9] = 0.12
    stop = _monitor().observation(proprio, offset, scale)
    assert stop.limit == "observation_range"
    assert "gripper_width = 0.1200" in stop.message and "[0.0200, 0.0800]" in stop.message


def test_a_dimension_the_demos_barely_varied_stops_only_beyond_the_floor_of_its_range():
    offset, scale = np.zeros(10), np.ones(10)
    offset[3], scale[3] = 0.99995, 0.00005  # rot6d[0] in [0.9999, 1.0] in training
    proprio = np.zeros((2, 10))
    proprio[:, 3] = 0.9998  # noise beside that range: within the 0.05 floor
    assert _monitor().observation(proprio, offset, scale) is None
    proprio[1, 3] = 0.85  # a turn the demos never made
    stop = _monitor().observation(proprio, offset, scale)
    assert stop.limit == "observation_range" and "rot6d[0] = 0.8500" in stop.message


def test_the_first_stop_wins():
    stops = Stops()
    stops.fire(_monitor().plan([Waypoint(0, np.array([5.0, 0, 0, 0, 0, 0, 1.0]), 0)], HOME, 0, STEP))
    stops.fire(_check(_monitor(), 10_000 * MS, _streams(10_000 * MS, camera_ms=900)))
    assert stops.first.limit == "workspace" and stops.event.is_set()
