"""`touchwild import release`: a replay buffer of the release's layout and codecs, imported and compared
value by value; the stages after the dataset train on it unchanged; bad buffers are clear errors."""

from __future__ import annotations

import json
import zipfile

import cv2
import numpy as np
import pyarrow.compute as pc
import pytest
import yaml
from _params_fixtures import TINY_POLICY, TINY_PRETRAIN
from _release_fixtures import release_content, write_release_buffer
from click.testing import CliRunner

from touchwild.formats.dataset import open_dataset
from touchwild.formats.preprocess import decode_jpeg
from touchwild.models.policy import Policy
from touchwild.pipeline.cli import main
from touchwild.pipeline.interop.release_import import RELEASE_FLAGS

LENGTHS = [12, 9, 15]
RATE_HZ = 10.0
TASK = "test_tube_collection"


def _import(zarr_path, out, *extra, size_px: int = 224):
    params = out.parent / f"{out.name}_params.yaml"
    params.write_text(yaml.safe_dump({"dataset": {"image_size_px": size_px, "row_group_rows": 8}}))
    args = ["import", "release", "--zarr", str(zarr_path), "--out", str(out), "--params", str(params)]
    return CliRunner().invoke(main, [*args, "--rate-hz", str(RATE_HZ), *extra], catch_exceptions=False)


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    root = tmp_path_factory.mktemp("release")
    content = release_content(LENGTHS)
    return content, write_release_buffer(root / "tube_release.zarr.zip", content)


def _column(table, name, shape):
    return pc.list_flatten(table[name]).to_numpy().reshape(len(table), *shape)


def test_a_zipped_release_buffer_imports_value_by_value(release, tmp_path):
    content, path = release
    result = _import(path, tmp_path / "out", "--task", TASK)
    assert result.exit_code == 0, result.output
    assert "3 episodes -> 3 imported, 36 samples, 0 quarantined" in result.output
    assert "not imported: data/robot0_demo_start_pose" in result.output
    data = open_dataset(tmp_path / "out")
    assert data.keys == [f"tube_release/episode_{i:04d}" for i in range(3)]
    assert data.episodes["samples"].to_pylist() == LENGTHS
    assert set(data.episodes["task"].to_pylist()) == {TASK}
    starts = np.concatenate([[0], content.episode_ends[:-1]])
    for key, start, length in zip(data.keys, starts, LENGTHS):
        rows = slice(start, start + length)
        table = data.episode(key)
        assert table["frame_index"].to_pylist() == list(range(length))
        tactile = _column(table, "tactile", (24, 32))  # (L, 24, 32)
        np.testing.assert_array_equal(tactile[:, :12], content.tactile[rows, :, :32])  # left: rows 0-11
        np.testing.assert_array_equal(tactile[:, 12:], content.tactile[rows, :, 32:])
        pose = _column(table, "pose", (7,))  # (L, 7)
        np.testing.assert_array_equal(pose[:, :3], content.pos[rows])
        half = content.rot[rows, 2].astype(np.float64) / 2  # a turn about z: q = (0, 0, sin, cos)
        expected_quat = np.stack([0 * half, 0 * half, np.sin(half), np.cos(half)], axis=1)
        expected_quat *= np.sign(expected_quat[:, 3:])  # w >= 0: past pi, the same turn the other way
        np.testing.assert_allclose(pose[:, 3:], expected_quat, atol=1e-7)
        np.testing.assert_array_equal(table["gripper_width"].to_numpy(), content.width[rows, 0])
        times = table["image_time_ns"].to_numpy()
        np.testing.assert_array_equal(times, np.round(np.arange(start, start + length) * 1e9 / RATE_HZ))
        np.testing.assert_array_equal(table["tactile_time_ns"].to_numpy(), times)
        for i in (0, length - 1):  # JPEG-XL level 99 then JPEG q90 of smooth images: a few levels off
            image = decode_jpeg(table["image_jpeg"][i].as_py())
            assert image.shape == (224, 224, 3)
            assert np.abs(image.astype(int) - content.rgb[start + i]).mean() < 2.0
    episode = data.episodes.to_pylist()[0]
    assert set(RELEASE_FLAGS) <= set(episode["flags"]) and episode["qr_codes"] == 0
    assert episode["qr_uncertainty_ms"] is None and episode["duration_s"] == pytest.approx(1.1)
    card = (data.root / "README.md").read_text()
    assert "absolute force" in card and "per-frame normalised" in card and "QR clock fit" in card
    assert f"{RATE_HZ:g} Hz (stated, not measured)" in card and "demos: 3 = 3 in the dataset" in card
    assert len(data.input_fingerprint) == 64


def test_a_folder_buffer_with_the_releases_own_codec_config_gives_the_same_dataset(release, tmp_path):
    """The release's .zarray names its JPEG-XL settings with the keys of its own codec class."""
    content, zipped = release
    folder = tmp_path / "tube_release.zarr"
    zipfile.ZipFile(zipped).extractall(folder)
    meta_path = folder / "data" / "camera0_rgb" / ".zarray"
    meta = json.loads(meta_path.read_text())
    umi_keys = ["level", "effort", "distance", "lossless", "decodingspeed", "photometric", "planar"]
    umi_keys += ["usecontainer", "index", "keeporientation", "numthreads"]
    meta["compressor"] = {"id": "imagecodecs_jpegxl", **{k: meta["compressor"].get(k) for k in umi_keys}}
    meta_path.write_text(json.dumps(meta))
    for source, out in ((zipped, tmp_path / "a"), (folder, tmp_path / "b")):
        assert _import(source, out, "--task", TASK, size_px=32).exit_code == 0
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    assert a.keys == b.keys and a.input_fingerprint != b.input_fingerprint  # other bytes, same content
    for key in a.keys:
        assert a.episode(key).equals(b.episode(key))
    image = decode_jpeg(a.episode(a.keys[0])["image_jpeg"][0].as_py())  # resized as the params say
    expected = cv2.resize(content.rgb[0], (32, 32), interpolation=cv2.INTER_AREA)
    assert image.shape == (32, 32, 3) and np.abs(image.astype(int) - expected).mean() < 3.0


def test_an_episode_with_unusable_tactile_is_quarantined_and_the_rest_go_on(tmp_path):
    content = release_content([6, 6, 6])
    content.tactile[8, 3, 40] = np.nan  # the second episode
    path = write_release_buffer(tmp_path / "nan.zarr.zip", content)
    result = _import(path, tmp_path / "out", size_px=32)
    assert result.exit_code == 3, result.output
    data = open_dataset(tmp_path / "out")
    assert data.keys == ["nan/episode_0000", "nan/episode_0002"]
    (entry,) = data.quarantine.to_pylist()
    assert entry["demo_id"] == "episode_0001" and entry["stage"] == "release_import"
    assert "data/camera0_tactile row 8: values outside [0, 1] or not finite" in entry["reason"]
    assert "demos: 3 = 2 in the dataset + 1 quarantined" in (data.root / "README.md").read_text()


def test_an_existing_dataset_is_replaced_whole(release, tmp_path):
    _, path = release
    assert _import(path, tmp_path / "out", size_px=32).exit_code == 0
    short = write_release_buffer(tmp_path / "short.zarr.zip", release_content([5]))
    assert _import(short, tmp_path / "out", size_px=32).exit_code == 0
    data = open_dataset(tmp_path / "out")
    assert data.keys == ["short/episode_0000"]
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["dataset"]  # no work folder left behind


def _set_compressor_id(folder, name, codec_id):
    meta_path = folder / name / ".zarray"
    meta = json.loads(meta_path.read_text())
    meta["compressor"]["id"] = codec_id
    meta_path.write_text(json.dumps(meta))


BAD = {
    "a missing array": (
        lambda c: {"skip": ("data/robot0_eef_pos", "data/robot0_gripper_width")},
        "data/robot0_eef_pos is missing; data/robot0_gripper_width is missing",
    ),
    "a length mismatch": (
        lambda c: setattr(c, "pos", c.pos[:-1]),
        "data/robot0_eef_pos has 9 rows, data/camera0_rgb has 10: expected one row per frame",
    ),
    "pads of the wrong shape": (
        lambda c: setattr(c, "tactile", c.tactile[:, :, :60]),
        "data/camera0_tactile is (10, 12, 60) float32, expected float (N, 12, 64): the two 12x32 pads",
    ),
    "episode_ends not increasing": (
        lambda c: setattr(c, "episode_ends", np.array([4, 4, 10])),
        "meta/episode_ends is not strictly increasing from above 0 (entry 1 is 4, after 4)",
    ),
    "episode_ends past N": (
        lambda c: setattr(c, "episode_ends", np.array([4, 12])),
        "meta/episode_ends ends at row 12, the arrays have 10 rows: expected the last episode to end at 10 "
        "(past the end)",
    ),
    "frames in no episode": (
        lambda c: setattr(c, "episode_ends", np.array([4, 8])),
        "(rows in no episode)",
    ),
    "an unknown codec": (
        lambda c: {"codec": "imagecodecs_jpegzz"},
        "data/camera0_rgb uses an unknown codec (codec not available: ''imagecodecs_jpegzz'')",
    ),
}


@pytest.mark.parametrize("case", BAD)
def test_a_bad_buffer_is_a_clear_error_naming_the_array(tmp_path, case):
    change, message = BAD[case]
    content = release_content([4, 6], size_px=16)
    how = change(content) or {}
    folder = write_release_buffer(tmp_path / "bad.zarr", content, skip=how.get("skip", ()))
    if "codec" in how:
        _set_compressor_id(folder, "data/camera0_rgb", how["codec"])
    result = _import(folder, tmp_path / "out", size_px=32)
    assert result.exit_code == 1, result.output
    assert f"{folder}: " in result.output and message in result.output, result.output
    assert not (tmp_path / "out" / "dataset").exists()


def test_not_a_buffer_says_what_to_give(tmp_path):
    (tmp_path / "x.txt").write_text("no")
    result = _import(tmp_path / "x.txt", tmp_path / "out")
    assert result.exit_code == 1 and "give a `*.zarr` folder or a `*.zarr.zip` file" in result.output


def test_pretraining_and_a_pretrained_policy_train_on_an_imported_dataset(tmp_path, monkeypatch):
    """One short run of each stage after the dataset, on an import, unchanged: stage 1, then stage 2
    standing on its EMA encoder."""
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    path = write_release_buffer(tmp_path / "tube.zarr.zip", release_content([20, 18, 22, 20], size_px=64))
    assert _import(path, tmp_path / "out", "--task", TASK, size_px=32).exit_code == 0
    dataset = tmp_path / "out" / "dataset"
    pretrain = {
        **TINY_PRETRAIN,
        "split": {"val_fraction": 0.0, "test_fraction": 0.25, "seed": 42},
        "variants": {"full": {}},
    }
    run = {"task": TASK, "encoder": "with_pretraining", "pretrain": "full"}
    policy = {**TINY_POLICY, "split": {"val_fraction": 0.25, "seed": 42}, "runs": {"tube": run}}
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"pretrain": pretrain, "policy": policy}))
    stage1 = tmp_path / "pretrain" / "full"
    result = CliRunner().invoke(
        main,
        ["stage", "pretrain", "--dataset", str(dataset), "--out", str(stage1), "--variant", "full"]
        + ["--figures", str(tmp_path / "figures"), "--params", str(params)],
        catch_exceptions=False,
    )
    assert result.exit_code == 0 and "pretrain@full: test MSE" in result.output, result.output
    result = CliRunner().invoke(
        main,
        ["stage", "policy", "--dataset", str(dataset), "--stage1", str(stage1), "--out", str(tmp_path / "p")]
        + ["--variant", "tube", "--params", str(params), "--metrics", str(tmp_path / "policy.json")],
        catch_exceptions=False,
    )
    assert result.exit_code == 0 and "tensors loaded, 0 missing" in result.output, result.output
    assert json.loads((tmp_path / "policy.json").read_text())["steps"] > 0
    Policy.load(tmp_path / "p" / "policy_ema.safetensors")  # the file alone makes a policy
