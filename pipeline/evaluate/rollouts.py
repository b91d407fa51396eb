"""A policy's closed-loop episodes, spread over worker processes.

Each worker loads the policy from its file at its first episode (one torch thread: the workers
are the parallelism; an error loading it reaches the caller as that episode's exception) and builds
its own env (the `state` oracle also reads the env's privileged observation, which no other
policy is given); episodes are independent (seeded), so their results do not
depend on how many workers ran them. `record` names the seeds whose frames come back for videos;
`replay` runs one seed's episode again, recorded, in this process (`touchwild view --evaluation`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from touchwild.pipeline.pools import fresh_process_pool
from touchwild.sim.env import EnvConfig
from touchwild.sim.rollout import EpisodeResult


@dataclass(frozen=True)
class RolloutJob:
    """What every episode of one evaluation shares."""

    policy_file: Path
    task: str
    env: EnvConfig
    execute_steps: int
    sampler: tuple[str, int] | None = None  # (ddim | ddpm, steps); None: the policy's own DDIM

    def to_dict(self) -> dict:
        """JSON-ready: an evaluation's summary.json keeps its job, so any of its episodes replays."""
        return {
            "policy_file": str(self.policy_file),
            "task": self.task,
            "env": self.env.model_dump(mode="json"),
            "execute_steps": self.execute_steps,
            "sampler": list(self.sampler) if self.sampler else None,
        }

    @classmethod
    def from_dict(cls, data: dict) -> RolloutJob:
        sampler = data["sampler"]
        return cls(
            Path(data["policy_file"]),
            data["task"],
            EnvConfig.model_validate(data["env"]),
            data["execute_steps"],
            (sampler[0], int(sampler[1])) if sampler else None,
        )


_worker: dict = {}  # the policy and env of this worker process, built by `_start_worker`


def _start_worker(job: RolloutJob) -> None:
    import torch

    import touchwild.sim as sim
    from touchwild.models.policy import Policy

    torch.set_num_threads(1)
    policy = Policy.load(job.policy_file)
    if job.sampler is not None:
        policy.use_sampler(*job.sampler)
    generator = torch.Generator()
    env = sim.make(job.task, config=job.env)
    keys = policy.config.state_keys  # the `state` oracle's: the env's privileged observation

    def act(observation: dict) -> np.ndarray:
        privileged = env.privileged_observation(keys) if keys else {}
        return policy.act({**observation, **privileged}, generator)

    _worker.update(job=job, env=env, act=act, generator=generator)


def _episode(job: RolloutJob, seed: int, record: bool) -> EpisodeResult:
    from touchwild.sim.rollout import run_episode

    if _worker.get("job") != job:
        _start_worker(job)
    _worker["generator"].manual_seed(seed)  # the DDIM noise of an episode follows from its seed alone
    return run_episode(_worker["env"], _worker["act"], seed, job.execute_steps, record)


def replay(job: RolloutJob, seed: int) -> EpisodeResult:
    """`seed`'s episode of `job` in this process, every frame and chunk recorded: the episode its
    evaluation ran (seeded), while the policy file and the code are the same."""
    return _episode(job, seed, record=True)


def run_episodes(
    job: RolloutJob, seeds: Iterable[int], record: set[int] = frozenset(), workers: int = 0
) -> Iterator[EpisodeResult]:
    """Every seed's episode, in the order of `seeds`; frames only for the seeds in `record`."""
    seeds = list(seeds)
    count = min(workers or os.cpu_count() or 1, len(seeds)) or 1
    with fresh_process_pool(count) as pool:
        yield from pool.map(_episode, [job] * len(seeds), seeds, [s in record for s in seeds])
