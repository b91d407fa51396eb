"""The diffusion policy's modules: encoders per paper row, FiLM U-Net, normalisers, schedules, files."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _policy_fixtures import SyntheticWindows, tiny_policy
from torch import nn

from touchwild.models.checkpoint import save_weights
from touchwild.models.encoder import VisuoTactileEncoder
from touchwild.models.policy import ENCODERS, Policy, PolicyConfig, UNetConfig
from touchwild.models.policy.config import ENCODER_ROWS, EncoderRow
from touchwild.models.policy.normalizer import RangeNormalizer
from touchwild.models.policy.unet import ConditionalUnet1D


def _batch(n: int = 3) -> dict:
    items = [SyntheticWindows(n, seed=1)[i] for i in range(n)]
    obs = {key: torch.stack([item["obs"][key] for item in items]) for key in items[0]["obs"]}
    return {"obs": obs, "action": torch.stack([item["action"] for item in items])}


@pytest.mark.parametrize("encoder", ENCODERS)
def test_every_encoder_trains_and_samples_chunks_of_the_action_horizon(encoder):
    torch.manual_seed(0)
    policy = Policy(tiny_policy(encoder))
    batch = _batch()
    loss = policy.loss(batch["obs"], batch["action"])
    loss.backward()
    assert torch.isfinite(loss) and any(
        p.grad is not None and p.grad.abs().sum() > 0 for p in policy.unet.parameters()
    )
    cond = policy.condition(batch["obs"])
    assert cond.shape == (3, 2 * (policy.obs_encoder.feature_dim + 10))
    assert policy.predict(batch["obs"]).shape == (3, 8, 10)


class MeanColour(nn.Module):
    """A row from outside the package: each image's mean colour, the pads unread."""

    reads = ("image", "tactile")
    feature_dim = 3

    @classmethod
    def from_config(cls, config: PolicyConfig) -> MeanColour:
        return cls()

    def forward(self, image: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:
        return image.float().mean(dim=(-2, -1))  # (N, 3)

    def pretrained_parameters(self) -> list[nn.Parameter]:
        return []


def test_a_new_row_is_its_class_and_one_registry_entry(monkeypatch):
    monkeypatch.setitem(ENCODER_ROWS, "mean_colour", EncoderRow(f"{__name__}:MeanColour"))
    torch.manual_seed(0)
    policy = Policy(tiny_policy("mean_colour"))
    assert isinstance(policy.obs_encoder, MeanColour) and not policy.config.pretrained
    batch = _batch()
    cond = policy.condition(batch["obs"])
    assert cond.shape == (3, 2 * (3 + 10))
    torch.testing.assert_close(cond.view(3, 2, 13)[:, :, :3], batch["obs"]["image"].mean(dim=(-2, -1)))
    assert policy.predict(batch["obs"]).shape == (3, 8, 10)
    with pytest.raises(ValueError, match="unknown encoder 'mean_color'; did you mean 'mean_colour'"):
        PolicyConfig(encoder="mean_color")


def test_the_feature_widths_are_the_papers_rows():
    widths = {name: Policy(tiny_policy(name)).obs_encoder.feature_dim for name in ENCODERS}
    vit, d, tactile = 64, 64, 32  # the smoke ViT width, embed_dim, tiny_policy's tactile_dim
    assert widths == {
        "vision_only": vit,
        "without_cross_attention": vit + tactile,
        "without_pretraining": 2 * d,
        "with_pretraining": 2 * d,
        "tokens": 2 * d,
    }


@pytest.mark.parametrize(
    ("encoder", "sees_touch"),
    [("vision_only", False), ("without_cross_attention", True), ("without_pretraining", True)],
)
def test_only_the_vision_only_encoder_ignores_the_pads(encoder, sees_touch):
    policy = Policy(tiny_policy(encoder)).eval()
    obs = _batch()["obs"]
    pressed = {**obs, "tactile": obs["tactile"] * 0 + 0.9}
    changed = not torch.allclose(policy.condition(obs), policy.condition(pressed))
    assert changed == sees_touch


def test_the_unet_is_conditioned_on_the_observation_and_the_step():
    torch.manual_seed(0)
    unet = ConditionalUnet1D(10, 12, UNetConfig(down_dims=(16, 32, 64), step_embed_dim=16)).eval()
    x, cond = torch.randn(2, 16, 10), torch.randn(2, 12)
    steps = torch.tensor([3, 3])
    out = unet(x, steps, cond)
    assert out.shape == (2, 16, 10)
    assert not torch.allclose(out, unet(x, steps, cond + 1.0))
    assert not torch.allclose(out, unet(x, steps + 20, cond))


def test_schedules_are_the_papers():
    policy = Policy(tiny_policy())
    assert policy.noise_schedule.config.num_train_timesteps == 50
    assert policy.noise_schedule.config.beta_schedule == "squaredcos_cap_v2"
    assert policy.noise_schedule.config.prediction_type == "epsilon"
    assert len(policy.sampler.timesteps) == 16 and int(policy.sampler.timesteps[0]) < 50


def test_a_policy_acts_with_ddpm_or_ddim_over_any_number_of_steps():
    torch.manual_seed(0)
    policy = Policy(tiny_policy()).eval()
    obs = _batch()["obs"]
    chunk = lambda seed: policy.predict(obs, torch.Generator().manual_seed(seed))  # (3, 8, 10)
    ddim = chunk(1)
    policy.use_sampler("ddpm", 50)
    assert len(policy.sampler.timesteps) == 50
    ddpm = chunk(1)
    assert torch.equal(ddpm, chunk(1)) and not torch.allclose(ddpm, ddim)  # seeded, and another path
    policy.use_sampler("ddim", 16)
    torch.testing.assert_close(chunk(1), ddim)  # back to the policy's own
    with pytest.raises(ValueError, match="1..50"):
        policy.use_sampler("ddim", 51)
    with pytest.raises(ValueError, match="unknown sampler 'euler'"):
        policy.use_sampler("euler", 10)


def test_the_normaliser_maps_the_training_range_to_plus_minus_one():
    values = torch.tensor([[0.0, 5.0, 2.0], [4.0, 5.0, 3.0], [2.0, 5.0, 2.5]])
    norm = RangeNormalizer(3).fit(values)
    out = norm(values)
    np.testing.assert_allclose(out[:, 0], [-1, 1, 0])
    np.testing.assert_allclose(out[:, 1], [0, 0, 0])  # constant: centred, not stretched
    torch.testing.assert_close(norm.inverse(out), values)
    with pytest.raises(ValueError, match="non-finite"):
        RangeNormalizer(3).fit(torch.tensor([[0.0, float("nan"), 1.0]]))


def test_a_constant_action_dimension_is_pinned_and_a_constant_input_only_centred():
    actions = torch.rand(6, 8, 10)  # (N, Ta, 10)
    actions[..., 9] = 0.0  # a width the demos never changed (the pencil's)
    proprio = torch.rand(6, 2, 10)  # (N, To, 10)
    proprio[..., 9] = 0.02
    policy = Policy(tiny_policy("vision_only"))
    policy.fit_normalizers(actions, proprio)
    noise = torch.tensor([[-1.0] * 10, [1.0] * 10])  # (2, 10) the ends of the normalised range
    width = policy.action_norm.inverse(noise)[:, 9]
    assert width.abs().max() <= 5e-5  # metres: within min_range / 2 of the constant, not +-1 m
    assert float(policy.proprio_norm.scale[9]) == 1.0  # an input off the constant is not amplified
    np.testing.assert_allclose(policy.proprio_norm(torch.full((10,), 0.03))[9], 0.01, rtol=1e-5)


def test_a_saved_policy_acts_alone_exactly_as_before(tmp_path):
    torch.manual_seed(0)
    policy = Policy(tiny_policy("without_cross_attention"))
    windows = SyntheticWindows(8)
    policy.fit_normalizers(*(torch.from_numpy(a) for a in windows.low_dim()))
    policy.save(tmp_path / "p.safetensors")
    loaded = Policy.load(tmp_path / "p.safetensors")
    assert not loaded.training
    observation = {key: value.numpy() for key, value in windows[0]["obs"].items()}
    first = policy.act(observation, torch.Generator().manual_seed(4))
    again = loaded.act(observation, torch.Generator().manual_seed(4))
    assert first.shape == (8, 10) and first.dtype == np.float32
    np.testing.assert_array_equal(first, again)
    torch.testing.assert_close(loaded.action_norm.scale, policy.action_norm.scale)  # the statistics travel


def test_act_names_the_key_and_shape_it_needs():
    policy = Policy(tiny_policy())
    observation = {key: value.numpy() for key, value in SyntheticWindows(1)[0]["obs"].items()}
    with pytest.raises(ValueError, match=r"'pose' has shape \(2, 7\), this policy takes \(2, 9\)"):
        policy.act({**observation, "pose": np.zeros((2, 7))})
    with pytest.raises(ValueError, match="lacks 'tactile'"):
        policy.act({k: v for k, v in observation.items() if k != "tactile"})


def test_a_stage1_file_is_not_a_policy(tmp_path):
    save_weights(tmp_path / "enc.safetensors", VisuoTactileEncoder(tiny_policy().vision_tactile))
    with pytest.raises(ValueError, match="not a touchwild policy file"):
        Policy.load(tmp_path / "enc.safetensors")
    with pytest.raises(FileNotFoundError, match="no such policy file"):
        Policy.load(tmp_path / "missing.safetensors")


def test_config_errors_say_what_is_allowed():
    with pytest.raises(ValueError, match="did you mean 'vision_only'"):
        PolicyConfig(encoder="vision_onyl")
    with pytest.raises(ValueError, match="'tokens' needs vision_tactile.fusion 'tokens'"):
        PolicyConfig(encoder="tokens")
    with pytest.raises(ValueError, match="action_horizon 10 must be divisible by 4"):
        PolicyConfig(action_horizon=10)
    config = tiny_policy("tokens")
    assert PolicyConfig.model_validate_json(config.model_dump_json()) == config


def test_per_step_action_ranges_keep_the_near_steps_millimetres(tmp_path):
    """A chunk that moves 1 mm a step: with one range per step, step 1's range is its own (about
    1 mm), not the whole chunk's (8 mm); the ranges travel with the file and the inverse is exact."""
    torch.manual_seed(0)
    steps = torch.arange(1, 9, dtype=torch.float32)[None, :, None]  # (1, Ta, 1)
    actions = torch.rand(32, 1, 10) * 1e-3 * steps  # (N, Ta, 10): step k within k mm
    proprio = torch.rand(32, 2, 10)
    per_step = Policy(tiny_policy("vision_only").replace(action_norm="per_step"))
    per_dim = Policy(tiny_policy("vision_only"))
    for policy in (per_step, per_dim):
        policy.fit_normalizers(actions, proprio)
    assert per_step.action_norm.scale.shape == (8, 10) and per_dim.action_norm.scale.shape == (10,)
    assert float(per_step.action_norm.scale[0, 0]) < 0.6e-3 < float(per_dim.action_norm.scale[0])
    torch.testing.assert_close(per_step.action_norm.inverse(per_step.action_norm(actions)), actions)
    per_step.save(tmp_path / "p.safetensors")
    loaded = Policy.load(tmp_path / "p.safetensors")
    assert loaded.config.action_norm == "per_step"
    torch.testing.assert_close(loaded.action_norm.scale, per_step.action_norm.scale)
    with pytest.raises(ValueError, match=r"shape \(8, 10\)"):
        RangeNormalizer((8, 10)).fit(torch.rand(4, 16, 10))
