"""Latency matching: rows timed from the observation's capture time, passed ones dropped; the
robot's plan interpolated between waypoints and replaced from a new plan's first time."""

from __future__ import annotations

import numpy as np

from touchwild.formats.actions import relative_action
from touchwild.pipeline.deploy.robot import Waypoint
from touchwild.pipeline.deploy.schedule import WaypointSchedule, plan_chunk

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
MS = 1_000_000


def _chunk(rows: int) -> np.ndarray:
    """(rows, 10): row i moves i cm along x from the anchor, width 0.01 * i."""
    return np.stack(
        [relative_action(IDENTITY, np.array([0.01 * i, 0, 0, 0, 0, 0, 1.0]), 0.01 * i) for i in range(rows)]
    )


def test_rows_due_before_now_plus_latency_are_dropped_and_the_rest_keep_their_times():
    t_obs = 1_000 * MS
    plan = plan_chunk(
        _chunk(8), IDENTITY, t_obs, now_ns=t_obs + 250 * MS, rate_hz=10.0, action_latency_ns=100 * MS
    )
    assert plan.row_times_ns.tolist() == [t_obs + (i + 1) * 100 * MS for i in range(8)]
    assert plan.dropped == 3  # rows due at +100, +200, +300 ms: before 250 + 100 ms; +400 ms is kept
    assert [w.time_ns for w in plan.waypoints] == plan.row_times_ns[3:].tolist()
    np.testing.assert_allclose([w.pose[0] for w in plan.waypoints], [0.03, 0.04, 0.05, 0.06, 0.07])
    np.testing.assert_allclose([w.width_m for w in plan.waypoints], [0.03, 0.04, 0.05, 0.06, 0.07])


def test_a_chunk_in_time_keeps_every_row_and_is_relative_to_its_anchor():
    anchor = np.array([0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0])
    plan = plan_chunk(_chunk(4), anchor, 0, now_ns=10 * MS, rate_hz=10.0)
    assert plan.dropped == 0
    np.testing.assert_allclose([w.pose[0] for w in plan.waypoints], [0.50, 0.51, 0.52, 0.53])


def test_the_lead_commands_each_row_ahead_as_the_env_does():
    plan = plan_chunk(_chunk(4), IDENTITY, 0, now_ns=0, rate_hz=10.0, lead_s=0.05)  # half a row
    np.testing.assert_allclose([w.pose[0] for w in plan.waypoints], [0.005, 0.015, 0.025, 0.03])


def _waypoint(time_ms: int, x: float) -> Waypoint:
    return Waypoint(time_ms * MS, np.array([x, 0, 0, 0, 0, 0, 1.0]), x)


def test_the_schedule_interpolates_holds_the_last_and_knows_nothing_before_its_first():
    schedule = WaypointSchedule()
    assert schedule.at(0) is None
    schedule.replace([_waypoint(100, 0.0), _waypoint(200, 0.1)])
    assert schedule.at(50 * MS) is None
    pose, width = schedule.at(150 * MS)
    assert np.isclose(pose[0], 0.05) and np.isclose(width, 0.05)
    assert np.isclose(schedule.at(100 * MS)[0][0], 0.0)
    assert np.isclose(schedule.at(900 * MS)[0][0], 0.1)  # held


def test_a_new_plan_replaces_the_old_one_from_its_first_time_on():
    schedule = WaypointSchedule()
    schedule.replace([_waypoint(t, t / 1000) for t in (100, 200, 300, 400)])
    schedule.replace([_waypoint(250, 1.0), _waypoint(350, 2.0)])
    assert np.isclose(schedule.at(200 * MS)[0][0], 0.2)  # the old plan before 250 ms
    assert np.isclose(schedule.at(300 * MS)[0][0], 1.5)  # the new one after
    assert np.isclose(schedule.at(400 * MS)[0][0], 2.0)  # the old 400 ms waypoint is gone
    schedule.clear()
    assert schedule.at(300 * MS) is None
