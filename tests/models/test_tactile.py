"""Tactile side: the fixed colormap, the CNN, the per-patch tokens, accepted input shapes."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
import torch

from touchwild.formats.preprocess import colormap
from touchwild.models.tactile import Colormap, TactileCNN, TactilePatchTokens, as_tactile_image


def test_colormap_is_the_shared_viridis_table():
    tactile = torch.rand(3, 1, 24, 32)
    rgb = Colormap()(tactile)  # (3, 3, 24, 32)
    assert rgb.shape == (3, 3, 24, 32)
    np.testing.assert_array_equal(rgb.numpy(), colormap(tactile[:, 0].numpy()))
    table = Colormap()(torch.linspace(0, 1, 256).reshape(1, 1, 1, 256))[0, :, 0].T  # (256, 3)
    viridis = matplotlib.colormaps["viridis"](np.linspace(0, 1, 256))[:, :3]
    np.testing.assert_allclose(table.numpy(), viridis, atol=1 / 255)


def test_colormap_clamps_and_reads_nan_as_zero():
    tactile = torch.tensor([-1.0, 2.0, float("nan"), 0.0]).reshape(1, 1, 1, 4)
    rgb = Colormap()(tactile)[0, :, 0].T  # (4, 3)
    assert torch.equal(rgb[0], rgb[3]) and torch.equal(rgb[2], rgb[3])
    assert torch.equal(rgb[1], Colormap().lut[255])


def test_cnn_and_patch_tokens_shapes():
    rgb = torch.rand(5, 3, 24, 32)
    assert TactileCNN(96)(rgb).shape == (5, 96)
    assert TactilePatchTokens(96, 4)(rgb).shape == (5, 48, 96)


@pytest.mark.parametrize("shape", [(2, 768), (2, 24, 32), (2, 1, 24, 32)])
def test_tactile_shapes_accepted(shape):
    assert as_tactile_image(torch.zeros(shape)).shape == (2, 1, 24, 32)


def test_wrong_tactile_shape_is_named():
    with pytest.raises(ValueError, match=r"\(2, 12, 32\).*\(B, 1, 24, 32\)"):
        as_tactile_image(torch.zeros(2, 12, 32))
