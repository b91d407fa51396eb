"""The tower kinds in the pipeline: `vision.kind: cnn` in a params file, and the attention figure,
drawn for a tower with an attention map and skipped for one without."""

from __future__ import annotations

import torch
import yaml
from _tower_fixtures import TINY_CNN
from click.testing import CliRunner

from touchwild.models.config import preset
from touchwild.models.towers import build_tower
from touchwild.pipeline.cli import main
from touchwild.pipeline.pretrain.figures import attention_grid

CNN = {"kind": "cnn", "model_name": None, "pretrained": None, "image_size_px": 96, "cnn": {"keypoints": 16}}


def _check(tmp_path, vision: dict):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"pretrain": {"model": {"encoder": {"vision": vision}}}}))
    return CliRunner().invoke(main, ["params", "check", "--params", str(path)])


def test_params_check_accepts_the_cnn_tower_and_names_a_bad_one(tmp_path):
    result = _check(tmp_path, CNN)
    assert result.exit_code == 0, result.output
    result = _check(tmp_path, {**CNN, "cnn": {"channels": [16, 24]}})
    assert (
        result.exit_code == 1 and "pretrain.model" in result.output and "channels_per_group" in result.output
    )
    result = _check(tmp_path, {"kind": "cnn"})
    assert result.exit_code == 1 and "set model_name and pretrained to null" in result.output


def test_the_attention_figure_skips_a_tower_without_an_attention_map(tmp_path):
    torch.manual_seed(0)
    images = torch.rand(2, 3, 32, 32)
    cnn, vit = build_tower(TINY_CNN), build_tower(preset("smoke").encoder.vision)
    assert attention_grid({"cnn": cnn}, images, tmp_path / "none.png", "t") is None
    assert not (tmp_path / "none.png").exists()
    drawn = attention_grid({"cnn": cnn, "vit": vit}, images, tmp_path / "vit.png", "t")
    assert drawn == tmp_path / "vit.png" and drawn.stat().st_size > 0
