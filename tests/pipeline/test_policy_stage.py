"""The policy stage end to end on a tiny dataset and a tiny model: outputs, the stage-1 weights it
stands on, a policy driven in the closed-loop env from its file alone, clear errors on bad input."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
import torch
import yaml
from _dataset_fixtures import oracle_sync
from _metrics_checks import assert_headline
from _params_fixtures import TINY_POLICY, TINY_PRETRAIN
from click.testing import CliRunner
from safetensors.torch import load_file
from torch.utils.data import default_collate

import touchwild.sim as sim
from touchwild.formats.dataset import open_dataset
from touchwild.models.checkpoint import save_weights
from touchwild.models.config import EncoderConfig
from touchwild.models.encoder import VisuoTactileEncoder
from touchwild.models.policy import Policy, PolicyConfig
from touchwild.models.policy.features import FeatureWindows, HeldWindows
from touchwild.models.policy.train import initial_policy
from touchwild.models.reader import EpisodeWindowDataset, WindowSpec
from touchwild.pipeline.cli import main
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.stages.dataset import run_dataset

TASK = "test_tube_collection"


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory, make_sessions):
    root = tmp_path_factory.mktemp("policy")
    raw, qr, align, out = (root / n for n in ("raw", "qr", "align", "out"))
    for n, session in enumerate(make_sessions(n_sessions=3, demos=1, duration_s=4.0, seed=21, task=TASK)):
        target = shutil.copytree(session, raw / f"sim-policy-{n:02d}")
        meta = yaml.safe_load((target / "session.yaml").read_text())
        (target / "session.yaml").write_text(yaml.safe_dump({**meta, "session_id": target.name}))
    oracle_sync(raw, qr, align)
    return run_dataset(
        raw, qr, align, out, DatasetParams(image_size_px=32, row_group_rows=32, workers=2)
    ).dataset_dir


CNN_VISION = {"kind": "cnn", "model_name": None, "pretrained": None, "image_size_px": 32,
              "cnn": {"channels": [16, 32], "width": 32, "keypoints": 8}}  # fmt: skip


def _encoder_config(fusion: str = "cls", vision: dict | None = None) -> EncoderConfig:
    encoder = TINY_PRETRAIN["model"]["encoder"]
    return EncoderConfig.model_validate({**encoder, "fusion": fusion, "vision": vision or encoder["vision"]})


@pytest.fixture(scope="module")
def stage1(tmp_path_factory):
    """Folders like out/pretrain/<variant>: an EMA encoder file of each fusion, and one of the cnn tower."""
    root = tmp_path_factory.mktemp("stage1")
    for name, fusion, vision in (
        ("cls", "cls", None),
        ("tokens", "tokens", None),
        ("cnn", "cls", CNN_VISION),
    ):
        torch.manual_seed(3)
        (root / name).mkdir()
        save_weights(
            root / name / "encoder_ema.safetensors", VisuoTactileEncoder(_encoder_config(fusion, vision))
        )
    return root


def _params(tmp_path, runs: dict, **changes) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(
        yaml.safe_dump(
            {"policy": {**TINY_POLICY, "split": {"val_fraction": 0.34, "seed": 42}, **changes, "runs": runs}}
        )
    )
    return str(path)


def _policy(dataset_dir, stage1_dir, tmp_path, run: str, params: str):
    outputs = {"--metrics": tmp_path / "metrics.json", "--plots": tmp_path / "loss.csv"}
    args = ["stage", "policy", "--dataset", str(dataset_dir), "--stage1", str(stage1_dir)]
    args += ["--out", str(tmp_path / "out" / run), "--variant", run, "--params", params]
    args += [str(part) for option in outputs.items() for part in option]
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_a_pretrained_policy_trains_on_its_task_and_drives_the_env_from_its_file(
    dataset_dir, stage1, tmp_path, monkeypatch
):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    run = {"task": TASK, "encoder": "with_pretraining", "pretrain": "cls"}
    result = _policy(dataset_dir, stage1 / "cls", tmp_path, "tube", _params(tmp_path, {"tube": run}))
    assert result.exit_code == 0, result.output
    loaded = len(load_file(str(stage1 / "cls" / "encoder_ema.safetensors")))
    assert f"{loaded} tensors loaded, 0 missing" in result.output
    out = tmp_path / "out" / "tube"
    for name in ("policy_ema.safetensors", "policy.safetensors", "data.json", "run.json"):
        assert (out / name).is_file(), name
    data = json.loads((out / "data.json").read_text())
    assert len(data["train"]) == 2 and len(data["val"]) == 1 and not set(data["train"]) & set(data["val"])
    metrics = assert_headline(tmp_path / "metrics.json", "policy")
    assert metrics["steps"] > 0 and metrics["train_demos"] == 2
    rows = list(csv.DictReader((tmp_path / "loss.csv").open()))
    assert len(rows) == metrics["steps"] and all(float(r["loss"]) > 0 for r in rows)

    policy = Policy.load(out / "policy_ema.safetensors")  # the file alone, driven through the documented API
    env = sim.make(TASK, seed=1234, image_size_px=32, action_reference="observed")
    env.reset()
    for _ in range(3):
        chunk = policy.act(env.policy_observation())
        assert chunk.shape == (8, 10) and np.isfinite(chunk).all()
        _, info = env.step_chunk(chunk, steps=4)
    assert env.k == 12 and set(info["stages"]) == {"Grasp", "Reorient", "Insert", "Whole Task"}
    env.close()


def test_every_encoder_row_trains(dataset_dir, stage1, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    runs = {
        enc: {"task": TASK, "encoder": enc, "pretrain": "cls"}
        for enc in ("vision_only", "without_cross_attention", "without_pretraining")
    }
    runs["vision_only"]["model"] = {"action_norm": "per_step"}  # a run's own keys over policy.model
    augment = {"crop_fraction": 0.9, "color_jitter": True}  # every row alike, through the stage's params
    model = {**TINY_POLICY["model"], "augment": augment}
    params = _params(tmp_path, runs, model=model, train={**TINY_POLICY["train"], "epochs": 1})
    for name in runs:
        result = _policy(dataset_dir, stage1 / "cls", tmp_path, name, params)
        assert result.exit_code == 0, result.output
        assert "tensors loaded" not in result.output  # nothing from stage 1 but the architecture
        policy = Policy.load(tmp_path / "out" / name / "policy_ema.safetensors")
        assert policy.config.augment.model_dump() == augment
        per_step = name == "vision_only"
        assert policy.config.action_norm == ("per_step" if per_step else "per_dim")
        assert policy.action_norm.scale.shape == ((policy.config.action_horizon, 10) if per_step else (10,))


def test_feature_windows_hold_the_encoder_s_features_of_each_frame_once(dataset_dir, stage1):
    handle = open_dataset(dataset_dir)
    windows = EpisodeWindowDataset(handle, handle.keys, WindowSpec(2, 8, 10.0))
    items = range(0, len(windows), 5)
    config = PolicyConfig(encoder="with_pretraining", vision_tactile=_encoder_config(), tactile_dim=16)
    policy, _ = initial_policy(config, 42, windows.low_dim(), stage1 / "cls" / "encoder_ema.safetensors")
    encoded = []  # frames per encoder call
    policy.obs_encoder.register_forward_hook(lambda module, args, out: encoded.append(len(args[0])))
    cached = FeatureWindows(windows, items, policy.obs_encoder, batch_size=16)
    frames = {(e, int(r)) for e, rows in map(windows.obs_frames, items) for r in rows}
    assert sum(encoded) == len(cached.features) == len(frames) < 2 * len(items)  # each frame once
    assert len(cached) == len(items) and policy.obs_encoder.training  # its mode given back
    policy.eval()
    for index in (0, len(items) // 2, len(items) - 1):
        window, item = windows[items[index]], cached[index]
        assert set(item["obs"]) == {"features", "pose", "gripper_width"}
        with torch.no_grad():
            expected = policy.obs_encoder(window["obs"]["image"], window["obs"]["tactile"])  # (To, 2d)
        torch.testing.assert_close(item["obs"]["features"], expected, atol=1e-5, rtol=1e-5)
        for key in ("action", "action_is_pad", "obs_is_pad"):
            assert torch.equal(item[key], window[key]), key
    through_images = default_collate([windows[i] for i in items[:4]])
    through_features = default_collate([cached[i] for i in range(4)])
    losses = [
        policy.loss(batch["obs"], batch["action"], torch.Generator().manual_seed(1)).item()
        for batch in (through_images, through_features)
    ]
    assert losses[0] == pytest.approx(losses[1], rel=1e-5)
    bad = {**through_features["obs"], "features": through_features["obs"]["features"][..., :5]}
    with pytest.raises(ValueError, match="features have 5 values a step; this policy's with_pretraining"):
        policy.condition(bad)


def test_held_windows_are_the_reader_s_windows_built_once(dataset_dir):
    handle = open_dataset(dataset_dir)
    rows = {key: len(handle.episode(key, ["frame_index"])) for key in handle.keys}
    state = {key: np.random.default_rng(n).normal(size=(length, 3)).astype(np.float32)
             for n, (key, length) in enumerate(rows.items())}  # fmt: skip
    spec = WindowSpec(2, 8, 10.0)
    windows = EpisodeWindowDataset(handle, handle.keys, spec, with_images=False, state=state)
    items = range(1, len(windows), 7)
    held = HeldWindows(windows, items)
    assert len(held) == len(items)
    for index, item in enumerate(items):
        window, kept = windows[item], held[index]
        assert set(kept["obs"]) == {"pose", "gripper_width", "state"}  # nothing the oracle does not read
        for key in ("pose", "gripper_width", "state"):
            assert torch.equal(kept["obs"][key], window["obs"][key]), key
        for key in ("action", "action_is_pad", "obs_is_pad", "pose_valid"):
            assert torch.equal(kept[key], window[key]), key
    assert held[3] is held[3]  # held, not rebuilt


@pytest.mark.parametrize("variant", ["cls", "cnn"])
def test_a_frozen_encoder_keeps_its_stage1_weights(dataset_dir, stage1, tmp_path, monkeypatch, variant):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    run = {"task": TASK, "encoder": "with_pretraining", "pretrain": variant}
    train = {**TINY_POLICY["train"], "epochs": 2, "freeze_encoder": True}
    result = _policy(
        dataset_dir, stage1 / variant, tmp_path, "frozen", _params(tmp_path, {"frozen": run}, train=train)
    )
    assert result.exit_code == 0, result.output
    start = load_file(str(stage1 / variant / "encoder_ema.safetensors"))
    assert f"{len(start)} tensors loaded, 0 missing" in result.output
    for name in ("policy.safetensors", "policy_ema.safetensors"):
        weights = load_file(str(tmp_path / "out" / "frozen" / name))
        changed = [k for k, v in start.items() if not torch.equal(weights[f"obs_encoder.encoder.{k}"], v)]
        assert not changed, (name, changed[:3])
    fresh, _ = initial_policy(
        Policy.load(tmp_path / "out" / "frozen" / "policy.safetensors").config,
        42,
        (np.zeros((1, 8, 10), np.float32), np.zeros((1, 2, 10), np.float32)),
    )
    trained = load_file(str(tmp_path / "out" / "frozen" / "policy.safetensors"))
    assert not torch.equal(trained["unet.head.1.weight"], fresh.state_dict()["unet.head.1.weight"])


BAD_INPUT = {
    "task not in the dataset": (
        {"task": "pencil_insertion", "encoder": "with_pretraining"},
        {},
        "no demo of task 'pencil_insertion' (its tasks: test_tube_collection)",
    ),
    "no session matching policy.sessions": (
        {"task": TASK, "encoder": "with_pretraining"},
        {"sessions": ["simdown-*"]},
        "no demo of task 'test_tube_collection' in sessions simdown-*",
    ),
    "more demos than the split has": (
        {"task": TASK, "encoder": "with_pretraining", "demos": 5},
        {},
        "demos: 5 asked, task 'test_tube_collection' has 2 training demos",
    ),
    "episodes shorter than the horizons": (
        {"task": TASK, "encoder": "with_pretraining"},
        {"model": {**TINY_POLICY["model"], "action_horizon": 64}},
        "none of the 2 training demos is usable",
    ),
    "a stage-1 file of the other fusion": (
        {"task": TASK, "encoder": "with_pretraining", "pretrain": "tokens"},
        {},
        "'with_pretraining' needs vision_tactile.fusion 'cls', got 'tokens'",
    ),
}


@pytest.mark.parametrize("case", BAD_INPUT)
def test_bad_input_is_a_clear_error(dataset_dir, stage1, tmp_path, monkeypatch, case):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    run, changes, message = BAD_INPUT[case]
    folder = stage1 / run.get("pretrain", "cls")
    result = _policy(dataset_dir, folder, tmp_path, "bad", _params(tmp_path, {"bad": run}, **changes))
    assert result.exit_code == 1 and message in result.output, result.output


def test_a_missing_stage1_file_names_the_stage_to_run(dataset_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    params = _params(tmp_path, {"x": {"task": TASK, "encoder": "with_pretraining"}})
    result = _policy(dataset_dir, tmp_path / "nowhere", tmp_path, "x", params)
    assert result.exit_code == 1 and "run `dvc repro pretrain@full`" in result.output, result.output


def test_a_task_with_one_demo_cannot_be_split(dataset_dir):
    from touchwild.formats.dataset import open_dataset
    from touchwild.pipeline.policy.params import PolicyParams
    from touchwild.pipeline.policy.recipe import RunError, run_demos

    handle = open_dataset(dataset_dir)
    one = handle.keys[:1]
    params = PolicyParams.model_validate({"runs": {"x": {"task": TASK, "encoder": "vision_only"}}})

    class OneDemo:  # the dataset seen through a selection of one demo
        root, episodes = handle.root, handle.episodes

        def select(self, tasks):
            return one

    with pytest.raises(RunError, match=r"has 1 demo\(s\); the split needs at least 2"):
        run_demos(OneDemo(), params, "x", params.runs["x"])
