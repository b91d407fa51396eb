"""The policy's observation (formats.observation): the spec's shapes and dtypes, closed-form values."""

import numpy as np
import pytest

from touchwild.formats.observation import image_obs, observation_spec, policy_observation, tactile_obs
from touchwild.formats.pads import TACTILE_SHAPE, TACTILE_TAXELS


def _steps(n=2, size=8):
    s = np.sqrt(0.5)
    pose = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.01, 0.0, 0.0, 0.0, 0.0, s, s]])[
        :n
    ]  # the second: 1 cm along x, 90 deg about z
    tactile = np.zeros((n, *TACTILE_SHAPE), np.float32)
    tactile[:, 3, 4] = 0.5
    image = np.full((n, size, size, 3), 255, np.uint8)
    return tactile, pose, np.array([0.08, 0.07])[:n], image


def test_observation_follows_the_spec():
    obs = policy_observation(*_steps())
    spec = observation_spec(8)
    assert set(obs) == set(spec)
    for key, entry in spec.items():
        assert obs[key].shape == (2, *entry.shape) and obs[key].dtype == entry.dtype, key
    assert obs["image"].max() == 1.0 and obs["tactile"][:, 0, 3, 4].tolist() == [0.5, 0.5]
    np.testing.assert_allclose(obs["gripper_width"][:, 0], [0.08, 0.07], rtol=1e-6)


def test_pose_is_in_the_current_steps_frame():
    obs = policy_observation(*_steps())
    np.testing.assert_allclose(obs["pose"][1], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-7)  # the current step
    # the previous step, seen from the current one: 1 cm back along the world x (its +y), -90 deg about z
    np.testing.assert_allclose(obs["pose"][0], [0, 0.01, 0, 0, -1, 0, 1, 0, 0], atol=1e-7)


def test_dataset_rows_and_stacked_pads_give_the_same_tactile():
    tactile = np.random.default_rng(0).random((3, *TACTILE_SHAPE), dtype=np.float32)
    np.testing.assert_array_equal(tactile_obs(tactile), tactile_obs(tactile.reshape(3, TACTILE_TAXELS)))
    assert tactile_obs(tactile).shape == (3, 1, *TACTILE_SHAPE)
    with pytest.raises(ValueError, match="tactile is"):
        tactile_obs(np.zeros((3, 12, 32)))


def test_images_without_a_model_input_form_are_refused():
    assert image_obs(np.zeros((4, 4, 3), np.uint8)).shape == (3, 4, 4)
    with pytest.raises(ValueError, match="uint8 RGB"):
        image_obs(np.zeros((4, 4, 3), np.float32))
    tactile, pose, width, _ = _steps()
    assert "image" not in policy_observation(tactile, pose, width)
    with pytest.raises(ValueError, match="same number of steps"):
        policy_observation(tactile[:1], pose, width)
