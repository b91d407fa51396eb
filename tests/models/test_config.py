"""Configs: the paper's values by default, JSON round trip, "did you mean" on typos, one config system."""

from __future__ import annotations

import json

import pytest
import yaml

from touchwild.formats.params import ParamsError, load_section
from touchwild.models.config import MAEConfig, TrainConfig, preset
from touchwild.pipeline.policy.params import PolicyParams
from touchwild.pipeline.stages.pretrain import PretrainParams


def test_defaults_are_the_papers():
    config, train = MAEConfig(), TrainConfig()
    assert config.encoder.vision.model_name == "ViT-B-16" and config.encoder.vision.pretrained == "openai"
    assert (config.encoder.embed_dim, config.encoder.heads, config.encoder.dropout) == (768, 8, 0.2)
    assert config.encoder.num_tactile_patches == 48 and config.decoder_hidden == 768
    assert config.mask_ratio_range == (0.6, 0.8) and config.unmasked_share == 0.05
    assert (train.lr, train.clip_lr, train.weight_decay, train.warmup_ratio) == (1e-4, 3e-5, 2e-3, 0.1)
    assert (train.ema_decay, train.epochs, train.seed) == (0.9995, 5, 42)


@pytest.mark.parametrize("name", ["paper", "cpu", "smoke"])
def test_json_round_trip(name):
    config = preset(name, fusion="tokens")
    assert MAEConfig.model_validate(json.loads(config.model_dump_json())) == config


def test_typos_in_a_params_file_say_did_you_mean(tmp_path):
    data = preset("smoke").model_dump(mode="json")
    data["encoder"]["embed_dims"] = data["encoder"].pop("embed_dim")
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"pretrain": {"model": data, "train": {"clip_rl": 1e-5}}}))
    with pytest.raises(ParamsError) as error:
        load_section(PretrainParams, path, "pretrain")
    problems = " | ".join(error.value.problems)
    assert "pretrain.model.encoder.embed_dims: unknown key; did you mean 'embed_dim'?" in problems
    assert "pretrain.train.clip_rl: unknown key; did you mean 'clip_lr'?" in problems
    with pytest.raises(ValueError, match="did you mean 'smoke'"):
        preset("smok")


def test_a_models_checks_name_the_params_key_they_fail(tmp_path):
    path = tmp_path / "params.yaml"
    model = {"unet": {"down_dims": [30, 64], "groups": 8}, "diffusion": {"inference_steps": 0}}
    path.write_text(
        yaml.safe_dump({"policy": {"model": model, "runs": {"r": {"task": "t", "encoder": "state"}}}})
    )
    with pytest.raises(ParamsError) as error:
        load_section(PolicyParams, path, "policy")
    problems = " | ".join(error.value.problems)
    assert "policy.model.unet" in problems and "must be divisible by groups 8" in problems
    assert "policy.model.diffusion.inference_steps = 0" in problems and ">= 1" in problems


def test_replace_validates_as_a_new_config_does():
    train = TrainConfig()
    assert train.replace(epochs=7).epochs == 7 and train.epochs == 5
    with pytest.raises(ValueError, match="warmup_ratio"):
        train.replace(warmup_ratio=1.5)


def test_a_run_s_own_model_keys_merge_over_the_section_s_and_are_checked(tmp_path):
    model = {"obs_horizon": 2, "unet": {"down_dims": [64, 128], "groups": 8}}
    own = {"action_norm": "per_step", "unet": {"groups": 4}}
    runs = {"base": {"task": "t", "encoder": "state"}}
    runs["mine"] = {**runs["base"], "model": own}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"policy": {"model": model, "runs": runs}}))
    params = load_section(PolicyParams, path, "policy")
    assert params.model_of(params.runs["base"]) == params.model
    mine = params.model_of(params.runs["mine"])
    assert mine.action_norm == "per_step" and mine.unet.groups == 4
    assert mine.unet.down_dims == (64, 128)  # the section's, kept beside the run's own key
    runs["mine"]["model"] = {"obs_horizont": 1}
    path.write_text(yaml.safe_dump({"policy": {"model": model, "runs": runs}}))
    with pytest.raises(ParamsError) as error:
        load_section(PolicyParams, path, "policy")
    assert "runs.mine.model: obs_horizont: Extra inputs are not permitted" in " | ".join(error.value.problems)
