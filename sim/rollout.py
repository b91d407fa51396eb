"""One closed-loop episode of a policy in a downstream env: ``run_episode(env, act, seed, execute_steps)``.

``act(observation) -> (Ta, 10) chunk`` is anything with the policy's interface
(``touchwild.models.policy.Policy.act``); the env never imports a model. Each chunk is predicted
from ``env.policy_observation()`` and its first ``execute_steps`` actions run through
``env.step_chunk`` (diffusion_policy's receding horizon), until the episode ends (every stage
decided, a drop, a safety stop or the time limit). The result holds what the evaluation tables
need, the wall time spent in the policy and in the simulator, and, when asked, every control
step's frame and every chunk as predicted (a rollout video, `touchwild view --evaluation`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from touchwild.sim.env import DownstreamEnv

Act = Callable[[dict[str, np.ndarray]], np.ndarray]


@dataclass(frozen=True)
class Frame:
    """One control step of a recorded rollout."""

    image: np.ndarray  # (S, S, 3) uint8 RGB, what the policy saw
    tactile: np.ndarray  # (24, 32) float32, left pad on top
    stages: dict[str, bool]  # each paper column so far (latched)
    time_s: float
    pose: np.ndarray  # (7,) camera pose in the world, x y z qx qy qz qw
    gripper_width: float  # m, the gripper's sensor


@dataclass(frozen=True)
class Chunk:
    """One policy call of a recorded rollout."""

    time_s: float  # when it was predicted
    anchor: np.ndarray  # (7,) the observed pose its actions are relative to
    actions: np.ndarray  # (Ta, 10) as predicted
    executed: int  # how many of them ran (fewer at the episode's end)


@dataclass
class EpisodeResult:
    seed: int
    stages: dict[str, bool]  # each paper column, "Whole Task" included
    end_reason: str  # done, dropped, safety_stop or time_limit
    duration_s: float  # simulated
    steps: int  # control steps
    chunks: int  # policy calls
    policy_s: float  # wall time in `act`
    sim_s: float  # wall time stepping the env
    frames: list[Frame] = field(default_factory=list)  # empty unless recorded
    predicted: list[Chunk] = field(default_factory=list)  # empty unless recorded


def run_episode(
    env: DownstreamEnv, act: Act, seed: int, execute_steps: int, record: bool = False
) -> EpisodeResult:
    """Reset `env` to `seed` and let `act` drive it to the episode's end."""
    if execute_steps < 1:
        raise ValueError(f"execute_steps must be >= 1, got {execute_steps}")
    obs = env.reset(seed)
    info = env.info()
    frames: list[Frame] = []
    predicted: list[Chunk] = []

    def keep(step_obs: dict, step_info: dict) -> None:
        stages = dict(step_info["stages"])
        width = float(step_obs["gripper_width"])
        frames.append(
            Frame(
                step_obs["image"], step_obs["tactile"], stages, step_info["time_s"], step_obs["pose"], width
            )
        )

    if record:
        keep(obs, info)
    chunks, policy_s, sim_s = 0, 0.0, 0.0
    while not env.done:
        start = time.perf_counter()
        chunk = act(env.policy_observation())  # (Ta, 10)
        middle = time.perf_counter()
        anchor, predicted_at, steps_before = env.last_obs["pose"].copy(), env.time_s, env.k
        _, info = env.step_chunk(chunk, min(execute_steps, len(chunk)), keep if record else None)
        policy_s, sim_s = policy_s + middle - start, sim_s + time.perf_counter() - middle
        chunks += 1
        if record:
            predicted.append(Chunk(predicted_at, anchor, chunk, env.k - steps_before))
    return EpisodeResult(
        seed,
        dict(info["stages"]),
        info["end_reason"],
        info["time_s"],
        env.k,
        chunks,
        policy_s,
        sim_s,
        frames,
        predicted,
    )
