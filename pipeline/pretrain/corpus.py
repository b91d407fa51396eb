"""The demos a pretraining variant trains, validates and is scored on.

The test split is fixed for every variant: whole demos drawn by `formats.dataset.split_demos` from
every in-distribution demo, whatever the variant leaves out, so held-out-task and data-size
variants are scored on the same frames. Out-of-distribution environments are kept apart for their
own score and figure. A variant then drops its excluded tasks from train and val and keeps a
seeded share of the training demos (the data-size curve; smaller shares are subsets of larger).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from touchwild.formats.dataset import DatasetHandle, split_demos


@dataclass(frozen=True)
class Corpus:
    train: list[str]
    val: list[str]
    test: list[str]  # the same for every variant of one dataset
    ood: list[str]  # demos of the out-of-distribution environments
    excluded: list[str]  # demos of the variant's excluded tasks, left out of train and val


def select_corpus(
    handle: DatasetHandle,
    *,
    val_fraction: float,
    test_fraction: float,
    seed: int,
    ood_environments: tuple[str, ...] = (),
    exclude_tasks: tuple[str, ...] = (),
    demo_fraction: float = 1.0,
    tasks: tuple[str, ...] = (),
) -> Corpus:
    """Episode keys per split; raises naming the filter when a split would be empty."""
    episodes = handle.episodes
    rows = list(zip(handle.keys, episodes["task"].to_pylist(), episodes["environment"].to_pylist()))
    known_tasks = sorted({task for _, task, _ in rows})
    for name in (*tasks, *exclude_tasks):
        if name not in known_tasks:
            raise ValueError(
                f"{handle.root}: no demos of task {name!r} (tasks: {', '.join(known_tasks)}); "
                "fix pretrain.tasks / the variant's exclude_tasks, or record that task"
            )
    chosen = [(k, t, e) for k, t, e in rows if not tasks or t in tasks]
    ood = sorted(k for k, _, e in chosen if e in ood_environments)
    inside = [(k, t) for k, t, e in chosen if e not in ood_environments]
    split = split_demos([k for k, _ in inside], val_fraction, test_fraction, seed)
    dropped = {k for k, t in inside if t in exclude_tasks}
    train = [k for k in split.train if k not in dropped]
    keep = int(round(len(train) * demo_fraction))
    order = np.random.default_rng(seed).permutation(len(train))
    train = sorted(train[i] for i in order[:keep])
    corpus = Corpus(train, [k for k in split.val if k not in dropped], split.test, ood, sorted(dropped))
    for side in ("train", "test"):
        if not getattr(corpus, side):
            raise ValueError(
                f"{handle.root}: the {side} split is empty ({len(inside)} in-distribution demos, "
                f"{len(dropped)} excluded, demo_fraction {demo_fraction}); record more demos "
                "or lower test_fraction"
            )
    return corpus
