"""The windows reader's rate for `touchwild bench policy`: `EpisodeWindowDataset` through a
DataLoader with 0 and 1 worker, on a task's demos of the dataset, to set beside the model's."""

from __future__ import annotations

import time
from pathlib import Path


def reader_rates(dataset: Path, task: str, params, samples: int) -> tuple[dict[int, float], str] | str:
    """Windows/s of `task`'s demos through a DataLoader with 0 and 1 worker ({workers: rate}, a
    description), or the SKIP line saying what to run."""
    import numpy as np
    from torch.utils.data import DataLoader

    from touchwild.formats.dataset import StaleDatasetError, open_dataset
    from touchwild.models.reader import EpisodeWindowDataset, WindowSpec

    try:
        handle = open_dataset(dataset)
    except (FileNotFoundError, StaleDatasetError) as error:
        return f"  SKIP  reader: {error} (run `dvc repro dataset`)"
    keys = handle.select(tasks=[task])
    if not keys:
        tasks = sorted(set(handle.episodes["task"].to_pylist()))
        return (
            f"  SKIP  reader: {handle.root} has no demo of task {task!r} "
            f"(its tasks: {', '.join(tasks) or 'none'}); "
            "record them with `dvc repro sim_record_downstream dataset` or pass --task"
        )
    model = params.model
    start = time.perf_counter()
    windows = EpisodeWindowDataset(
        handle, keys, WindowSpec(model.obs_horizon, model.action_horizon, params.control_rate_hz)
    )
    loaded = time.perf_counter() - start
    if not len(windows):
        return f"  SKIP  reader: none of the {len(keys)} demos of {task!r} spans one window (too short)"
    anchors = np.arange(0, len(windows), params.anchor_every)
    picks = np.random.default_rng(0).permutation(anchors)[:samples].tolist()  # shuffled, as in training
    rates = {}
    for workers in (0, 1):
        loader = DataLoader(windows, batch_size=params.batch_size, sampler=picks, num_workers=workers)
        start = time.perf_counter()
        count = sum(len(b["action"]) for b in loader)
        rates[workers] = count / (time.perf_counter() - start)
    size = tuple(windows[0]["obs"]["image"].shape[-2:])
    about = (
        f"{task}: {len(windows.episodes)} demos, {len(anchors)} windows "
        f"(anchor_every {params.anchor_every}), "
        f"{len(picks)} read, images {size[0]}x{size[1]} px, episodes loaded in {loaded:.1f} s"
    )
    return rates, about
