"""`touchwild bench fit`: how closely a policy's chunks follow its own demos, chunk step by step.

A policy that fails in the closed loop where its demos succeed either fits their windows too
coarsely or meets states the windows never held. This measures the first: on windows of the task's
demos in the dataset (its training demos among them), each chunk step's distance (mm) between the
demo's position and the policy's, over several draws of the sampler per window, split into the
draws' spread around their mean and the bias of that mean. The `state` oracle reads its privileged
state from the sessions' ground truth (`--raw`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import click


@dataclass(frozen=True)
class StepFit:
    """One chunk step's positions over the windows, in mm."""

    step: int  # 1: the first action of the chunk
    motion: float  # the demo's distance from the anchor pose
    error: float  # mean |draw - demo| over windows and draws
    median: float  # the median of the same
    spread: float  # mean |draw - mean of the window's draws|
    bias: float  # mean |mean of the window's draws - demo|


def chunk_fit(predict: Callable, obs: dict, actions, draws: int, steps: list[int]) -> list[StepFit]:
    """`predict(obs) -> (N, Ta, 10)` drawn `draws` times against the demos' `actions` (N, Ta, 10);
    the rows of `steps` (1-based)."""
    import torch

    demo = actions[..., :3] * 1000  # (N, Ta, 3) mm
    drawn = torch.stack([predict(obs)[..., :3] * 1000 for _ in range(draws)])  # (K, N, Ta, 3)
    mean = drawn.mean(dim=0)  # (N, Ta, 3)
    error = (drawn - demo).norm(dim=-1)  # (K, N, Ta)
    spread = (drawn - mean).norm(dim=-1).mean(dim=0)  # (N, Ta)
    bias = (mean - demo).norm(dim=-1)  # (N, Ta)
    motion = demo.norm(dim=-1)  # (N, Ta)
    return [
        StepFit(
            s,
            float(motion[:, s - 1].mean()),
            float(error[:, :, s - 1].mean()),
            float(error[:, :, s - 1].median()),
            float(spread[:, s - 1].mean()),
            float(bias[:, s - 1].mean()),
        )
        for s in steps
    ]


def _windows(policy, dataset: Path, raw: Path, task: str, control_rate_hz: float):
    """The task's demos in the dataset as `policy` reads them (images only for an image row)."""
    from touchwild.formats.dataset import open_dataset
    from touchwild.models.reader import EpisodeWindowDataset, WindowSpec

    handle = open_dataset(dataset)
    keys = list(handle.select(tasks=[task]))
    if not keys:
        raise click.ClickException(f"{dataset} has no demo of task {task!r}")
    config = policy.config
    states = None
    if config.state_keys:
        from touchwild.pipeline.oracle_state import OracleStateError, oracle_states

        try:
            names, states = oracle_states(raw, handle, keys)
        except OracleStateError as error:
            raise click.ClickException(str(error)) from error
        if names != config.state_keys:
            raise click.ClickException(
                f"the ground truth under {raw} gives {len(names)} oracle values, the policy reads "
                f"{len(config.state_keys)} others: record the sessions with the policy's version"
            )
    spec = WindowSpec(config.obs_horizon, config.action_horizon, control_rate_hz)
    with_images = "image" in policy.obs_encoder.reads
    return EpisodeWindowDataset(handle, keys, spec, with_images=with_images, state=states), len(keys)


@click.command("fit")
@click.option("--task", required=True, help="the policy's downstream task")
@click.option(
    "--policy", "policy_file", required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="a policy file (policy_ema.safetensors)",
)  # fmt: skip
@click.option("--windows", "count", default=300, show_default=True, help="windows drawn at random (seed 0)")
@click.option("--draws", default=4, show_default=True, help="chunks sampled per window")
@click.option("--control-rate-hz", default=10.0, show_default=True, help="policy.control_rate_hz of its run")
@click.option("--dataset", type=click.Path(path_type=Path), default=Path("out/dataset"), show_default=True)
@click.option("--raw", type=click.Path(path_type=Path), default=Path("data/raw"), show_default=True)
def fit(task, policy_file, count, draws, control_rate_hz, dataset, raw) -> None:
    """Each chunk step's distance from the demos' own positions: error, spread of the draws, bias."""
    import numpy as np
    import torch

    from touchwild.models.policy import Policy

    if draws < 2:
        raise click.BadParameter("give at least 2 draws: the spread needs two", param_hint="--draws")
    policy = Policy.load(policy_file)
    windows, demos = _windows(policy, dataset, raw, task, control_rate_hz)
    items = np.random.default_rng(0).permutation(len(windows))[:count]
    picked = [windows[int(i)] for i in items]
    obs = {k: torch.stack([w["obs"][k] for w in picked]) for k in picked[0]["obs"]}
    actions = torch.stack([w["action"] for w in picked])  # (N, Ta, 10)
    generator = torch.Generator().manual_seed(0)
    horizon = policy.config.action_horizon
    steps = sorted({1, min(4, horizon), min(8, horizon), horizon})
    rows = chunk_fit(lambda o: policy.predict(o, generator), obs, actions, draws, steps)
    click.echo(f"{task}, {policy_file}: {len(picked)} windows of {demos} demos, {draws} draws each (mm)")
    click.echo("  step  demo moves  error (median)  spread of draws  bias of their mean")
    for r in rows:
        error = f"{r.error:5.2f} ({r.median:5.2f})"
        click.echo(f"  {r.step:4d}  {r.motion:10.1f}  {error}  {r.spread:15.2f}  {r.bias:18.2f}")
