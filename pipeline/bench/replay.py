"""`touchwild bench replay`: the ceiling of imitating the demos' poses, per arm stiffness and lead.

Each recorded demo's own dataset chunks (the windows a perfectly trained policy would predict, the
anchor at the env's current control step) drive the closed-loop env on that demo's seed through
`run_episode`, once per `--setting weld:lead` (the arm's weld time constant and `action_lead_s`).
The first setting is the baseline the others are read against (default: the recording hand's weld,
0.03 s, led 0.06). Prints each task's stage columns and end reasons per setting.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click


def replay(
    task: str, demos: int, settings: list[tuple[float, float]], dataset: Path, raw: Path, sessions: str
) -> list[str]:
    """One line per setting: successes per stage column over the first `demos` demos of `task` in
    the sessions matching `sessions` (fnmatch)."""
    from fnmatch import fnmatchcase

    from touchwild.formats.dataset import open_dataset
    from touchwild.models.policy.policy import Policy  # noqa: F401  (torch before any EGL render)
    from touchwild.models.reader import EpisodeWindowDataset, WindowSpec
    from touchwild.pipeline.stages.evaluate import training_seeds
    from touchwild.sim.env import make
    from touchwild.sim.rollout import run_episode

    handle = open_dataset(dataset)
    keys = [k for k in handle.select(tasks=[task]) if fnmatchcase(k.split("/", 1)[0], sessions)][:demos]
    seed_of = {key: seed for seed, key in training_seeds(raw, keys).items()}
    windows = EpisodeWindowDataset(handle, keys, WindowSpec(2, 16, control_rate_hz=10.0), with_images=False)
    first = {}  # episode index -> its first window's index
    for item, (episode, _) in enumerate(windows.index):
        first.setdefault(episode, item)
    lines = []
    for weld, lead in settings:
        columns, ends = Counter(), Counter()
        for e, episode in enumerate(windows.episodes):
            env = make(
                task, image_size_px=64, action_reference="observed", action_lead_s=lead, weld_timeconst_s=weld
            )

            def act(_observation, e=e, env=env, episode=episode):
                row = min(env.k * episode.stride, len(episode.tactile) - 1)
                return windows[first[e] + row]["action"].numpy()  # (Ta, 10)

            result = run_episode(env, act, seed_of[episode.key], execute_steps=8)
            env.close()
            columns.update({k: int(v) for k, v in result.stages.items()})
            ends[result.end_reason] += 1
        cells = ", ".join(f"{k} {columns[k]}/{len(windows.episodes)}" for k in result.stages)
        lines.append(f"  {task}, weld {weld} s, led {lead} s: {cells} (ends {dict(ends)})")
    return lines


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
@click.option("--dataset", type=click.Path(path_type=Path), default=Path("out/dataset"), show_default=True)
@click.option("--raw", type=click.Path(path_type=Path), default=Path("data/raw"), show_default=True)
def replay_command(tasks, demos, settings, sessions, dataset, raw) -> None:
    """Replay the demos' own chunks closed-loop on their seeds, per arm stiffness and lead."""
    parsed = [_setting(s) for s in settings]
    click.echo(f"baseline: weld {parsed[0][0]} s, led {parsed[0][1]} s (the first --setting)")
    for task in tasks:
        for line in replay(task, demos, parsed, dataset, raw, sessions):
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
