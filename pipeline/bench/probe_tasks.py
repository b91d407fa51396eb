"""`touchwild bench probe --task T` for the paper's downstream tasks: is the expert's decision
variable in the pads or in the picture?

Each task's scripted expert decides on one hidden variable (``DownstreamTask.hidden_variable``):
the rod's in-hand angle (test tube, pencil), the bulb's compression that sets the drawn volume
(fluid), the eraser's normal force on the board (whiteboard). Episodes are played through the
closed-loop env (``touchwild.sim.make``), so the features are exactly a policy's observations
(the dataset's preprocessing: calibrated 24x32 tactile, 224 px JPEG-round-tripped image); episodes
cycle through the world's environments; frames are kept while the object is in the hand (and, for
the whiteboard, pressing the board). As a policy sees two observations (the paper's obs horizon),
each feature is the frame now and its change since the previous step. Ridge probes
(``probe_features.probe_score``: alpha by inner folds over episodes, R^2 on held-out episodes) map
tactile, a 16x12 thumbnail and a random-init CNN's features to the variable. The env's speed
(simulated seconds per wall second, one core, rendering included) is printed beside.
"""

from __future__ import annotations

import time

import click
import numpy as np
from tqdm import tqdm

from touchwild.pipeline.bench.probe_features import (
    cnn_features,
    pixel_features,
    probe_score,
    shrink,
    tactile_features,
)
from touchwild.pipeline.pools import fresh_process_pool

DOWNSTREAM = frozenset({"test_tube_collection", "pencil_insertion", "fluid_transfer", "whiteboard_erasing"})
SKIP_S = 1.0  # the expert's lead-in hold


def episode(task: str, seed: int, environment: str = "lab") -> dict:
    """One expert episode through the env: per-step features, the hidden variable, timing."""
    from touchwild.sim.env import make

    env = make(task, seed=seed, environment=environment)
    key, floor = env.task.hidden_variable, env.task.probe_min
    obs = env.reset()
    previous = (obs["tactile"].reshape(-1), shrink(obs["image"]))
    tactile, images, ys = [], [], []
    start = time.perf_counter()
    while True:
        obs, info = env.step(env.expert_action())
        state = env.task.state(env.world, env.scene)
        now = (obs["tactile"].reshape(-1), shrink(obs["image"]))  # (768,), (72, 96, 3)
        if obs["time_s"] >= SKIP_S and state.get("held", 1.0) > 0 and (floor is None or state[key] > floor):
            tactile.append(np.stack([now[0], previous[0]]))
            images.append(np.stack([now[1], previous[1]]))
            ys.append(state[key])
        previous = now
        if info["done"]:
            break
    wall = time.perf_counter() - start
    env.close()
    return {
        "tactile": np.stack(tactile),
        "images": np.stack(images),
        "y": np.array(ys),
        "sim_s": info["time_s"],
        "wall_s": wall,
        "whole": info["stages"]["Whole Task"],
        "key": key,
    }


def probe_task(task: str, episodes: int, seed: int, workers: int) -> dict:
    from touchwild.sim.world import ENVIRONMENTS

    seeds = [seed * 1000 + i for i in range(episodes)]
    places = [ENVIRONMENTS[i % len(ENVIRONMENTS)] for i in range(episodes)]  # the image must generalise
    with fresh_process_pool(workers) as pool:
        runs = list(
            tqdm(
                pool.map(episode, [task] * episodes, seeds, places), total=episodes, desc=task, unit="episode"
            )
        )
    y = np.concatenate([r["y"] for r in runs])
    groups = np.concatenate([np.full(len(r["y"]), i) for i, r in enumerate(runs)])
    images = np.concatenate([r["images"] for r in runs])  # (N, 2, 72, 96, 3)
    features = {
        "tactile": tactile_features(np.concatenate([r["tactile"] for r in runs])),
        "pixels": pixel_features(images),
        "CNN": cnn_features(images, seed),
    }
    test = np.isin(groups, np.random.default_rng(seed).choice(episodes, max(1, episodes // 4), replace=False))
    scores = {name: probe_score(x, y, groups, test) for name, x in features.items()}
    return {
        "key": runs[0]["key"],
        "pairs": len(y),
        "scores": scores,
        "realtime": sum(r["sim_s"] for r in runs) / sum(r["wall_s"] for r in runs),
        "expert": float(np.mean([r["whole"] for r in runs])),
    }


def probe_downstream(tasks, episodes: int, seed: int, workers: int) -> None:
    """Print, per task, the hidden variable's held-out R^2 from tactile and from the image."""
    if episodes < 4:
        raise click.ClickException("--demos must be at least 4 (a quarter of the episodes is held out)")
    click.echo(f"{episodes} expert episodes per task through touchwild.sim.make; R^2 on held-out episodes")
    click.echo(
        f"{'task':22s}{'hidden variable':22s}{'pairs':>7s}{'tactile':>9s}{'pixels':>9s}{'CNN':>9s}"
        f"{'expert':>8s}{'x realtime':>11s}  verdict"
    )
    for task in tasks:
        r = probe_task(task, episodes, seed, workers)
        s = r["scores"]
        verdict = (
            "tactile better" if s["tactile"] > max(s["pixels"], s["CNN"]) + 0.1 else "NOT clearly better"
        )
        click.echo(
            f"{task:22s}{r['key']:22s}{r['pairs']:7d}{s['tactile']:9.3f}{s['pixels']:9.3f}{s['CNN']:9.3f}"
            f"{r['expert']:8.2f}{r['realtime']:11.2f}  {verdict}"
        )
