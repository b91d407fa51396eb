"""The `state` oracle row: privileged state in place of image and pads, refused by every other row;
and the action chunk's range, which the normaliser's offset and the sampler's clipping keep."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _policy_fixtures import SyntheticWindows, tiny_policy, tiny_training

from touchwild.models.batches import ShuffledBatches
from touchwild.models.policy import ENCODERS, Policy, PolicyConfig
from touchwild.models.policy.normalizer import RangeNormalizer
from touchwild.models.policy.train import train_policy

KEYS = ("oracle_a", "oracle_b", "oracle_c")


class StateWindows(SyntheticWindows):
    """SyntheticWindows whose contact strength is also the privileged state's second value."""

    def __getitem__(self, i: int) -> dict:
        item = super().__getitem__(i)
        s = float(self.strength[i])
        item["obs"]["state"] = torch.tensor([0.3, s, -2.0]).repeat(self.to, 1)  # (To, 3)
        return item

    def low_dim(self) -> tuple[np.ndarray, ...]:
        state = np.stack([self[i]["obs"]["state"].numpy() for i in range(len(self))])  # (N, To, 3)
        return (*super().low_dim(), state)


def oracle(**changes) -> PolicyConfig:
    return tiny_policy("vision_only").replace(encoder="state", state_keys=KEYS, **changes)


def _observation(windows, i: int) -> dict[str, np.ndarray]:
    return {key: value.numpy() for key, value in windows[i]["obs"].items()}


def test_the_oracle_needs_its_state_keys_and_no_other_row_takes_them():
    with pytest.raises(ValueError, match="needs state_keys"):
        tiny_policy("vision_only").replace(encoder="state")
    with pytest.raises(ValueError, match="needs state_keys"):
        tiny_policy("vision_only").replace(state_keys=KEYS)
    assert Policy(oracle()).obs_encoder.feature_dim == len(KEYS)


@pytest.mark.parametrize("encoder", ENCODERS)
def test_every_other_row_refuses_the_privileged_state(encoder):
    policy = Policy(tiny_policy(encoder))
    windows = StateWindows(4)
    batch = {k: torch.stack([windows[i]["obs"][k] for i in range(2)]) for k in windows[0]["obs"]}
    with pytest.raises(ValueError, match="only the `state` oracle may read"):
        policy.condition(batch)
    with pytest.raises(ValueError, match="only the `state` oracle may read"):
        policy.act(_observation(windows, 0))
    with pytest.raises(ValueError, match="fitted for the `state` oracle"):
        policy.fit_normalizers(*(torch.from_numpy(a) for a in windows.low_dim()))


def test_the_oracle_reads_the_state_and_nothing_of_the_image_or_pads(tmp_path):
    windows = StateWindows(16, seed=3)
    batches = ShuffledBatches(windows, batch_size=8, seed=0, num_workers=0)
    result = train_policy(oracle(), tiny_training(), batches, tmp_path, windows.low_dim())
    policy = Policy.load(result.ema_weights)
    assert policy.config.encoder == "state" and policy.config.state_keys == KEYS
    obs = _observation(windows, 0)
    blind = {key: value for key, value in obs.items() if key not in ("image", "tactile")}
    same_noise = [policy.act(o, torch.Generator().manual_seed(1)) for o in (obs, blind)]
    assert np.array_equal(*same_noise)  # image and pads unread
    other = {**blind, "state": blind["state"] + np.float32([0.0, 0.5, 0.0])}
    batch = lambda o: {key: torch.from_numpy(value)[None] for key, value in o.items()}
    assert not torch.allclose(policy.condition(batch(blind)), policy.condition(batch(other)))
    with pytest.raises(ValueError, match="lacks 'state'"):
        policy.act({key: value for key, value in blind.items() if key != "state"})


@pytest.mark.parametrize(
    ("encoder", "action_norm"), [("vision_only", "per_dim"), ("state", "per_dim"), ("state", "per_step")]
)
def test_an_untrained_policy_acts_within_the_range_of_its_training_actions(encoder, action_norm):
    """Actions far from 0 (x 2-3 m, width 0.3 m): DDIM's clipped sample mapped back through the
    normaliser's scale and offset lands inside the fitted range, whatever the untrained U-Net says;
    with per-step ranges, inside each chunk step's own."""
    windows = StateWindows(16, seed=2)
    actions, *rest = windows.low_dim()
    actions = actions + np.array([2.0, -1.5, 0.7, *[0.0] * 6, 0.25], np.float32)  # (N, Ta, 10) off 0
    actions[..., 0] += np.linspace(0.0, 1.0, actions.shape[1], dtype=np.float32)
    torch.manual_seed(0)
    config = oracle() if encoder == "state" else tiny_policy(encoder)
    policy = Policy(config.replace(action_norm=action_norm))
    torch.nn.init.normal_(policy.unet.head[-1].weight, std=5.0)  # wild noise predictions
    state = rest[1:] if encoder == "state" else []
    policy.fit_normalizers(
        torch.from_numpy(actions), torch.from_numpy(rest[0]), *map(torch.from_numpy, state)
    )
    obs = _observation(windows, 0)
    if encoder != "state":
        del obs["state"]
    low, high = actions.min(0), actions.max(0)  # (Ta, 10) each step's range
    if action_norm == "per_dim":
        low, high = low.min(0), high.max(0)  # (10,) the chunk's
    for seed in range(4):
        chunk = policy.act(obs, torch.Generator().manual_seed(seed))  # (Ta, 10)
        assert np.all(chunk >= low - 1e-4) and np.all(chunk <= high + 1e-4), (
            chunk.min(0),
            low,
            chunk.max(0),
            high,
        )


def test_a_state_past_its_training_range_reads_as_the_range_edge():
    """A count past its largest, a grasp slipped off an axis that barely moved in training: the
    oracle's condition saturates at the training range instead of growing with the distance."""
    windows = StateWindows(16, seed=2)
    states = windows.low_dim()[2]  # (N, To, 3)
    policy = Policy(oracle())
    policy.fit_normalizers(*(torch.from_numpy(a) for a in windows.low_dim()))
    obs = {key: torch.from_numpy(value)[None] for key, value in _observation(windows, 0).items()}
    edge, past = obs["state"].clone(), obs["state"].clone()  # (1, To, 3)
    edge[..., 1], past[..., 1] = float(states[..., 1].max()), float(states[..., 1].max()) + 10.0
    condition = lambda state: policy.condition({**obs, "state": state})
    torch.testing.assert_close(condition(past), condition(edge))
    assert not torch.allclose(condition(obs["state"]), condition(edge))
    unclamped = RangeNormalizer(3).fit(torch.from_numpy(states))
    assert float(unclamped(past).abs().max()) > 10  # a plain normaliser passes it on, stretched
