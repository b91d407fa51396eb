"""`touchwild bench deploy`: the deployment loop's budget at the control rate, on the simulated robot.

Runs `touchwild deploy --robot sim --camera sim --left sim --right sim` (the simulated world in
real time, its pads through emulated serial ports and the recorder's reader) for `--episodes`
seeds and prints, per policy call, the observation's age when inference starts, the inference
time and the slack (the cycle's end minus the time its plan was sent: negative is over budget),
p50 and p99 (slack: p1, its worst side), and the rows dropped to latency. Beside them, the
baseline measured in the same run: `policy.act` alone, on an observation of the same shapes,
with nothing else running (what the loop's threads and the world cost the policy).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import click
import numpy as np


def _act_alone(policy_file: Path, repeats: int) -> tuple[float, float]:
    """Median and p99 ms of `policy.act` alone, after one warm-up call."""
    import time

    import torch

    from touchwild.formats.observation import observation_spec
    from touchwild.pipeline.deploy.session import load_policy

    policy, info, generator = load_policy(policy_file, None)
    spec = observation_spec(policy.config.vision_tactile.vision.image_size_px)
    obs = {key: np.zeros((info.obs_horizon, *k.shape), np.float32) for key, k in spec.items()}
    obs["pose"][:, [3, 7]] = 1.0  # identity rotations
    policy.act(obs, generator)
    times = []
    with torch.no_grad():
        for _ in range(repeats):
            start = time.perf_counter()
            policy.act(obs, generator)
            times.append((time.perf_counter() - start) * 1000)
    return float(np.median(times)), float(np.percentile(times, 99))


@click.command("deploy")
@click.option("--policy", "policy_file", type=click.Path(path_type=Path, dir_okay=False, exists=True))
@click.option("--evaluation", type=click.Path(path_type=Path, file_okay=False, exists=True),
              help="out/evaluate/NAME: its policy, task and env")  # fmt: skip
@click.option("--task", default="", help="the simulated task (with --policy)")
@click.option("--episodes", default=2, show_default=True)
@click.option("--seed", default=3_000_000, show_default=True, help="the first episode's seed")
@click.option("--config", "config_file", type=click.Path(path_type=Path, dir_okay=False, exists=True),
              help="a deployment's --config (its limits and latencies; default: the defaults)")  # fmt: skip
@click.option("--max-duration-s", type=float, help="each episode's limit (default: the task's own)")
@click.option("--threads", default=1, show_default=True, help="torch threads for the policy")
@click.option("--repeats", default=20, show_default=True, help="policy calls of the baseline")
@click.option("--session", "session_dir", type=click.Path(path_type=Path, file_okay=False),
              help="keep the session folder here (default: a temporary one)")  # fmt: skip
def deploy(
    policy_file, evaluation, task, episodes, seed, config_file, max_duration_s, threads, repeats, session_dir
) -> None:
    """The deployment loop's per-step budget at the control rate (p50/p99), beside `policy.act` alone."""
    import torch

    import touchwild.models.policy  # noqa: F401  before any MuJoCo EGL context
    from touchwild.pipeline.bench.timing import busy_cpus, machine_line
    from touchwild.pipeline.commands.options import repo_params
    from touchwild.pipeline.deploy.budget import format_budget
    from touchwild.pipeline.deploy.session import SessionSpec, run_session
    from touchwild.pipeline.deploy.settings import deploy_config, evaluate_env, read_evaluation

    env, execute = None, {}
    if evaluation is not None:
        job = read_evaluation(evaluation)["rollout"]
        policy_file, task, env = policy_file or Path(job["policy_file"]), task or job["task"], job["env"]
        execute = {"execute_steps": job["execute_steps"]}
    if policy_file is None or not task:
        raise click.UsageError("give --evaluation DIR, or --policy FILE and --task")
    torch.set_num_threads(threads)
    click.echo(machine_line(busy_cpus()))
    median, p99 = _act_alone(policy_file, repeats)
    click.echo(f"baseline: policy.act alone, {threads} thread(s): p50 {median:.0f} / p99 {p99:.0f} ms")
    if max_duration_s is not None:
        env = {**(env or {}), "max_duration_s": max_duration_s}
    config = deploy_config(config_file, policy_file, env, execute, evaluate_env(repo_params(None)))
    with tempfile.TemporaryDirectory(prefix="touchwild-bench-deploy-") as scratch:
        folder = session_dir or Path(scratch) / "bench-deploy"
        seeds = tuple(range(seed, seed + episodes))
        pads = {"left": "sim", "right": "sim"}
        spec = SessionSpec(policy_file, folder, "sim", "sim", pads, config, task, seeds)
        summary = run_session(spec, echo=click.echo)
    click.echo(format_budget(summary["budget"], config.env.control_rate_hz))
    lag = max(e["max_lag_ms"] for e in summary["episodes"])
    click.echo(f"the simulated robot's worst lag behind the host clock: {lag:.0f} ms")
    budget = summary["budget"]
    if budget.get("chunks"):
        verdict = "no cycle over budget at p99" if budget["slack_ms_p01"] >= 0 else "OVER BUDGET at p99"
        click.echo(f"{verdict} (slack p1 {budget['slack_ms_p01']:.0f} ms)")
