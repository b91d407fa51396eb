"""Configs: the paper's values by default, JSON round trip, "did you mean" on typos."""

from __future__ import annotations

import json

import pytest

from touchwild.models.config import MAEConfig, TrainConfig, preset, to_dict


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
    assert MAEConfig.from_dict(json.loads(json.dumps(to_dict(config)))) == config


def test_typos_say_did_you_mean():
    data = to_dict(preset("smoke"))
    data["encoder"]["embed_dims"] = data["encoder"].pop("embed_dim")
    with pytest.raises(ValueError, match="unknown key 'embed_dims'; did you mean 'embed_dim'"):
        MAEConfig.from_dict(data)
    with pytest.raises(ValueError, match="did you mean 'smoke'"):
        preset("smok")
    with pytest.raises(ValueError, match="did you mean 'clip_lr'"):
        TrainConfig.from_dict({"clip_rl": 1e-5})
