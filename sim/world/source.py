"""The MuJoCo world as the recorder's ``DemoSource``: ``make_source(spec)``.

Time: the recorder asks for the world at true times; the source steps physics (2 ms) up to
them and refreshes the expert's command at ``control_rate_hz``. Randomness: one
``SeedSequence`` from the demo seed, task and environment names feeds separate generators for
layout, environment look, expert and each pad's noise, so changing one never shifts another.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from touchwild.sim.source import DemoSpec
from touchwild.sim.world.camera import FisheyeCamera, FisheyeConfig
from touchwild.sim.world.experts import fit_to_duration
from touchwild.sim.world.gripper import CAMERA_NAME
from touchwild.sim.world.mjcf import PhysicsConfig
from touchwild.sim.world.sim import World
from touchwild.sim.world.state import privileged_state
from touchwild.sim.world.tactile import TactileConfig, TactileSensor
from touchwild.sim.world.tasks import get_task


@dataclass(frozen=True)
class SourceConfig:
    control_rate_hz: float = 100.0
    camera: FisheyeConfig = FisheyeConfig()
    physics: PhysicsConfig = PhysicsConfig()
    tactile: TactileConfig = TactileConfig()
    read_noise: bool = False  # the session recorder adds ADC noise itself


def demo_rngs(spec: DemoSpec, n: int) -> list[np.random.Generator]:
    """``n`` independent generators fixed by (seed, task, environment)."""
    key = (zlib.crc32(spec.task.encode()), zlib.crc32(spec.environment.encode()))
    seq = np.random.SeedSequence(entropy=int(spec.seed), spawn_key=key)
    return [np.random.default_rng(child) for child in seq.spawn(n)]


class MujocoDemoSource:
    """One demonstration: a task's scene in an environment, played by its scripted expert."""

    def __init__(self, spec: DemoSpec, cfg: SourceConfig = SourceConfig()):
        if spec.duration_s <= 0:
            raise ValueError(f"demo duration must be positive, got {spec.duration_s} s")
        self.spec = spec
        self.cfg = cfg
        self.duration_s = float(spec.duration_s)
        layout_rng, env_rng, expert_rng, *noise = demo_rngs(spec, 5)
        self.task = get_task(spec.task)
        self.scene = self.task.build(layout_rng)
        self.world = World(
            [self.scene.part],
            spec.environment,
            self.scene.start,
            self.scene.start_width_m,
            env_rng,
            cfg.physics,
        )
        self.world.lift_m(self.scene.target)  # remember the start height
        self.plan = fit_to_duration(
            self.task.expert(self.world, self.scene, expert_rng), self.duration_s, expert_rng
        )
        self.sensors = [TactileSensor(sensor_id, cfg.tactile) for sensor_id in spec.sensor_ids]
        self.noise_rngs = noise
        self._camera: FisheyeCamera | None = None
        self._dt = float(self.world.model.opt.timestep)
        self._control_steps = max(int(round(1.0 / (cfg.control_rate_hz * self._dt))), 1)
        self._steps = 0
        self._counts: tuple[int, np.ndarray | None] = (-1, None)  # (step, counts) of the last read
        self._control()

    @property
    def physics_steps(self) -> int:
        """Physics steps taken so far."""
        return self._steps

    def _control(self) -> None:
        t = self._steps * self._dt
        command = self.task.refine(self.world, self.scene, self.plan.command(t), self.plan.phase(t))
        self.world.command(command)
        self.task.update(self.world, self.scene, t)

    def advance(self, t_s: float) -> None:
        """Step physics to the last 2 ms tick at or before ``t_s`` (control ticks on the way)."""
        target = int(np.floor(t_s / self._dt + 1e-6))
        while self._steps < target:
            to_control = self._control_steps - self._steps % self._control_steps
            n = min(to_control, target - self._steps)
            self.world.step(n)
            self._steps += n
            if self._steps % self._control_steps == 0:
                self._control()

    def render(self) -> np.ndarray:
        if self._camera is None:
            self._camera = FisheyeCamera(self.world.model, CAMERA_NAME, self.cfg.camera)
        return self._camera.render(self.world.data)  # (H, W, 3) BGR

    def pad_forces(self) -> np.ndarray:
        """True taxel forces now: (2, 12, 32) newtons, left then right."""
        return np.stack([self.world.pad_load(pad).taxel_forces(self.cfg.tactile) for pad in (0, 1)])

    def tactile_counts(self) -> np.ndarray:
        """Noise-free ADC counts (2, 12, 32) uint16: the recorder adds the read noise.

        With ``SourceConfig.read_noise`` on (closed-loop use without a recorder), the pads'
        own noise is drawn from this demo's generators instead.
        """
        if self.cfg.read_noise or self._counts[0] != self._steps:  # both pads per sample time
            forces = self.pad_forces()  # (2, 12, 32)
            rngs = self.noise_rngs if self.cfg.read_noise else (None, None)
            counts = np.stack([s.read(f, rng) for s, f, rng in zip(self.sensors, forces, rngs)])
            self._counts = (self._steps, counts)
        return self._counts[1].copy()

    def pose(self) -> np.ndarray:
        return self.world.camera_pose()

    def gripper_width(self) -> float:
        """The gripper's own width reading: the finger bases (``World.finger_base_width``)."""
        return self.world.finger_base_width()

    def state(self) -> dict[str, float]:
        t = self._steps * self._dt
        return {
            **privileged_state(self.world, self.task, self.scene),
            "phase": float(_phase_index(self.plan.phase(t))),
        }

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None


PHASES = (
    "approach",
    "descend",
    "grasp",
    "lift",
    "hold",
    "transport",
    "place",
    "release",
    "retreat",
    "squeeze",
    "press",
    "wipe",
    "push",
    "insert",
    "pull",
    "open",
)


def _phase_index(phase: str) -> int:
    """Phases as numbers for the ground-truth table (-1: a phase not in ``PHASES``)."""
    return PHASES.index(phase) if phase in PHASES else -1


def make_source(spec: DemoSpec) -> MujocoDemoSource:
    """The recorder's factory for the "mujoco" source."""
    return MujocoDemoSource(spec)
