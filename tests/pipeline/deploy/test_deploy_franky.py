"""The Franka adapter (franky-control) against franky-sim, a libfranka protocol server on 127.0.0.1.

franky-sim needs pinocchio and its own MuJoCo model; it runs as a server process, from this
interpreter when it has franky_sim, else from the one TOUCHWILD_FRANKY_SIM_PYTHON names (a venv
with `pip install franky-sim`). Without either, or without franky-control here, the test skips.
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import time

import numpy as np
import pytest

from touchwild.pipeline.deploy.robot import Waypoint
from touchwild.pipeline.dvc_run import reset_signals

HOST = "127.0.0.1"
SERVER = (
    "import sys; sys.argv = ['franky-sim', '--hostname', '127.0.0.1', '--simulator', 'mujoco']; "
    "from franky_sim import run_server_main; run_server_main()"
)


def _sim_python() -> str | None:
    python = os.environ.get("TOUCHWILD_FRANKY_SIM_PYTHON")
    if python:
        return python
    try:
        import franky_sim  # noqa: F401
    except ImportError:
        return None
    return sys.executable


@pytest.fixture
def franka_server():
    pytest.importorskip("franky", reason="franky-control is not installed (pip install 'touchwild[robots]')")
    python = _sim_python()
    if python is None:
        pytest.skip("no franky-sim: install it here or name a venv's python in TOUCHWILD_FRANKY_SIM_PYTHON")
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    server = subprocess.Popen(
        [python, "-c", SERVER],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        preexec_fn=reset_signals,
        env=env,
    )
    try:
        selector = selectors.DefaultSelector()
        selector.register(server.stdout, selectors.EVENT_READ)
        deadline, seen = time.monotonic() + 60, b""
        while b"Connect to the server" not in seen:
            if server.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"franky-sim did not come up: {seen.decode(errors='replace')}")
            if selector.select(1.0):
                seen += server.stdout.read1(4096)
        yield HOST
    finally:
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def test_the_franky_adapter_reads_and_follows_a_plan_on_the_simulated_arm(franka_server):
    from touchwild.pipeline.deploy.arms import FrankyRobot

    robot = FrankyRobot(
        franka_server,
        realtime=False,
        camera_in_flange=np.eye(4),
        servo_hz=40.0,
        lookahead_s=0.1,
        obs_latency_ms=0.0,
    )
    try:
        start = robot.read()
        assert start.pose.shape == (7,) and 0.0 < start.width_m <= 0.08
        assert abs(start.time_ns - time.time_ns()) < 1e9
        now = time.time_ns()
        plan = []
        for i in range(1, 11):  # 2 cm along the base's x over 1 s, the hand closing to 3 cm
            pose = start.pose.copy()
            pose[0] += 0.002 * i
            plan.append(Waypoint(now + i * 100_000_000, pose, 0.03))
        robot.send(plan)
        deadline = (
            time.monotonic() + 15.0
        )  # the double is a Python MuJoCo server: slower than real time when loaded
        end = robot.read()
        while time.monotonic() < deadline and not (
            abs(end.pose[0] - start.pose[0] - 0.02) < 0.004 and abs(end.width_m - 0.03) < 0.005
        ):
            time.sleep(0.2)
            end = robot.read()
        assert end.pose[0] - start.pose[0] == pytest.approx(0.02, abs=0.004)
        np.testing.assert_allclose(end.pose[1:3], start.pose[1:3], atol=0.004)
        assert end.width_m == pytest.approx(0.03, abs=0.005)
        assert robot.end_reason() is None
        robot.hold()
        held = robot.read().pose
        time.sleep(0.5)
        np.testing.assert_allclose(robot.read().pose[:3], held[:3], atol=0.002)
    finally:
        robot.close()


def test_the_whole_loop_drives_the_simulated_arm_from_a_camera_file_and_emulated_pads(
    franka_server, tmp_path
):
    """`touchwild deploy --robot franky`: the camera a video file, the pads on emulated ports, a policy
    that stays put and closes the hand to 3 cm."""
    import threading

    from _deploy_fixtures import sim_spec, still_actions, tiny_policy

    from touchwild.formats.video import VideoWriter
    from touchwild.pipeline.deploy.log import read_steps
    from touchwild.pipeline.deploy.pads import emulated_ports
    from touchwild.pipeline.deploy.session import run_session

    clip = tmp_path / "camera.mp4"
    with VideoWriter(clip, 30.0, (64, 48)) as video:
        for i in range(30 * 8):
            video.write(np.full((48, 64, 3), i % 255, np.uint8))
    pads_done = threading.Event()
    ports = emulated_ports(tmp_path, lambda side: np.full((12, 32), 60, np.uint16), pads_done)
    policy = tiny_policy(tmp_path / "policy", actions=still_actions(0.03))
    try:
        arm = {"robot": "franky", "host": franka_server, "realtime": False}
        spec = sim_spec(tmp_path, policy, camera=str(clip), pads=ports, **arm)
        config = spec.config.model_copy(update={"max_duration_s": 3.0})
        summary = run_session(sim_spec(tmp_path, policy, **{**vars(spec), "config": config}))
    finally:
        pads_done.set()
    (episode,) = summary["episodes"]
    assert episode["stop"] is None and episode["end_reason"] == "max_duration", episode["stop"]
    assert episode["chunks"] >= 2
    steps = [e for e in read_steps(spec.session_dir) if e["event"] == "step"]
    first, last = steps[0]["robot"], steps[-1]["robot"]
    np.testing.assert_allclose(last["pose"][:3], first["pose"][:3], atol=0.003)
    assert last["width_m"] == pytest.approx(0.03, abs=0.005) and first["width_m"] > 0.035


def test_the_ur_adapter_names_the_controller_it_cannot_reach():
    pytest.importorskip("rtde_control", reason="ur-rtde is not installed (pip install 'touchwild[robots]')")
    from touchwild.pipeline.deploy.arms import UrRobot

    with pytest.raises(
        RuntimeError, match="cannot connect to the UR controller at 127.0.0.1.*remote control"
    ):
        UrRobot(HOST, camera_in_flange=np.eye(4), servo_hz=125.0, lookahead_s=0.1, obs_latency_ms=0.0)
