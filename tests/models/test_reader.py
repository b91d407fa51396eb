"""The training readers: schema-checked open, shuffled stage-1 pairs, stage-2 episode windows."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from _dataset_fixtures import HANDMADE_FRAMES, oracle_sync, write_handmade_session

from touchwild.formats.dataset import open_dataset
from touchwild.formats.observation import observation_spec
from touchwild.formats.pads import TACTILE_SHAPE
from touchwild.formats.schema import SchemaError
from touchwild.models.reader import EpisodeWindowDataset, PairDataset, WindowSpec, window_rows
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.stages.dataset import run_dataset


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory, make_sessions):
    root = tmp_path_factory.mktemp("reader")
    raw, qr, align, out = (root / n for n in ("raw", "qr", "align", "out"))
    import shutil

    for session in make_sessions(n_sessions=2, demos=1, duration_s=2.0, seed=5):
        shutil.copytree(session, raw / session.name)
    oracle_sync(raw, qr, align)
    write_handmade_session(raw, qr, align)
    return run_dataset(raw, qr, align, out, DatasetParams(row_group_rows=32, workers=2)).dataset_dir


def _keys_of(batch_tactile: torch.Tensor) -> list[bytes]:
    return [t.numpy().tobytes() for t in batch_tactile]


def test_pairs_cover_every_row_once_in_a_new_order_each_epoch(dataset_dir):
    handle = open_dataset(dataset_dir)
    pairs = PairDataset(handle)
    total = sum(handle.episodes["samples"].to_pylist())
    assert len(pairs) == total
    first = list(pairs)
    assert first[0]["image"].shape == (3, 224, 224) and first[0]["image"].dtype == torch.float32
    assert first[0]["tactile"].shape == (1, *TACTILE_SHAPE)
    assert 0.0 <= float(first[0]["image"].min()) <= float(first[0]["image"].max()) <= 1.0
    pairs.set_epoch(1)
    second = list(pairs)
    assert len(first) == len(second) == total
    image_sums = lambda items: [float(i["image"].sum()) for i in items]  # noqa: E731
    assert sorted(image_sums(first)) == pytest.approx(sorted(image_sums(second)))
    assert image_sums(first) != image_sums(second)


def test_ranks_split_row_groups_and_workers_decode(dataset_dir):
    handle = open_dataset(dataset_dir)
    ranks = [PairDataset(handle, rank=r, world_size=2) for r in (0, 1)]
    assert len(ranks[0]) + len(ranks[1]) == len(PairDataset(handle))
    seen = [[float(i["image"].sum()) for i in r] for r in ranks]
    everything = sorted(float(i["image"].sum()) for i in PairDataset(handle))
    assert sorted(seen[0] + seen[1]) == pytest.approx(everything)
    loader = torch.utils.data.DataLoader(PairDataset(handle), batch_size=16, num_workers=2)
    batches = list(loader)
    assert sum(len(b["image"]) for b in batches) == len(everything)
    assert batches[0]["tactile"].shape[1:] == (1, *TACTILE_SHAPE)


def test_window_rows_pad_by_repeating_the_episode_ends():
    spec = WindowSpec(obs_horizon=2, action_horizon=3)
    obs, obs_pad, act, act_pad = window_rows(5, 0, spec)
    assert obs.tolist() == [0, 0] and obs_pad.tolist() == [True, False]
    assert act.tolist() == [0, 1, 2] and not act_pad.any()
    obs, obs_pad, act, act_pad = window_rows(5, 4, spec)
    assert obs.tolist() == [3, 4] and not obs_pad.any()
    assert act.tolist() == [4, 4, 4] and act_pad.tolist() == [False, True, True]


def test_episode_windows_hold_the_rows_of_one_episode(dataset_dir):
    handle = open_dataset(dataset_dir)
    key = "hand-00/demo_00"
    windows = EpisodeWindowDataset(handle, [key], WindowSpec(obs_horizon=2, action_horizon=4))
    assert len(windows) == HANDMADE_FRAMES and windows.skipped == []
    item = windows[6]
    for key, entry in observation_spec().items():  # the policy's observation, as the env gives it
        assert tuple(item["obs"][key].shape) == (2, *entry.shape), key
        assert item["obs"][key].dtype == torch.float32, key
    # frame 5 was lost: filled from frame 4; poses are in the anchor's (frame 6's) frame, no rotation
    identity = [1, 0, 0, 0, 1, 0]  # rotation 6D
    np.testing.assert_allclose(item["obs"]["pose"].numpy(), [[-2, 0, 0, *identity], [0, 0, 0, *identity]])
    np.testing.assert_allclose(item["obs"]["gripper_width"][:, 0].numpy(), [0.076, 0.074], rtol=1e-6)
    np.testing.assert_allclose(item["obs"]["tactile"][:, 0, 3, 4].numpy(), [0.5, 0.6], atol=1e-6)
    assert item["action"]["pose"][:, 0].tolist() == [6.0, 7.0, 8.0, 9.0] and not item["action_is_pad"].any()
    assert windows[9]["action_is_pad"].tolist() == [False, True, True, True]
    assert windows[6]["pose_valid"].tolist() == [True, True, True, True]
    assert windows[4]["pose_valid"].tolist() == [True, False, True, True]


def test_selection_split_and_schema_errors(dataset_dir, tmp_path):
    handle = open_dataset(dataset_dir)
    assert handle.select(tasks=["hand task"]) == ["hand-00/demo_00"]
    assert "hand-00/demo_00" not in handle.select(exclude_tasks=["hand task"])
    train, val = handle.split(handle.keys, val_fraction=0.34, seed=42)
    assert sorted(train + val) == sorted(handle.keys) and len(val) == 1 and not set(train) & set(val)
    import shutil

    broken = tmp_path / "dataset"
    shutil.copytree(dataset_dir, broken)
    episodes = pq.read_table(broken / "episodes.parquet").drop_columns(["qr_codes"])
    pq.write_table(episodes, broken / "episodes.parquet")
    with pytest.raises(SchemaError, match="episodes.parquet.*qr_codes"):
        open_dataset(broken)
