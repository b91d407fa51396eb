"""`--robot sim`: the closed-loop env's world behind the Robot protocol, in real time.

One thread owns the env (MuJoCo and its EGL renderer live in the thread that made them): it
resets the episode, then holds the world still, re-stamping its state with the host clock,
until the first waypoints arrive; from then on it steps the env one control period at a time
toward the plan's target at the period's end (the env's own interpolation, physics and task
bookkeeping), waits for the host clock to reach that time, and only then publishes what the
gripper's own sensors give: the camera pose and the servo's width (`env.last_obs`, never the
task's privileged state), the camera's raw frame (the env's render, into the camera stream,
captured `image_latency_ms` before the period's end) and the pads' counts (read by the emulated
pads, `pads.emulated_ports`). The robot takes a period's target at the period's start, so its
action latency is one period. A step slower than real time shows as the robot's lag
(`max_lag_ms`) and as stale samples.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import numpy as np

from touchwild.formats.actions import relative_action
from touchwild.pipeline.deploy.robot import RobotState, Waypoint
from touchwild.pipeline.deploy.schedule import WaypointSchedule
from touchwild.pipeline.deploy.streams import Stream
from touchwild.sim.env import DownstreamEnv, EnvConfig


class _CameraEnv(DownstreamEnv):
    """The closed-loop env, keeping its last raw render: the simulated camera's frame."""

    frame: np.ndarray | None = None  # (H, W, 3) uint8 BGR

    def render(self) -> np.ndarray:
        self.frame = super().render()
        return self.frame


class SimRobot:
    def __init__(
        self, task: str, seed: int, config: EnvConfig, camera: Stream, start_timeout_s: float = 60.0
    ):
        self.task, self.seed, self.config, self.camera = task, seed, config, camera
        self.period_ns = int(round(1e9 / config.control_rate_hz))
        self.action_latency_ns = self.period_ns
        self.schedule = WaypointSchedule()
        self.max_lag_ns = 0
        self.error: BaseException | None = None
        self.info: dict = {}  # the env's info at the episode's end (stages, end reason): for `report`
        self._lock = threading.Lock()
        self._state: RobotState | None = None
        self._counts = np.zeros((2, 12, 32), np.uint16)
        self._started, self._stop, self._ready = threading.Event(), threading.Event(), threading.Event()
        self._end_reason: str | None = None
        self._thread = threading.Thread(target=self._run, name="sim-robot", daemon=True)
        self._thread.start()
        if not self._ready.wait(start_timeout_s) or self.error is not None:
            self.close()
            raise RuntimeError(f"the simulated {task} world (seed {seed}) did not start: {self.error!r}")

    # -- the Robot protocol ------------------------------------------------------------------
    def read(self) -> RobotState:
        with self._lock:
            return self._state

    def send(self, waypoints: Sequence[Waypoint]) -> None:
        self.schedule.replace(waypoints)
        self._started.set()

    def hold(self) -> None:
        self.schedule.clear()

    def end_reason(self) -> str | None:
        if self.error is not None:
            return f"simulator_error: {self.error!r}"
        return self._end_reason

    def report(self) -> dict:
        """The task's stages when the episode ended (or was closed) and the worst lag behind the host."""
        return {"stages": self.info.get("stages"), "max_lag_ms": self.max_lag_ns / 1e6}

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=10.0)

    # -- what the emulated pads read ----------------------------------------------------------
    def pad_counts(self, side: str) -> np.ndarray:
        """(12, 32) uint16: the pad's counts in the newest published state."""
        with self._lock:
            return self._counts[0 if side == "left" else 1].copy()

    # -- the world's thread -------------------------------------------------------------------
    def _run(self) -> None:
        env = _CameraEnv(self.task, self.seed, self.config)
        try:
            obs = env.reset(self.seed)
            self._width = float(obs["gripper_width"])  # the last width commanded
            self._publish(env, time.time_ns())
            self._ready.set()
            while not self._started.is_set():  # the world holds still, captured now
                if self._stop.wait(self.period_ns / 1e9):
                    return
                self._publish(env, time.time_ns())
            origin = time.time_ns() - int(round(env.time_s * 1e9))
            while not self._stop.is_set() and not env.done:
                end_ns = origin + int(round(env.time_s * 1e9)) + self.period_ns
                target = self.schedule.at(end_ns)
                pose, self._width = target if target is not None else (env.commanded_pose(), self._width)
                env.step(relative_action(env.reference_pose(), pose, self._width))
                late = time.time_ns() - end_ns
                self.max_lag_ns = max(self.max_lag_ns, late)
                if late < 0:
                    self._stop.wait(-late / 1e9)
                self._publish(env, end_ns)
            self.info = env.info()
            self._end_reason = env.end_reason
        except BaseException as error:  # the caller sees it through end_reason()
            self.error = error
        finally:
            env.close()
            self._ready.set()

    def _publish(self, env: DownstreamEnv, time_ns: int) -> None:
        obs = env.last_obs
        state = RobotState(
            time_ns, obs["pose"].astype(float), float(obs["gripper_width"]), env.commanded_pose(), self._width
        )
        counts = env.tactile_counts()  # (2, 12, 32)
        with self._lock:
            self._state, self._counts = state, counts
        self.camera.push(time_ns - int(round(self.config.image_latency_ms * 1e6)), env.frame)
