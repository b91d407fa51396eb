"""The open_clip vision tower (`vit`): token shapes, input handling, the last block's CLS attention,
the parameters that start from CLIP weights."""

from __future__ import annotations

import pytest
import torch
from _tower_fixtures import tiny_clip
from safetensors.torch import load_file
from torch import nn

from touchwild.formats.observation import image_obs
from touchwild.models.config import VisionConfig, ViTDims
from touchwild.models.towers import build_tower
from touchwild.models.vision import VisionTower

SMALL = VisionConfig(
    model_name=None,
    pretrained=None,
    dims=ViTDims(width=64, layers=2, heads=4),
    image_size_px=32,
    quick_gelu=False,
)


@pytest.fixture(scope="module")
def tower() -> VisionTower:
    torch.manual_seed(0)
    return VisionTower(SMALL).eval()


def test_cls_and_patch_tokens(tower):
    cls, tokens = tower(torch.rand(3, 3, 32, 32))
    assert cls.shape == (3, 64) and tokens.shape == (3, 4, 64)


def test_uint8_and_other_sizes_are_accepted(tower):
    images = torch.randint(0, 256, (2, 3, 32, 32), dtype=torch.uint8)
    scaled = torch.from_numpy(image_obs(images.permute(0, 2, 3, 1).numpy()))  # what a policy acts on
    assert torch.equal(tower.input(images), tower.input(scaled))  # the same bits either way
    torch.testing.assert_close(tower(images)[0], tower(images.float() / 255)[0])
    assert tower(torch.rand(2, 3, 224, 224))[0].shape == (2, 64)


def test_attention_map_is_the_cls_rows_multihead_attention_weights(tower):
    images = torch.rand(2, 3, 32, 32)
    attention = tower.attention_map(images)  # (2, 4, 4)
    assert attention.shape == (2, 4, 4)
    # Independent route: the input of the last block is the output of the one before it.
    visual = tower.visual
    x = visual.transformer.resblocks[0](visual._embeds(tower.input(images)))  # (2, 5, 64)
    block = visual.transformer.resblocks[-1]
    reference = nn.MultiheadAttention(64, 4, batch_first=True)
    reference.in_proj_weight.data.copy_(block.attn.in_proj_weight)
    reference.in_proj_bias.data.copy_(block.attn.in_proj_bias)
    y = block.ln_1(x)
    _, weights = reference(y, y, y, need_weights=True, average_attn_weights=False)  # (2, 4, 5, 5)
    torch.testing.assert_close(attention, weights[:, :, 0, 1:])
    assert bool((attention.sum(-1) < 1).all())


def test_a_random_vit_starts_from_no_weights_and_a_clip_file_from_its_own(tower, tmp_path):
    assert tower.pretrained_parameters() == []
    config = tiny_clip(tmp_path)
    clip, weights = build_tower(config), load_file(config.pretrained)
    assert [id(p) for p in clip.pretrained_parameters()] == [id(p) for p in clip.visual.parameters()]
    for name, tensor in clip.visual.state_dict().items():  # CLIP's projection is dropped: not listed
        assert torch.equal(tensor, weights[f"visual.{name}"]), name


def test_config_needs_exactly_one_tower():
    with pytest.raises(ValueError, match="exactly one"):
        VisionConfig(model_name=None, pretrained=None)
    with pytest.raises(ValueError, match="randomly initialised"):
        VisionConfig(model_name=None, dims=ViTDims())


@pytest.mark.slow  # builds the whole 150 M-parameter CLIP model: about 10 s on 2 cores
def test_the_papers_vit_b_16_without_weights():
    """The open_clip path of the paper profile (random weights: nothing can be downloaded here)."""
    tower = VisionTower(VisionConfig(pretrained=None)).eval()
    assert tower.width == 768 and tower.visual.proj is None
    assert type(tower.visual.transformer.resblocks[0].mlp.gelu).__name__ == "QuickGELU"
    with torch.no_grad():
        cls, tokens = tower(torch.rand(1, 3, 224, 224))
        assert cls.shape == (1, 768) and tokens.shape == (1, 196, 768)
    assert tower.attention_map(torch.rand(1, 3, 224, 224)).shape == (1, 12, 196)
