"""The typed settings of a deployment: latencies, safety limits, the loop's rate and chunking.

The preprocessing of the live observations (image size, crop, JPEG quality, the pads' calibration
constants), the control rate and the action lead are the closed-loop env's own fields
(`touchwild.sim.env.EnvConfig`), so a deployment and an evaluation of one policy read their
observations through one config; for `--robot sim` the same object sets up the simulated world.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from touchwild.formats.params import Params
from touchwild.sim.env import EnvConfig


class Latencies(Params):
    """How late each stream is: a sample arriving at host time h was captured at h - latency.

    The camera's is measured once with the QR clock page (`touchwild capture qr-clock`, docs/deploy.md);
    `robot_action_ms` is how long a command takes to act, so rows due sooner are dropped.
    """

    camera_ms: float = Field(0.0, ge=0, le=1000)
    tactile_ms: float = Field(0.0, ge=0, le=1000)
    robot_obs_ms: float = Field(0.0, ge=0, le=1000)
    robot_action_ms: float = Field(0.0, ge=0, le=1000)


class SafetyLimits(Params):
    """What stops a deployment; each stop names the limit that fired (`safety.Stop`)."""

    workspace_min_m: tuple[float, float, float] = (-1.0, -1.0, -0.2)  # camera position, robot frame
    workspace_max_m: tuple[float, float, float] = (1.0, 1.0, 1.5)
    max_step_m: float = Field(0.05, gt=0)  # a target's move from the one before it, per control step
    max_step_deg: float = Field(30.0, gt=0, le=180)
    max_pad_load: float = Field(0.8, gt=0, le=1)  # a pad's mean calibrated taxel (1: every taxel saturated)
    max_camera_age_ms: float = Field(400.0, gt=0)  # newest frame older than this: stop
    max_pad_age_ms: float = Field(400.0, gt=0)
    max_robot_age_ms: float = Field(400.0, gt=0)
    range_margin: float = Field(0.25, ge=0)  # proprioception beyond the training range by this share of it

    @model_validator(mode="after")
    def _box(self) -> SafetyLimits:
        if any(lo >= hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError(
                f"workspace_min_m {self.workspace_min_m} must be below workspace_max_m in x, y, z"
            )
        return self


class DeployConfig(Params):
    """One deployment: the env's preprocessing and rate, chunking, latencies, limits."""

    env: EnvConfig = EnvConfig()
    execute_steps: int = Field(8, ge=1)  # control steps between two observations (of each chunk of Ta)
    latency: Latencies = Latencies()
    safety: SafetyLimits = SafetyLimits()
    start_timeout_s: float = Field(10.0, gt=0)  # for the first camera frame, pad frames and robot state
    max_duration_s: float | None = Field(None, gt=0)  # an episode's limit (the sim task's own for sim)

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.env.control_rate_hz))
