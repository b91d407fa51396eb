"""`touchwild deploy`: a trained policy driving a robot at its control rate (docs/deploy.md)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import click

from touchwild.pipeline.commands.options import params_option, repo_params


def _stop_on_sigterm() -> None:
    """SIGTERM stops like Ctrl-C: the robot is held and the log closed."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _measure_camera_latency(camera: str, seconds: float, display_latency_ms: float) -> None:
    from touchwild.pipeline.deploy.camera_latency import measure

    click.echo(
        f"hold the QR clock page (touchwild capture qr-clock) before camera {camera} for {seconds:g} s"
    )
    try:
        result = measure(camera, seconds, display_latency_ms)
    except (ValueError, RuntimeError) as error:
        raise click.ClickException(str(error)) from error
    low, high = result.spread_ms
    click.echo(
        f"camera {camera}: latency {result.latency_ms:.0f} ms over {result.frames} frames that showed a code "
        f"(arrival - lit time p10 {low:.0f}, p90 {high:.0f} ms); in --config: "
        f"latency: {{camera_ms: {result.latency_ms:.0f}}}"
    )


@click.command()
@click.option(
    "--policy", "policy_file", type=click.Path(path_type=Path, dir_okay=False), help="policy_ema.safetensors"
)
@click.option(
    "--evaluation",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    help="out/evaluate/NAME: its policy, task, env, execute_steps and seeds (--robot sim), to compare with",
)
@click.option("--robot", type=click.Choice(["sim", "franky", "ur"]), help="sim, or a real arm's client")
@click.option("--host", default="", help="the arm's address (franky, ur)")
@click.option(
    "--camera", required=True, help="sim (the simulated world's), /dev/videoN, an index, or a video file"
)
@click.option("--left", "left", help="the left pad's serial port, or sim")
@click.option("--right", "right", help="the right pad's serial port, or sim")
@click.option(
    "--session", "session_dir", type=click.Path(path_type=Path, file_okay=False), help="the log folder"
)
@click.option("--task", default="", help="the task (--robot sim: the simulated world's)")
@click.option(
    "--seed", type=int, help="--robot sim: the first episode's seed (default 0, or the evaluation's)"
)
@click.option("--episodes", type=int, help="--robot sim: episodes, seeds seed, seed + 1, ... (default 1)")
@click.option("--config", "config_file", type=click.Path(path_type=Path, dir_okay=False, exists=True),
              help="YAML of DeployConfig fields: latency, safety, env, ... (docs/deploy.md)")  # fmt: skip
@params_option(
    "params_file",
    "params.yaml or a profile: its evaluate.env is the simulated robot's (default: the checkout's)",
)
@click.option("--execute-steps", type=int, help="control steps between observations (default 8)")
@click.option("--max-duration-s", type=float, help="end an episode after this long")
@click.option("--camera-in-flange", default="0,0,0,0,0,0,1", show_default=True,
              help="a real arm's camera pose in its flange frame: x,y,z,qx,qy,qz,qw (m)")  # fmt: skip
@click.option("--no-realtime", is_flag=True, help="franky: allow a kernel without realtime (a simulator)")
@click.option("--stall-camera-after-s", type=float, help="fault test: the camera stops delivering then")
@click.option(
    "--no-stop-key", is_flag=True, help="do not watch the terminal for the stop key (q, Esc, space)"
)
@click.option("--measure-camera-latency-s", type=float,
              help="only film the QR clock page this long and print latency.camera_ms")  # fmt: skip
@click.option(
    "--qr-display-latency-ms", default=0.0, show_default=True, help="the clock page's display delay"
)
def deploy(policy_file, evaluation, robot, host, camera, left, right, session_dir, task, seed, episodes,
           config_file, params_file, execute_steps, max_duration_s, camera_in_flange, no_realtime,
           stall_camera_after_s, no_stop_key, measure_camera_latency_s,
           qr_display_latency_ms) -> None:  # fmt: skip
    """Run a policy on a robot: observations live, latency matched, safety limits, every step logged
    to --session in the raw format."""
    import numpy as np

    import touchwild.models.policy  # noqa: F401  before any MuJoCo EGL context (diffusers may crash after)
    from touchwild.formats.actions import pose_to_mat
    from touchwild.pipeline.deploy.budget import format_budget
    from touchwild.pipeline.deploy.session import SessionSpec, run_session
    from touchwild.pipeline.deploy.settings import deploy_config, evaluate_env, read_evaluation

    if measure_camera_latency_s is not None:
        _measure_camera_latency(camera, measure_camera_latency_s, qr_display_latency_ms)
        return
    missing = [name for name, value in (("--robot", robot), ("--left", left), ("--right", right),
               ("--session", session_dir)) if not value]  # fmt: skip
    if missing:
        raise click.UsageError(f"missing {', '.join(missing)}")
    compared, env, sampler = None, None, None
    if evaluation is not None:
        try:
            compared = read_evaluation(evaluation)
        except ValueError as error:
            raise click.ClickException(str(error)) from error
        job = compared["rollout"]
        policy_file = policy_file or Path(job["policy_file"])
        task, env = task or job["task"], job["env"]
        execute_steps = execute_steps or job["execute_steps"]
        sampler = tuple(job["sampler"]) if job["sampler"] else None
    if compared is not None and seed is None and episodes is None:
        seeds = tuple(compared["seeds"])  # the evaluation's own
    else:
        first = seed if seed is not None else compared["seeds"][0] if compared is not None else 0
        seeds = tuple(range(first, first + (episodes or 1)))
    if policy_file is None:
        raise click.UsageError("give --policy FILE or --evaluation DIR")
    if robot == "sim" and not task:
        raise click.UsageError("--robot sim needs --task (the simulated world's) or --evaluation")
    if robot != "sim" and not host:
        raise click.UsageError(f"--robot {robot} needs --host (the arm's address)")
    overrides = {k: v for k, v in (("execute_steps", execute_steps), ("max_duration_s", max_duration_s)) if v}
    try:
        base_env = evaluate_env(repo_params(params_file)) if robot == "sim" else {}
        config = deploy_config(config_file, policy_file, env, overrides, base_env)
    except (ValueError, FileNotFoundError) as error:
        raise click.ClickException(f"--policy {policy_file}, --config {config_file}: {error}") from error
    mount = np.array([float(v) for v in camera_in_flange.split(",")])
    if mount.shape != (7,):
        raise click.BadParameter("x,y,z,qx,qy,qz,qw: seven numbers", param_hint="--camera-in-flange")
    spec = SessionSpec(
        policy_file, session_dir, robot, camera, {"left": left, "right": right}, config, task, seeds, host,
        pose_to_mat(mount), not no_realtime, sampler, stall_camera_after_s,
        None if no_stop_key or not sys.stdin.isatty() else sys.stdin.fileno(),
    )  # fmt: skip
    _stop_on_sigterm()
    count = len(seeds) if robot == "sim" else 1
    click.echo(f"deploy: {policy_file} on --robot {robot}, {count} episode(s) -> {session_dir}")
    try:
        summary = run_session(spec, echo=click.echo)
    except (ValueError, RuntimeError, FileExistsError, OSError) as error:
        raise click.ClickException(str(error)) from error
    click.echo(format_budget(summary["budget"], config.env.control_rate_hz))
    if "whole_task" in summary:
        w = summary["whole_task"]
        line = f"Whole Task {w['successes']}/{w['n']} [{w['low']:.2f}, {w['high']:.2f}]"
        if compared is not None:
            c = compared["columns"]["Whole Task"]
            interval = f"[{c['low']:.2f}, {c['high']:.2f}]"
            line += f"; evaluation {compared['evaluation']}: {c['successes']}/{c['n']} {interval}"
        click.echo(line)
    click.echo(f"log: {session_dir} (deploy/steps.jsonl, deploy/summary.json)")
    if summary["stops"]:
        last = summary["stops"][-1]
        raise click.ClickException(
            f"{len(summary['stops'])} stop(s); the last: {last['limit']}: {last['message']}"
        )
