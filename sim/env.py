"""Closed-loop evaluation in the MuJoCo world: ``env = make(task, seed=0)``, ``reset()``, ``step()``.

- Observations go through the dataset stage's own preprocessing (``touchwild.formats.preprocess``):
  the fisheye frame is centre-cropped and resized (``prepare_image``) and JPEG-encoded and decoded
  at the dataset's quality, as every training image was; each pad's counts are calibrated with a
  ``PadCalibration`` (per-taxel baseline fitted by ``fit_baseline`` on unloaded readings taken at
  reset, the sensor's fixed scale from params) and stacked left-over-right (``stack_pads``).
  ``obs = {"image": (S, S, 3) uint8 RGB, "tactile": (24, 32) float32, "pose": (7,) float32 camera
  pose (x, y, z, qx, qy, qz, qw, OpenCV axes, as the dataset's ``pose``), "gripper_width": float,
  "time_s": float}``: one raw step. ``gripper_width`` is what the recorder writes to trajectory.csv:
  the gripper's own sensor, at the finger bases (``World.finger_base_width``, the servo setpoint),
  not the pads' measured width (privileged, ``World.gripper_width``), which stays at an object's
  width while the compliant fingers squeeze it. ``policy_observation()`` stacks the last
  ``obs_horizon`` of them (the first repeated at an episode's start, as the dataset reader pads)
  into the policy's observation through the reader's own converter (``touchwild.formats.observation``).
- Actions (``touchwild.formats.actions``): (10,) target pose relative to the reference pose (xyz +
  rotation 6D) and a width command. The reference is the last commanded target (``commanded``,
  a robot controller's setpoint, the default) or the pose in the last observation (``observed``).
  Each step lasts ``1 / control_rate_hz``; the command is interpolated linearly over it.
- Action chunks: ``step_chunk(chunk, steps=None)`` runs the first ``steps`` rows of a (Ta, 10)
  chunk predicted as a diffusion policy does (UMI): every row relative to the pose in the
  observation the chunk was predicted from (``last_obs["pose"]`` at the call, the frame of
  ``policy_observation()``), each rebased onto the env's own reference before its step
  (``touchwild.formats.actions.rebase_action``); it stops early when the episode ends.
- The hand: the wrist follows each setpoint through a soft weld (the recording hand's compliance,
  ``GripperConfig.weld_timeconst_s``, 0.03 s) and trails a moving one by about twice that time
  constant. A policy learns the poses the demos' wrist went through, so ``action_lead_s`` makes
  ``step_chunk`` command each row that much ahead of its time (``lead_chunk``, the latency matching
  of UMI's deployment); evaluate's env leads by 0.06 s (docs/sim_tasks.md has the replays).
- Latency: the image (``image_latency_ms``) and the pads (``tactile_latency_ms``) are sampled that
  long before the step ends, at the 2 ms physics resolution.
- ``info``: ``stages`` (each paper column: bool), ``done``, ``end_reason`` (``done``, ``dropped``,
  ``safety_stop``, ``time_limit``), ``time_s``.
- Privileged: ``privileged_observation(keys)`` gives the `state` oracle row its observation (the
  task's ``oracle_state``: the objects' poses in the camera frame and the decision variable, as the
  recorded ground truth's ``oracle_*`` columns); ``policy_observation()`` never carries it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
from pydantic import Field

from touchwild.formats.actions import (
    ACTION_DIM,
    apply_action,
    lead_chunk,
    mat_to_pose,
    pose_to_mat,
    rebase_action,
    relative_action,
)
from touchwild.formats.observation import policy_observation
from touchwild.formats.params import Params
from touchwild.formats.preprocess import (
    DEADBAND_COUNTS,
    IMAGE_SIZE,
    JPEG_QUALITY,
    QUIET_SHARE,
    SCALE_COUNTS,
    ImagePrep,
    PadCalibration,
    decode_jpeg,
    encode_jpeg,
    fit_baseline,
    prepare_image,
    stack_pads,
)
from touchwild.sim.source import DemoSpec
from touchwild.sim.world.camera import FisheyeCamera, FisheyeConfig
from touchwild.sim.world.experts import Command, fit_to_duration
from touchwild.sim.world.gripper import CAMERA_NAME, WRIST_BODY, GripperConfig
from touchwild.sim.world.poses import slerp, to_xyzw
from touchwild.sim.world.sim import World
from touchwild.sim.world.source import demo_rngs
from touchwild.sim.world.tactile import TactileSensor, force_map
from touchwild.sim.world.tasks import get_task

TICK_HZ = 100.0  # task physics bookkeeping (locks, liquid, ink) and expert refinement, as recorded
TIME_LIMIT = "time_limit"


class EnvConfig(Params):
    """The `env:` section of a params/profile file (e.g. profiles/downstream.yaml): the closed-loop env."""

    environment: str = "lab"
    control_rate_hz: float = Field(10.0, gt=0, le=TICK_HZ)
    image_latency_ms: float = Field(0.0, ge=0, le=1000)
    tactile_latency_ms: float = Field(0.0, ge=0, le=1000)
    image_size_px: int = Field(IMAGE_SIZE, gt=0, multiple_of=2)
    crop_fraction: float = Field(1.0, gt=0, le=1)
    jpeg_quality: int = Field(JPEG_QUALITY, ge=1, le=100)
    scale_counts: float = Field(SCALE_COUNTS, gt=0)  # the dataset's calibration defaults
    deadband_counts: float = Field(DEADBAND_COUNTS, ge=0)
    quiet_share: float = Field(QUIET_SHARE, gt=0, le=1)
    baseline_frames: int = Field(20, ge=1)  # unloaded readings at reset, for the per-taxel baseline
    sensor_ids: tuple[str, str] = ("pad-L0", "pad-R0")
    action_reference: Literal["commanded", "observed"] = "commanded"
    action_lead_s: float = Field(0.0, ge=0, le=1.0)  # step_chunk commands each row this far ahead
    # the arm's compliance: the wrist follows its setpoint through a weld of this time constant
    # (the recording hand's, GripperConfig's 0.03 s, by default; smaller is stiffer, as a robot arm)
    weld_timeconst_s: float = Field(GripperConfig().weld_timeconst_s, gt=0, le=0.2)
    obs_horizon: int = Field(2, ge=1)  # steps in ``policy_observation()``: the policy's obs horizon
    max_duration_s: float | None = Field(None, gt=0)  # default: the task's own limit
    camera: FisheyeConfig = FisheyeConfig()


class Observer:
    """The dataset's preprocessing applied to a live scene (anything with render/tactile_counts)."""

    def __init__(self, cfg: EnvConfig, calibrations: tuple[PadCalibration, PadCalibration]):
        self.cfg, self.calibrations = cfg, calibrations
        self.prep = ImagePrep(cfg.image_size_px, cfg.crop_fraction)

    def image(self, frame_bgr: np.ndarray) -> np.ndarray:
        """(H, W, 3) BGR render -> (S, S, 3) RGB, through the dataset's JPEG round trip."""
        return decode_jpeg(encode_jpeg(prepare_image(frame_bgr, self.prep), self.cfg.jpeg_quality))

    def tactile(self, counts: np.ndarray) -> np.ndarray:
        """(2, 12, 32) counts -> (24, 32) calibrated, left pad on top."""
        left, right = (cal.apply(c) for cal, c in zip(self.calibrations, counts))
        return stack_pads(left, right)


def unloaded_calibration(sensor: TactileSensor, cfg: EnvConfig, rng: np.random.Generator) -> PadCalibration:
    """A pad's calibration from unloaded readings, fitted as the dataset stage fits a session's."""
    zeros = np.zeros_like(sensor.baseline)
    frames = np.stack([sensor.read(zeros, rng) for _ in range(cfg.baseline_frames)])  # (N, 12, 32)
    return PadCalibration(
        sensor.sensor_id, fit_baseline(frames, cfg.quiet_share), cfg.scale_counts, cfg.deadband_counts
    )


class DownstreamEnv:
    """One task in one environment; ``reset()`` starts an episode (seeded), ``step()`` acts."""

    def __init__(self, task: str, seed: int = 0, config: EnvConfig = EnvConfig()):
        self.task = get_task(task)
        if not hasattr(self.task, "stages"):
            raise ValueError(
                f"{task!r} has no staged success; closed-loop tasks: the downstream ones "
                "(touchwild.sim.world.downstream.STAGES)"
            )
        self.task_name, self.seed, self.cfg = task, int(seed), config
        self.max_duration_s = config.max_duration_s or self.task.max_duration_s
        self._episode = -1
        self._camera: FisheyeCamera | None = None

    # -- episode --------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> dict:
        """Start an episode: ``seed`` if given, else the env's seed, then seed + 1, + 2, ..."""
        self.close()
        self._episode += 1
        self.episode_seed = int(seed) if seed is not None else self.seed + self._episode
        spec = DemoSpec(
            self.task_name, self.cfg.environment, self.episode_seed, self.max_duration_s, self.cfg.sensor_ids
        )
        layout_rng, env_rng, expert_rng, *noise = demo_rngs(spec, 5)  # the recorder source's streams
        self.scene = self.task.build(layout_rng)
        self.world = World(
            [self.scene.part],
            spec.environment,
            self.scene.start,
            self.scene.start_width_m,
            env_rng,
            gripper_cfg=GripperConfig(weld_timeconst_s=self.cfg.weld_timeconst_s),
        )
        self.world.lift_m(self.scene.target)
        self.plan = fit_to_duration(
            self.task.expert(self.world, self.scene, expert_rng), self.max_duration_s, expert_rng
        )
        self.sensors = [TactileSensor(sid) for sid in spec.sensor_ids]
        self._noise = noise
        calib_rng = np.random.default_rng([self.episode_seed, 77])
        self.observer = Observer(
            self.cfg, tuple(unloaded_calibration(s, self.cfg, calib_rng) for s in self.sensors)
        )
        self._dt = float(self.world.model.opt.timestep)
        self._tick_steps = int(round(1.0 / (TICK_HZ * self._dt)))
        self._step_ticks = int(round(TICK_HZ / self.cfg.control_rate_hz))
        self._steps, self.k = 0, 0
        self._command = self.scene.start
        wrist, camera = self._wrist_mat(), pose_to_mat(self.world.camera_pose())
        self._cam_in_wrist = np.linalg.inv(wrist) @ camera  # (4, 4) fixed
        self._captured: dict[str, dict[int, object]] = {"image": {}, "tactile": {}}
        self._next_capture = {"image": 0, "tactile": 0}
        self._tick()
        self._capture_due()
        self.last_obs = self._observation(0)
        self._window = deque([self.last_obs] * self.cfg.obs_horizon, maxlen=self.cfg.obs_horizon)
        oracle = self.task.oracle_state(self.world, self.scene)
        self._oracle = deque([oracle] * self.cfg.obs_horizon, maxlen=self.cfg.obs_horizon)
        self.done, self.end_reason = False, None
        return self.last_obs

    def step(self, action) -> tuple[dict, dict]:
        if self.done:
            return self.last_obs, self.info()
        target_cam, width = apply_action(self.reference_pose(), action)
        target = self._wrist_command(target_cam, width)
        start = self._command
        for j in range(1, self._step_ticks + 1):
            s = j / self._step_ticks
            self._command = Command(
                start.pos_m + s * (target.pos_m - start.pos_m),
                slerp(start.quat_wxyz, target.quat_wxyz, s),
                start.width_m + s * (target.width_m - start.width_m),
            )
            self._advance_tick()
        self.k += 1
        self.last_obs = self._observation(self.k)
        self._window.append(self.last_obs)
        self._oracle.append(self.task.oracle_state(self.world, self.scene))
        reason = self.task.end_reason(self.scene)
        if reason is None and self.time_s >= self.max_duration_s - 1e-9:
            reason = TIME_LIMIT
        self.done, self.end_reason = reason is not None, reason
        return self.last_obs, self.info()

    def step_chunk(
        self, chunk, steps: int | None = None, on_step: Callable[[dict, dict], None] | None = None
    ) -> tuple[dict, dict]:
        """Run the first ``steps`` actions (all if None) of a (Ta, 10) chunk; stops when the episode ends.

        Every action in the chunk is relative to the chunk's anchor, the pose in the observation
        at the time of this call (``last_obs["pose"]``, the current step of
        ``policy_observation()``), as a diffusion policy predicts them; each is rebased onto the
        env's own reference (``action_reference``) just before its step, led by ``action_lead_s``
        (``lead_chunk``). ``on_step(obs, info)``
        is called after each step (e.g. to record a rollout video).
        """
        chunk = np.asarray(chunk, dtype=float)
        if chunk.ndim != 2 or chunk.shape[1] != ACTION_DIM or len(chunk) == 0:
            raise ValueError(
                f"an action chunk is (Ta, {ACTION_DIM}) with Ta >= 1 (xyz, rot6d, width per row), "
                f"got shape {chunk.shape}"
            )
        if not np.all(np.isfinite(chunk)):
            raise ValueError("an action chunk must be finite: it has NaN or inf")
        n = len(chunk) if steps is None else int(steps)
        if not 0 <= n <= len(chunk):
            raise ValueError(f"steps must be in [0, {len(chunk)}] for this chunk, got {steps}")
        anchor = self.last_obs["pose"].astype(float)
        led = lead_chunk(chunk, self.cfg.action_lead_s * self.cfg.control_rate_hz)  # (Ta, 10)
        for action in led[:n]:
            if self.done:
                break
            obs, info = self.step(rebase_action(anchor, action, self.reference_pose()))
            if on_step is not None:
                on_step(obs, info)
        return self.last_obs, self.info()

    def policy_observation(self) -> dict[str, np.ndarray]:
        """The last ``obs_horizon`` steps as the policy receives them: image (To, 3, S, S), tactile
        (To, 1, 24, 32), pose (To, 9) in the current step's frame, gripper_width (To, 1), float32."""
        steps = list(self._window)
        stack = {
            key: np.stack([s[key] for s in steps]) for key in ("image", "tactile", "pose", "gripper_width")
        }
        return policy_observation(stack["tactile"], stack["pose"], stack["gripper_width"], stack["image"])

    def privileged_observation(self, keys: Sequence[str]) -> dict[str, np.ndarray]:
        """{"state": (To, len(keys)) float32}: the `state` oracle's privileged observation (the
        objects' poses in the camera frame and the task's decision variable, the ground truth's
        `oracle_*` columns) at the steps of ``policy_observation()``. No other policy may read it."""
        missing = [key for key in keys if key not in self._oracle[-1]]
        if missing:
            known = ", ".join(self._oracle[-1])
            raise ValueError(f"{self.task_name} has no privileged {', '.join(missing)}; it gives {known}")
        return {"state": np.array([[step[key] for key in keys] for step in self._oracle], np.float32)}

    @property
    def time_s(self) -> float:
        return self._steps * self._dt

    def info(self) -> dict:
        """What `step` returns beside the observation: stages so far, done, end reason, time."""
        return {
            "stages": self.task.results(self.scene),
            "done": self.done,
            "end_reason": self.end_reason,
            "time_s": self.time_s,
        }

    # -- physics ----------------------------------------------------------------------------
    def _tick(self) -> None:
        self.world.command(self._command)
        self.task.update(self.world, self.scene, self.time_s)

    def _advance_tick(self) -> None:
        self.world.command(self._command)
        for _ in range(self._tick_steps):
            self.world.step(1)
            self._steps += 1
            self._capture_due()
        self.task.update(self.world, self.scene, self.time_s)

    def _capture_due(self) -> None:
        """Sample each channel for every future step whose (latency-shifted) time is now."""
        period = 1.0 / self.cfg.control_rate_hz
        for channel, latency_ms in (
            ("image", self.cfg.image_latency_ms),
            ("tactile", self.cfg.tactile_latency_ms),
        ):
            lag = int(round(latency_ms / 1000 / self._dt))
            # B023: step_for is only called in this iteration's while loop, with this channel's lag
            step_for = lambda k: max(int(round(k * period / self._dt)) - lag, 0)  # noqa: B023
            while step_for(self._next_capture[channel]) <= self._steps:
                self._captured[channel][self._next_capture[channel]] = self._read(channel)
                self._next_capture[channel] += 1

    def _read(self, channel: str):
        if channel == "image":
            return self.observer.image(self.render())
        return self.observer.tactile(self.tactile_counts())

    def _observation(self, k: int) -> dict:
        image, tactile = self._captured["image"].pop(k), self._captured["tactile"].pop(k)
        return {
            "image": image,
            "tactile": tactile,
            "pose": self.world.camera_pose().astype(np.float32),
            "gripper_width": self.world.finger_base_width(),  # the gripper's sensor, as recorded
            "time_s": self.time_s,
        }

    # -- the scene as the recorder's sources expose it ----------------------------------------
    def render(self) -> np.ndarray:
        if self._camera is None:
            self._camera = FisheyeCamera(self.world.model, CAMERA_NAME, self.cfg.camera)
        return self._camera.render(self.world.data)  # (H, W, 3) BGR

    def tactile_counts(self) -> np.ndarray:
        """(2, 12, 32) uint16 counts now, with each pad's read noise."""
        loads = (self.world.pad_load(0), self.world.pad_load(1))
        return np.stack(
            [
                s.read(force_map(load.yz_m, load.normal_n), rng)
                for s, load, rng in zip(self.sensors, loads, self._noise)
            ]
        )

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    # -- poses ------------------------------------------------------------------------------
    def _wrist_mat(self) -> np.ndarray:
        return pose_to_mat(
            np.concatenate([self.world.body_pos(WRIST_BODY), to_xyzw(self.world.body_quat(WRIST_BODY))])
        )

    def _wrist_command(self, camera_pose: np.ndarray, width_m: float) -> Command:
        wrist = mat_to_pose(pose_to_mat(camera_pose) @ np.linalg.inv(self._cam_in_wrist))
        x, y, z, w = wrist[3:]
        return Command(wrist[:3], np.array([w, x, y, z]), width_m)

    def reference_pose(self) -> np.ndarray:
        """The pose the next action is relative to (7,): ``action_reference``'s choice."""
        if self.cfg.action_reference == "commanded":
            return self.commanded_pose()
        return self.last_obs["pose"].astype(float)

    def commanded_pose(self) -> np.ndarray:
        """The current setpoint as a camera pose (7,)."""
        c = self._command
        wrist = np.concatenate([c.pos_m, to_xyzw(c.quat_wxyz)])
        return mat_to_pose(pose_to_mat(wrist) @ self._cam_in_wrist)

    def expert_action(self) -> np.ndarray:
        """The scripted expert's next action (privileged: its plan and the task's refinement)."""
        t_next = self.time_s + 1.0 / self.cfg.control_rate_hz
        command = self.task.refine(self.world, self.scene, self.plan.command(t_next), self.plan.phase(t_next))
        wrist = np.concatenate([command.pos_m, to_xyzw(command.quat_wxyz)])
        target = mat_to_pose(pose_to_mat(wrist) @ self._cam_in_wrist)
        return relative_action(self.reference_pose(), target, command.width_m)


def make(task: str, seed: int = 0, config: EnvConfig | None = None, **overrides) -> DownstreamEnv:
    """A closed-loop env of a downstream task; ``overrides`` set ``EnvConfig`` fields."""
    base = config or EnvConfig()
    return DownstreamEnv(task, seed, EnvConfig.model_validate({**base.model_dump(), **overrides}))
