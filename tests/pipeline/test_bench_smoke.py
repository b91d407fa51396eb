"""The sync, ingest and policy benchmarks run end to end on tiny cases (their figures are not checked here:
timing belongs to the benchmarks themselves, not to unit tests on a noisy machine)."""

from __future__ import annotations

import json

import yaml
from _params_fixtures import TINY_POLICY, TINY_PRETRAIN
from click.testing import CliRunner

from touchwild.pipeline.cli import main


def test_bench_sync_prints_both_methods_and_every_target(tmp_path):
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "sync",
            "--sessions",
            "1",
            "--demos",
            "1",
            "--duration-s",
            "3",
            "--workers",
            "1",
            "--params",
            str(tmp_path / "none.yaml"),
            "--out",
            str(tmp_path),
        ],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    for line in (
        "QR fit (ours)",
        "first code + latency",
        "pad clock envelope",
        "host arrival",
        "targets met",
    ):
        assert line in result.output
    assert result.output.count("PASS") + result.output.count("FAIL") == 5


def test_bench_ingest_reports_ratio_memory_and_cores(tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    out = tmp_path / "bench.json"
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "ingest",
            "--seconds",
            "2.5",
            "--seconds",
            "3",
            "--sessions",
            "1",
            "--demos",
            "1",
            "--workers",
            "1",
            "--frame-size",
            "native",
            "--workdir",
            str(tmp_path / "work"),
            "--json",
            str(out),
        ],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    verdict = json.loads(out.read_text())
    assert {"ratio_longest", "memory_growth", "ingest_cores_longest"} <= set(verdict)
    (short, long) = verdict["cases"]
    assert long["frames"] > short["frames"] > 0 and long["samples"] > 0
    assert long["video"] == "640x480 mpeg4"


def _bench_policy(tmp_path, pretrain: dict, model: dict):
    """`touchwild bench policy` at one step and one chunk on `pretrain` / `policy.model`, no dataset."""
    run = {"task": "test_tube_collection", "encoder": "with_pretraining", "pretrain": "full"}
    params = tmp_path / "params.yaml"
    policy = {**TINY_POLICY, "model": model, "runs": {"r": run}}
    params.write_text(yaml.safe_dump({"pretrain": pretrain, "policy": policy}))
    args = ["--params", str(params), "--dataset", str(tmp_path / "no_dataset"), "--no-paper"]
    result = CliRunner().invoke(
        main,
        ["bench", "policy", *args, "--steps", "1", "--chunks", "1", "--threads", "1"],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    return result


def test_bench_policy_prints_every_section_and_skips_what_it_cannot_measure(tmp_path):
    result = _bench_policy(tmp_path, TINY_PRETRAIN, TINY_POLICY["model"])
    for line in (
        "machine: ",
        "1. inference latency per action chunk",
        "ms per chunk",
        "SKIP  paper model: --no-paper",
        "SKIP  GPU figures",
        "2. training samples/s",
        "denoiser alone",
        "3. windows reader",
        "SKIP  reader:",
        "dvc repro dataset",
    ):
        assert line in result.output, line
    for encoder in (
        "vision_only",
        "without_cross_attention",
        "without_pretraining",
        "with_pretraining",
        "tokens",
    ):
        assert f"  {encoder}: " in result.output


def test_bench_policy_times_a_cnn_tower_with_its_augmentation(tmp_path):
    cnn = {"kind": "cnn", "model_name": None, "pretrained": None, "image_size_px": 32,
           "cnn": {"channels": [16, 32], "width": 32, "keypoints": 8}}  # fmt: skip
    encoder = {**TINY_PRETRAIN["model"]["encoder"], "vision": cnn}
    pretrain = {**TINY_PRETRAIN, "model": {**TINY_PRETRAIN["model"], "encoder": encoder}}
    model = {**TINY_POLICY["model"], "augment": {"crop_fraction": 0.9, "color_jitter": True}}
    result = _bench_policy(tmp_path, pretrain, model)
    assert "vision CNN 16/32, 8 keypoints, width 32 at 32 px" in result.output
    assert "augment crop 0.9, colour jitter" in result.output


def test_bench_policy_warns_only_when_other_work_holds_the_cores_its_threads_need():
    from touchwild.pipeline.bench.timing import oversubscribed

    assert oversubscribed(0.1, threads=2, usable=2) is None  # an idle machine
    assert oversubscribed(1.0, threads=1, usable=2) is None  # one thread fits beside one busy core
    assert oversubscribed(None, threads=2, usable=2) is None  # nothing to go by
    assert "--threads 1" in oversubscribed(1.0, threads=2, usable=2)
