"""`touchwild bench replay`: the ceiling of imitating the demos' poses, per arm stiffness and lead.

Each recorded demo's own dataset chunks (the windows a perfectly trained policy would predict, the
anchor at the env's current control step) drive the closed-loop env on that demo's seed through
`run_episode`, once per `--setting weld:lead` (the arm's weld time constant and `action_lead_s`).
The first setting is the baseline the others are read against (default: the recording hand's weld,
0.03 s, led 0.06). `--policy FILE` drives a trained policy on the same seeds at each setting (the
evaluation stage's workers, `pipeline.evaluate.rollouts`): on its own training demos' seeds, a
policy below the chunks' line fails to imitate, not to generalise. Prints each task's stage
columns and end reasons per setting and driver.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click


def replay(
    task: str,
    demos: int,
    settings: list[tuple[float, float]],
    dataset: Path,
    raw: Path,
    sessions: str,
    policies: tuple[Path, ...] = (),
) -> list[str]:
    """One line per setting and driver: successes per stage column over the first `demos` demos of
    `task` in the sessions matching `sessions` (fnmatch), driven by their own chunks, then by each
    policy file in `policies` on the same seeds (a policy's own training demos: how far it is from
    the ceiling where it cannot blame generalisation)."""
    from fnmatch import fnmatchcase

    from touchwild.formats.dataset import open_dataset
    from touchwild.models.policy.config import read_policy_config  # torch before any EGL render
    from touchwild.models.reader import EpisodeWindowDataset, WindowSpec
    from touchwild.pipeline.evaluate.rollouts import RolloutJob, run_episodes
    from touchwild.pipeline.stages.evaluate import training_seeds
    from touchwild.sim.env import EnvConfig, make
    from touchwild.sim.rollout import run_episode

    handle = open_dataset(dataset)
    keys = [k for k in handle.select(tasks=[task]) if fnmatchcase(k.split("/", 1)[0], sessions)][:demos]
    seed_of = {key: seed for seed, key in training_seeds(raw, keys).items()}
    windows = EpisodeWindowDataset(handle, keys, WindowSpec(2, 16, control_rate_hz=10.0), with_images=False)
    seeds = [seed_of[episode.key] for episode in windows.episodes]
    first = {}  # episode index -> its first window's index
    for item, (episode, _) in enumerate(windows.index):
        first.setdefault(episode, item)
    lines = []
    for weld, lead in settings:
        arm = {"action_reference": "observed", "action_lead_s": lead, "weld_timeconst_s": weld}
        results = []
        for e, episode in enumerate(windows.episodes):
            env = make(task, image_size_px=64, **arm)

            def act(_observation, e=e, env=env, episode=episode):
                row = min(env.k * episode.stride, len(episode.tactile) - 1)
                return windows[first[e] + row]["action"].numpy()  # (Ta, 10)

            results.append(run_episode(env, act, seeds[e], execute_steps=8))
            env.close()
        lines.append(_line(f"{task}, weld {weld} s, led {lead} s, the demos' chunks", results))
        for policy in policies:
            config = read_policy_config(policy)
            env = EnvConfig(
                image_size_px=config.vision_tactile.vision.image_size_px,
                obs_horizon=config.obs_horizon,
                **arm,
            )
            driven = list(run_episodes(RolloutJob(policy, task, env, execute_steps=8), seeds))
            lines.append(_line(f"{task}, weld {weld} s, led {lead} s, {policy}", driven))
    return lines


def _line(label: str, results) -> str:
    """`label`: each stage column's successes over `results`, and their end reasons."""
    columns = Counter()
    for result in results:
        columns.update({k: int(v) for k, v in result.stages.items()})
    ends = Counter(result.end_reason for result in results)
    cells = ", ".join(f"{k} {columns[k]}/{len(results)}" for k in results[0].stages)
    return f"  {label}: {cells} (ends {dict(ends)})"


@click.command("replay")
@click.option("--task", "tasks", multiple=True, required=True, help="a downstream task (repeatable)")
@click.option("--demos", default=6, show_default=True, help="demos a task, the dataset's first")
@click.option(
    "--setting", "settings", multiple=True, show_default=True,
    default=("0.03:0.06", "0.015:0.03", "0.01:0.02"),
    help="weld_timeconst_s:action_lead_s; the first is the baseline",
)  # fmt: skip
@click.option(
    "--sessions", default="simdown-*", show_default=True, help="sessions whose demos replay (fnmatch)"
)
@click.option(
    "--policy", "policies", multiple=True, type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="a policy file (policy_ema.safetensors) driven on the same seeds after the chunks (repeatable)",
)  # fmt: skip
@click.option("--dataset", type=click.Path(path_type=Path), default=Path("out/dataset"), show_default=True)
@click.option("--raw", type=click.Path(path_type=Path), default=Path("data/raw"), show_default=True)
def replay_command(tasks, demos, settings, policies, sessions, dataset, raw) -> None:
    """Replay the demos' own chunks closed-loop on their seeds, per arm stiffness and lead, and
    drive the given policies on the same seeds."""
    parsed = [_setting(s) for s in settings]
    click.echo(f"baseline: weld {parsed[0][0]} s, led {parsed[0][1]} s (the first --setting)")
    for task in tasks:
        for line in replay(task, demos, parsed, dataset, raw, sessions, policies):
            click.echo(line)


def _setting(text: str) -> tuple[float, float]:
    """ "weld:lead" -> (weld_timeconst_s, action_lead_s), or a usage error that shows the form."""
    try:
        weld, lead = (float(v) for v in text.split(":"))
    except ValueError:
        raise click.BadParameter(f"{text!r}: give weld_timeconst_s:action_lead_s, e.g. 0.01:0.02") from None
    if weld <= 0 or lead < 0:
        raise click.BadParameter(f"{text!r}: the weld's time constant must be > 0 s and the lead >= 0 s")
    return weld, lead
