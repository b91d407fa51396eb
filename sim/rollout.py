"""One closed-loop episode of a policy in a downstream env: ``run_episode(env, act, seed, execute_steps)``.

``act(observation) -> (Ta, 10) chunk`` is anything with the policy's interface
(``touchwild.models.policy.Policy.act``); the env never imports a model. Each chunk is predicted
from ``env.policy_observation()`` and its first ``execute_steps`` actions run through
``env.step_chunk`` (diffusion_policy's receding horizon), until the episode ends (every stage
decided, a drop, a safety stop or the time limit). The result holds what the evaluation tables
need, the wall time spent in the policy and in the simulator, and, when asked, the frames of a
rollout video.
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


def run_episode(
    env: DownstreamEnv, act: Act, seed: int, execute_steps: int, record: bool = False
) -> EpisodeResult:
    """Reset `env` to `seed` and let `act` drive it to the episode's end."""
    if execute_steps < 1:
        raise ValueError(f"execute_steps must be >= 1, got {execute_steps}")
    obs = env.reset(seed)
    info = env.info()
    frames: list[Frame] = []

    def keep(step_obs: dict, step_info: dict) -> None:
        frames.append(
            Frame(step_obs["image"], step_obs["tactile"], dict(step_info["stages"]), step_info["time_s"])
        )

    if record:
        keep(obs, info)
    chunks, policy_s, sim_s = 0, 0.0, 0.0
    while not env.done:
        start = time.perf_counter()
        chunk = act(env.policy_observation())  # (Ta, 10)
        middle = time.perf_counter()
        _, info = env.step_chunk(chunk, min(execute_steps, len(chunk)), keep if record else None)
        policy_s, sim_s = policy_s + middle - start, sim_s + time.perf_counter() - middle
        chunks += 1
    return EpisodeResult(
        seed, dict(info["stages"]), info["end_reason"], info["time_s"], env.k, chunks, policy_s, sim_s, frames
    )
