"""The pretrain and pretrain_report stages end to end on a tiny dataset and a tiny model: outputs,
a fixed test split across variants, held-out tasks, resume only of the same run, clear errors."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
import yaml
from _dataset_fixtures import oracle_sync
from _metrics_checks import assert_headline
from _params_fixtures import TINY_PRETRAIN
from click.testing import CliRunner
from safetensors.torch import load_file

from touchwild.formats.dataset import open_dataset
from touchwild.pipeline.cli import main
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.pretrain.corpus import select_corpus
from touchwild.pipeline.stages.dataset import run_dataset

TINY = {
    **TINY_PRETRAIN,
    "split": {"val_fraction": 0.2, "test_fraction": 0.2, "seed": 42},
    "variants": {
        "full": {},
        "no_pencil": {"exclude_tasks": ["pencil_insertion"]},
        "half": {"demo_fraction": 0.5},
    },
}


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory, make_sessions):
    root = tmp_path_factory.mktemp("pretrain")
    raw, qr, align, out = (root / n for n in ("raw", "qr", "align", "out"))
    sessions = make_sessions(n_sessions=4, demos=1, duration_s=2.0, seed=11) + make_sessions(
        n_sessions=2, demos=1, duration_s=2.0, seed=12, task="pencil_insertion", environment="office"
    )
    for n, session in enumerate(sessions):  # both calls name their sessions sim-test-NN: renumber
        target = shutil.copytree(session, raw / f"sim-pretrain-{n:02d}")
        meta = yaml.safe_load((target / "session.yaml").read_text())
        (target / "session.yaml").write_text(yaml.safe_dump({**meta, "session_id": target.name}))
    oracle_sync(raw, qr, align)
    return run_dataset(
        raw, qr, align, out, DatasetParams(image_size_px=32, row_group_rows=32, workers=2)
    ).dataset_dir


def _params(tmp_path, **changes) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"pretrain": {**TINY, **changes}}))
    return str(path)


def _pretrain(dataset_dir, tmp_path, variant: str, params: str):
    args = [
        "stage",
        "pretrain",
        "--dataset",
        str(dataset_dir),
        "--out",
        str(tmp_path / "out" / variant),
        "--variant",
        variant,
        "--figures",
        str(tmp_path / "reports" / variant),
        "--params",
        params,
        "--metrics",
        str(tmp_path / "metrics" / f"{variant}.json"),
    ]
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_variants_share_the_test_split_and_the_report_collects_them(dataset_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    params = _params(tmp_path)
    for variant in TINY["variants"]:
        result = _pretrain(dataset_dir, tmp_path, variant, params)
        assert result.exit_code == 0, result.output
        assert f"pretrain@{variant}: test MSE" in result.output
    corpora = {v: json.loads((tmp_path / "out" / v / "corpus.json").read_text()) for v in TINY["variants"]}
    assert corpora["full"]["test"] == corpora["no_pencil"]["test"] == corpora["half"]["test"]
    pencil = set(open_dataset(dataset_dir).select(tasks=["pencil_insertion"]))
    assert pencil and not pencil & set(corpora["no_pencil"]["train"] + corpora["no_pencil"]["val"])
    assert set(corpora["half"]["train"]) < set(corpora["full"]["train"])
    full = tmp_path / "out" / "full"
    for name in ("encoder_ema.safetensors", "mae.safetensors", "quality.json", "run.json"):
        assert (full / name).is_file(), name
    assert {p.name for p in (tmp_path / "reports" / "full").iterdir()} >= {
        "reconstruction_val.png",
        "attention.png",
        "reconstruction_test.png",
    }
    metrics = assert_headline(tmp_path / "metrics" / "full.json", "pretrain")
    assert metrics["test_mse_mean"] > 0 and metrics["train_demos"] > 0
    assert json.loads((full / "quality.json").read_text())["test"]["n"] > 0  # every score: quality.json

    report = CliRunner().invoke(
        main,
        [
            "stage",
            "pretrain-report",
            "--pretrain",
            str(tmp_path / "out"),
            "--reports",
            str(tmp_path / "reports"),
            "--out",
            str(tmp_path / "summary"),
            "--params",
            params,
            "--metrics",
            str(tmp_path / "metrics" / "pretrain_report.json"),
        ],
        catch_exceptions=False,
    )
    assert report.exit_code == 0, report.output
    summary = assert_headline(tmp_path / "metrics" / "pretrain_report.json", "pretrain_report")
    assert summary["variants"] == len(TINY["variants"]) and summary["best_variant"] in TINY["variants"]
    rows = (tmp_path / "summary" / "variants.csv").read_text().splitlines()
    assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(TINY["variants"])
    assert (tmp_path / "summary" / "data_size.png").is_file()
    assert "../reports/half/reconstruction_test.png" in (tmp_path / "summary" / "README.md").read_text()


def test_a_rerun_resumes_the_same_run_and_restarts_after_a_change(dataset_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    params = _params(tmp_path)
    assert _pretrain(dataset_dir, tmp_path, "full", params).exit_code == 0
    weights = load_file(tmp_path / "out" / "full" / "encoder_ema.safetensors")
    again = _pretrain(dataset_dir, tmp_path, "full", params)
    assert "starting afresh" not in again.output  # the finished run's last checkpoint, not a new run
    resumed = load_file(tmp_path / "out" / "full" / "encoder_ema.safetensors")
    assert weights.keys() == resumed.keys() and all(torch.equal(weights[k], resumed[k]) for k in weights)
    changed = _params(tmp_path, train={**TINY["train"], "lr": 3e-4})
    assert "starting afresh" in _pretrain(dataset_dir, tmp_path, "full", changed).output


def test_bad_selections_are_clear_errors(dataset_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    handle = open_dataset(dataset_dir)
    with pytest.raises(ValueError, match="no demos of task 'cup'.*tasks: cube_pick, pencil_insertion"):
        select_corpus(handle, val_fraction=0.2, test_fraction=0.2, seed=42, exclude_tasks=("cup",))
    with pytest.raises(ValueError, match="the train split is empty"):
        select_corpus(
            handle,
            val_fraction=0.2,
            test_fraction=0.2,
            seed=42,
            exclude_tasks=("cube_pick", "pencil_insertion"),
        )
    result = _pretrain(dataset_dir, tmp_path, "nope", _params(tmp_path))
    assert result.exit_code != 0 and "no pretrain variant 'nope'" in result.output
    bad = _params(tmp_path, batch_size=10_000)
    result = CliRunner().invoke(
        main,
        [
            "stage",
            "pretrain",
            "--dataset",
            str(dataset_dir),
            "--out",
            str(tmp_path / "o"),
            "--variant",
            "full",
            "--figures",
            str(tmp_path / "f"),
            "--params",
            bad,
        ],
    )
    assert result.exit_code == 1 and "fewer than one batch of 10000" in result.output  # no traceback
