"""The live observation: the newest samples of camera, pads and robot -> what the policy was trained on.

For each of the policy's To steps, at the newest camera frame's capture time and 1, 2, ... control
periods before it, the camera frame, each pad's frame and the robot state captured nearest to
that time are taken; the image and pads go through the env's `Observer` (the dataset stage's
crop, resize and JPEG round trip; each pad's calibration, stacked left over right) and the steps
through `formats.observation.policy_observation`, the converter of training and evaluation alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.formats.observation import policy_observation
from touchwild.formats.preprocess import PadCalibration, fit_baseline
from touchwild.pipeline.deploy.streams import Stamped, Stream
from touchwild.sim.env import EnvConfig, Observer


@dataclass(frozen=True)
class LiveObservation:
    policy: dict[str, np.ndarray]  # policy_observation's keys, each (To, ...)
    anchor_pose: np.ndarray  # (7,) the robot's pose at the newest step: the chunk's frame
    time_ns: int  # the newest step's capture time (its camera frame's)
    samples: dict[str, list[Stamped]]  # per source ("camera", "left", "right", "robot"), each step's sample

    def times(self) -> dict[str, list[int]]:
        return {name: [s.time_ns for s in steps] for name, steps in self.samples.items()}


def calibrate(pads: dict[str, Stream], cfg: EnvConfig) -> tuple[PadCalibration, PadCalibration]:
    """Each pad's calibration from its last `baseline_frames` frames, taken unloaded (fingers open),
    fitted as the dataset stage fits a session's and the env fits its own at reset."""
    calibrations = []
    for side, sensor_id in zip(("left", "right"), cfg.sensor_ids):
        frames = [s.value for s in pads[side].last(cfg.baseline_frames)]
        if len(frames) < cfg.baseline_frames:
            raise ValueError(
                f"{pads[side].name}: {len(frames)} frames to calibrate from, {cfg.baseline_frames} needed"
            )
        baseline = fit_baseline(np.stack(frames), cfg.quiet_share)  # (12, 32)
        calibrations.append(PadCalibration(sensor_id, baseline, cfg.scale_counts, cfg.deadband_counts))
    return calibrations[0], calibrations[1]


class ObservationBuilder:
    def __init__(self, cfg: EnvConfig, calibrations: tuple[PadCalibration, PadCalibration], obs_horizon: int):
        self.observer = Observer(cfg, calibrations)
        self.obs_horizon = obs_horizon
        self.period_ns = int(round(1e9 / cfg.control_rate_hz))
        self._images: dict[int, np.ndarray] = {}  # camera frame index -> (S, S, 3) RGB, prepared once

    def build(self, camera: Stream, pads: dict[str, Stream], robot: Stream) -> LiveObservation:
        newest = camera.newest()
        if newest is None:
            raise ValueError(f"{camera.name}: no frame yet")
        times = [
            newest.time_ns - (self.obs_horizon - 1 - j) * self.period_ns for j in range(self.obs_horizon)
        ]
        sources = {"camera": camera, "left": pads["left"], "right": pads["right"], "robot": robot}
        samples = {name: [stream.nearest(t) for t in times] for name, stream in sources.items()}
        images = np.stack([self._image(s) for s in samples["camera"]])  # (To, S, S, 3)
        tactile = np.stack(
            [
                self.observer.tactile(np.stack([left.value, right.value]))
                for left, right in zip(samples["left"], samples["right"])
            ]
        )  # (To, 24, 32)
        pose = np.stack([s.value.pose for s in samples["robot"]])  # (To, 7)
        width = np.array([s.value.width_m for s in samples["robot"]])  # (To,)
        obs = policy_observation(tactile, pose, width, images)
        return LiveObservation(obs, pose[-1].astype(float), newest.time_ns, samples)

    def _image(self, frame: Stamped) -> np.ndarray:
        if frame.index not in self._images:
            self._images = {k: v for k, v in self._images.items() if k > frame.index - 8}  # the last few
            self._images[frame.index] = self.observer.image(frame.value)  # (S, S, 3) RGB
        return self._images[frame.index]
