"""Real arms behind the Robot protocol, through their maintained client packages (optional imports).

- `franky`: a Franka (FR3 / Panda) and its hand through franky-control (libfranka's protocol);
  tested against franky-sim, which serves that protocol on 127.0.0.1 (tests/pipeline/deploy).
- `ur`: a UR5e (the paper's arm) through ur-rtde's RTDE control and receive interfaces; its
  gripper is not driven by this adapter (ur-rtde has no driver for it): widths are logged only.

Both follow the plan in a servo thread: at every servo period the target `lookahead_s` ahead on
the plan (`schedule.WaypointSchedule`) goes to the arm as its flange pose, the camera mount's
fixed transform (`camera_in_flange`, (4, 4), the camera's pose in the flange frame) taken off.
States are stamped with the host clock when read, less the robot's observation latency.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from touchwild.formats.actions import axis_angle_to_quat_xyzw, mat_to_pose, pose_to_mat, quat_xyzw_to_mat
from touchwild.pipeline.deploy.robot import RobotState, Waypoint
from touchwild.pipeline.deploy.schedule import WaypointSchedule

EXTRA = "pip install 'touchwild[robots]' (franky-control, ur-rtde)"


def _client(module: str, package: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise RuntimeError(f"--robot needs the {package} package, which is not installed: {EXTRA}") from error


class ServoRobot(ABC):
    """The Robot protocol over an arm that takes one flange pose at a time."""

    def __init__(
        self, camera_in_flange: np.ndarray, servo_hz: float, lookahead_s: float, obs_latency_ms: float
    ):
        self.camera_in_flange = np.asarray(camera_in_flange, float)  # (4, 4)
        self.servo_s, self.lookahead_ns = 1.0 / servo_hz, int(lookahead_s * 1e9)
        self.obs_latency_ns = int(round(obs_latency_ms * 1e6))
        self.schedule = WaypointSchedule()
        self.error: BaseException | None = None
        self._target: tuple[np.ndarray, float] | None = None  # (7,) camera pose, width: the setpoint
        self._command = threading.Lock()  # one command to the arm at a time: the servo's or a hold
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._servo_loop, name="servo", daemon=True)

    def start(self) -> None:
        flange, width = self._measure()
        self._target = (mat_to_pose(flange @ self.camera_in_flange), width)
        self._thread.start()

    def read(self) -> RobotState:
        flange, width = self._measure()
        time_ns = time.time_ns() - self.obs_latency_ns
        pose = mat_to_pose(flange @ self.camera_in_flange)
        target_pose, target_width = self._target
        return RobotState(time_ns, pose, width, target_pose, target_width)

    def send(self, waypoints: Sequence[Waypoint]) -> None:
        self.schedule.replace(waypoints)

    def hold(self) -> None:
        with self._command:
            self.schedule.clear()
            flange, width = self._measure()
            self._target = (mat_to_pose(flange @ self.camera_in_flange), width)
            self._halt(flange)

    def end_reason(self) -> str | None:
        return None if self.error is None else f"arm_error: {self.error!r}"

    def report(self) -> dict:
        return {}

    def close(self) -> None:
        self.hold()
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _servo_loop(self) -> None:
        try:
            while not self._stop.wait(self.servo_s):
                with self._command:
                    target = self.schedule.at(time.time_ns() + self.lookahead_ns)
                    if target is None:
                        continue
                    self._target = target
                    pose, width = target
                    self._servo(pose_to_mat(pose) @ np.linalg.inv(self.camera_in_flange), width)
        except BaseException as error:  # the loop sees it through end_reason()
            self.error = error

    @abstractmethod
    def _measure(self) -> tuple[np.ndarray, float]:
        """The arm's flange pose (4, 4) and gripper width (m), as its client reads them."""

    @abstractmethod
    def _servo(self, flange: np.ndarray, width_m: float) -> None:
        """One servo command: the flange (4, 4) and the gripper's width."""

    @abstractmethod
    def _halt(self, flange: np.ndarray) -> None:
        """Stop at `flange` (4, 4)."""


class FrankyRobot(ServoRobot):
    """A Franka arm and hand at `host` through franky-control."""

    def __init__(self, host: str, dynamics_factor: float = 0.1, realtime: bool = True, **servo):
        super().__init__(**servo)
        franky = self.franky = _client("franky", "franky-control")
        config = franky.RealtimeConfig.Enforce if realtime else franky.RealtimeConfig.Ignore
        try:
            self.robot = franky.Robot(host, realtime_config=config)
            self.gripper = franky.Gripper(host)
        except franky.Exception as error:
            raise RuntimeError(
                f"franky: cannot connect to the Franka at {host} ({error}); check the arm's FCI is on "
                "and the address (a kernel without realtime needs --no-realtime, for a simulator only)"
            ) from error
        self.robot.relative_dynamics_factor = dynamics_factor
        self._width_sent: float | None = None
        self.start()

    def _measure(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.robot.current_cartesian_state.pose.end_effector_pose.matrix), float(
            self.gripper.width
        )

    def _servo(self, flange: np.ndarray, width_m: float) -> None:
        franky = self.franky
        motion = franky.CartesianMotion(franky.Affine(flange), franky.ReferenceType.Absolute)
        self.robot.move(motion, asynchronous=True)  # replaces the motion in flight
        if self._width_sent is None or abs(width_m - self._width_sent) > 1e-3:
            self.gripper.move_async(max(width_m, 0.0), 0.05)
            self._width_sent = width_m

    def _halt(self, flange: np.ndarray) -> None:
        """Decelerate to the pose measured now (the motion generator's own limits) and stay there."""
        franky = self.franky
        self.robot.move(
            franky.CartesianMotion(franky.Affine(flange), franky.ReferenceType.Absolute), asynchronous=True
        )


class UrRobot(ServoRobot):
    """A UR arm at `host` through ur-rtde (servoL at the servo rate); the gripper is not driven."""

    def __init__(self, host: str, **servo):
        super().__init__(**servo)
        control, receive = _client("rtde_control", "ur-rtde"), _client("rtde_receive", "ur-rtde")
        try:
            self.receive = receive.RTDEReceiveInterface(host)
            self.control = control.RTDEControlInterface(host)
        except RuntimeError as error:
            raise RuntimeError(
                f"ur-rtde: cannot connect to the UR controller at {host} ({error}); check the arm is on, in "
                "remote control, and the address"
            ) from error
        self._width = 0.0  # the last commanded width: no gripper driver reads one
        self.start()

    def _measure(self) -> tuple[np.ndarray, float]:
        x, y, z, *rotvec = self.receive.getActualTCPPose()
        flange = np.eye(4)
        flange[:3, :3], flange[:3, 3] = quat_xyzw_to_mat(axis_angle_to_quat_xyzw(np.array(rotvec))), (x, y, z)
        return flange, self._width

    def _servo(self, flange: np.ndarray, width_m: float) -> None:
        from scipy.spatial.transform import Rotation

        rotvec = Rotation.from_matrix(flange[:3, :3]).as_rotvec()
        self.control.servoL([*flange[:3, 3], *rotvec], 0.5, 0.5, self.servo_s, 0.1, 300)
        self._width = width_m

    def _halt(self, flange: np.ndarray) -> None:
        self.control.servoStop()
