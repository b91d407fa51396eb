"""`touchwild export lerobot`: a small dataset exported and loaded back with lerobot's own
LeRobotDataset, offline: frame counts, episode boundaries, exact tactile, state and relative actions
in closed form, tasks as text, frames on the 1/fps grid; lost poses filled, pose-less demos named."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.compute as pc
import pytest
import yaml
from _dataset_fixtures import HANDMADE_FRAMES, write_handmade_session
from _release_fixtures import release_content, write_release_buffer
from click.testing import CliRunner

from touchwild.formats.dataset import open_dataset
from touchwild.formats.preprocess import decode_jpeg
from touchwild.pipeline.cli import main
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.stages.dataset import run_dataset

LENGTHS = [8, 5, 11]
RATE_HZ = 10.0
TASK = "test_tube_collection"


@pytest.fixture(autouse=True)
def offline(monkeypatch, tmp_path):
    """No hub: every lerobot read and write stays on this machine."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf_home"))


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """A dataset imported from a release-layout buffer: every value known in closed form."""
    root = tmp_path_factory.mktemp("export")
    content = release_content(LENGTHS, size_px=64)
    path = write_release_buffer(root / "tubes.zarr.zip", content)
    params = root / "params.yaml"
    params.write_text(yaml.safe_dump({"dataset": {"image_size_px": 64}}))
    args = ["import", "release", "--zarr", str(path), "--out", str(root / "out"), "--params", str(params)]
    result = CliRunner().invoke(main, [*args, "--rate-hz", str(RATE_HZ), "--task", TASK])
    assert result.exit_code == 0, result.output
    return content, root / "out" / "dataset"


def _export(dataset, out, *extra):
    args = ["export", "lerobot", "--dataset", str(dataset), "--out", str(out), *extra]
    return CliRunner().invoke(main, args, catch_exceptions=False)


def _load(out, repo_id="local/touchwild"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=out)


def test_an_export_loads_back_in_lerobot_with_its_frames_tactile_and_actions(imported, tmp_path):
    content, dataset = imported
    result = _export(dataset, tmp_path / "lr", "--repo-id", "lab/tubes")
    assert result.exit_code == 0, result.output
    assert f"3 episodes, {sum(LENGTHS)} frames at 10 fps" in result.output
    info = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["features"]["observation.images.camera0"]["dtype"] == "video"
    assert info["features"]["observation.tactile"]["shape"] == [24, 32]

    back = _load(tmp_path / "lr", "lab/tubes")
    assert len(back) == sum(LENGTHS) and back.num_episodes == 3
    ends = np.cumsum(LENGTHS)
    assert back.meta.episodes["dataset_from_index"] == [0, *ends[:-1]]
    assert back.meta.episodes["dataset_to_index"] == list(ends)
    assert list(back.meta.tasks.index) == [TASK]
    frames = back.hf_dataset.with_format("numpy")
    tactile = np.stack(frames["observation.tactile"])  # (N, 24, 32)
    source = open_dataset(dataset)
    expected = np.concatenate(
        [pc.list_flatten(source.episode(k)["tactile"]).to_numpy().reshape(-1, 24, 32) for k in source.keys]
    )
    np.testing.assert_array_equal(tactile, expected)  # exactly: float32 in, float32 out
    np.testing.assert_array_equal(tactile[:, :12], content.tactile[:, :, :32])  # and the release's left pad
    episode_index = np.asarray(frames["episode_index"])
    timestamps = np.asarray(frames["timestamp"])
    for e, length in enumerate(LENGTHS):
        np.testing.assert_allclose(timestamps[episode_index == e], np.arange(length) / 10, atol=1e-6)

    state = np.stack(frames["observation.state"])  # (N, 8): pose + width
    np.testing.assert_array_equal(state[:, :3], content.pos)
    np.testing.assert_array_equal(state[:, 7], content.width[:, 0])
    action = np.stack(frames["action"])  # (N, 10): the next frame in this frame's pose
    step, turn = 0.1, content.rot[:, 2].astype(np.float64)  # the buffer turns 0.1 rad about z per row
    inside = np.concatenate([np.arange(s, s + n - 1) for s, n in zip([0, *ends[:-1]], LENGTHS)])
    forward = np.stack([0.01 * np.cos(turn), -0.01 * np.sin(turn)], axis=1)  # R_z(-turn) @ (0.01, 0)
    np.testing.assert_allclose(action[inside, :2], forward[inside], atol=1e-6)
    rot6d = [np.cos(step), np.sin(step), 0, -np.sin(step), np.cos(step), 0]
    np.testing.assert_allclose(action[inside, 3:9], np.tile(rot6d, (len(inside), 1)), atol=1e-6)
    np.testing.assert_allclose(action[inside, 9], content.width[inside + 1, 0], atol=1e-7)
    last = ends - 1  # each episode's last frame stays where it is
    np.testing.assert_allclose(action[last, :9], np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0], (3, 1)), atol=1e-6)

    item = back[LENGTHS[0] + 2]  # a frame of the second episode, its video decoded by lerobot
    assert item["episode_index"] == 1 and item["task"] == TASK
    image = item["observation.images.camera0"].numpy().transpose(1, 2, 0) * 255  # (64, 64, 3)
    jpeg = decode_jpeg(source.episode(source.keys[1])["image_jpeg"][2].as_py())
    assert image.shape == jpeg.shape and np.abs(image - jpeg).mean() < 6.0


def test_lost_poses_are_filled_and_a_demo_without_poses_is_named(tmp_path):
    raw, qr, align, out = (tmp_path / n for n in ("raw", "qr", "align", "out"))
    write_handmade_session(raw, qr, align, "hand-00")  # frame 5: SLAM lost
    write_handmade_session(raw, qr, align, "hand-01", trajectory=False)
    dataset = run_dataset(raw, qr, align, out, DatasetParams(image_size_px=32, workers=1)).dataset_dir
    result = _export(dataset, tmp_path / "lr", "--vcodec", "h264")
    assert result.exit_code == 0, result.output
    assert f"1 episodes, {HANDMADE_FRAMES} frames at 30 fps" in result.output
    assert "left out hand-01/demo_00: no pose in any sample" in result.output
    assert "1 lost poses filled from the nearest earlier valid one" in result.output
    state = np.stack(_load(tmp_path / "lr").hf_dataset.with_format("numpy")["observation.state"])
    np.testing.assert_array_equal(state[:, 0], [0, 1, 2, 3, 4, 4, 6, 7, 8, 9])  # x = frame; 5 takes 4's


def test_an_export_replaces_the_folder_whole_and_bad_input_is_clear(imported, tmp_path):
    _, dataset = imported
    (tmp_path / "lr").mkdir()
    (tmp_path / "lr" / "old.txt").write_text("old")
    assert _export(dataset, tmp_path / "lr", "--vcodec", "h264").exit_code == 0
    assert not (tmp_path / "lr" / "old.txt").exists() and (tmp_path / "lr" / "meta" / "info.json").is_file()
    missing = _export(tmp_path / "nowhere", tmp_path / "lr2")
    assert missing.exit_code == 1 and "episodes.parquet: not found" in missing.output
    assert not (tmp_path / "lr2").exists()
