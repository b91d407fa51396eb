"""End to end: `dvc repro` in a temporary copy of the repo on mini simulated sessions.

Checks that the graph runs from a fresh clone (sessions generated first), that the dataset is
schema-valid, that a second `dvc repro` runs nothing, and that a real session dropped under
data/raw/<name>/ joins with only its own work recomputed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from _metrics_checks import assert_headline
from _params_fixtures import tiny_graph

from touchwild.formats.dataset import open_dataset
from touchwild.models.policy import Policy

REPO = Path(__file__).resolve().parents[2]
MINI_SIM = {
    "sessions": 2,
    "demos_per_session": 1,
    "demo_duration_s": 3.5,
    "display_refresh_hz": [144.0],
    "preroll_s": 0.5,
    "gap_s_range": [0.5, 1.0],
    "postroll_s": 0.5,
    "workers": 2,
}


def _copy_repo(target: Path) -> None:
    """Every file git would carry (tracked, plus new files not ignored), as a fresh clone has them."""
    listed = (
        subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, listed):
        source = REPO / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)


def _run(args: list[str], cwd: Path, env: dict) -> str:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{' '.join(args)} failed:\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}"
    return done.stdout + done.stderr


def _metrics(repo: Path, stage: str) -> dict:
    return json.loads((repo / "out" / "metrics" / f"{stage}.json").read_text())


@pytest.mark.slow
def test_dvc_repro_end_to_end(tmp_path):
    repo = tmp_path / "repo"
    _copy_repo(repo)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["sim"].update(MINI_SIM)
    (repo / "params.yaml").write_text(yaml.safe_dump(tiny_graph(params), sort_keys=False))
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }
    env.pop("MLFLOW_TRACKING_URI", None)
    env.pop("TOUCHWILD_MLFLOW", None)
    dvc = [str(Path(sys.executable).parent / "dvc")]
    _run(["git", "init", "-q"], repo, env)
    _run(["git", "add", "-A"], repo, env)
    _run(["git", "commit", "-q", "-m", "copy"], repo, env)

    _run(dvc + ["repro"], repo, env)
    handle = open_dataset(repo / "out" / "dataset")  # schema-checked
    assert (  # two pretraining demos and one downstream demo, past their lead-ins
        handle.episodes.num_rows == 3 and _metrics(repo, "dataset")["quarantined"] == 0
    )
    assert _metrics(repo, "dataset")["demos_unaccounted"] == 0 and _metrics(repo, "dataset")["samples"] > 0
    sessions = sorted(
        p.name for p in (repo / "data" / "raw" / "sim").iterdir() if p.is_dir() and not p.name.startswith(".")
    )
    for sid in sessions:
        assert (repo / "reports" / "sync" / sid / "contact_sheet.png").is_file()
    shown = subprocess.run(
        dvc + ["metrics", "show", "--json"], cwd=repo, env=env, capture_output=True, text=True
    ).stdout
    assert "qr_uncertainty_ms_median" in shown
    metrics_dir = repo / "out" / "metrics"
    for path in sorted(metrics_dir.rglob("*.json")):  # every stage's headline: flat and narrow
        assert_headline(path, path.stem if path.parent == metrics_dir else path.parent.name)
    plots = _run(dvc + ["plots", "show", "--json"], repo, env)
    assert "dataset_episodes.csv" in plots and "contact_sheet.png" in plots
    assert (repo / "mlflow.db").is_file() and (repo / "mlruns").is_dir()
    policy = Policy.load(
        repo / "out" / "policy" / "test_tube_collection-with_pretraining" / "policy_ema.safetensors"
    )
    assert policy.config.encoder == "with_pretraining"  # stage 2 ran on the stage-1 weights
    assert (repo / "reports" / "policy_summary" / "loss_curves.png").is_file()
    summary = json.loads((repo / "out" / "evaluate" / "tube" / "summary.json").read_text())
    assert summary["episodes"] == 1 and "Whole Task" in summary["columns"]  # closed loop in the sim
    assert "Comparison with baselines" in (repo / "reports" / "paper" / "README.md").read_text()
    assert 'href="paper/index.html"' in (repo / "reports" / "index.html").read_text()

    second = _run(dvc + ["repro"], repo, env)
    assert "Running stage" not in second, second

    real = repo / "data" / "raw" / "lab" / "real-0001"  # a "real" session joins under its own folder
    shutil.copytree(
        repo / "data" / "raw" / "sim" / sessions[0], real, ignore=shutil.ignore_patterns("ground_truth")
    )
    meta = yaml.safe_load((real / "session.yaml").read_text())
    meta["session_id"] = real.name
    (real / "session.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    third = _run(dvc + ["repro"], repo, env)
    assert "sim_record" not in [
        line.split("'")[1] for line in third.splitlines() if line.startswith("Running stage")
    ]
    for stage in ("qr_decode", "align", "dataset"):  # each stage's line says what its cache did
        lines = [line for line in third.splitlines() if line.startswith(f"{stage}: ")]
        assert any("(1 sessions computed, 3 cached)" in line for line in lines), (stage, lines)
    assert real.name in open_dataset(repo / "out" / "dataset").episodes.column("session_id").to_pylist()
    assert "up to date" in _run(dvc + ["status"], repo, env)
