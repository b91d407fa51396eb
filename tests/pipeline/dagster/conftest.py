"""Projects for the Dagster tests: a toy DVC project (real DVC, real per-session cache, dataset
tables), and a copy of this repository with small simulated sessions recorded."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from _params_fixtures import tiny_graph

from touchwild.pipeline.dvc_run import child_env

HERE = Path(__file__).parent
REPO = HERE.parents[2]
MINI_SIM = {
    "source": "procedural",
    "tasks": ["cube_pick"],
    "environments": ["lab", "kitchen"],
    "sessions": 2,
    "demos_per_session": 1,
    "demo_duration_s": 3.0,
}

DVC_YAML = {
    "stages": {
        "decode": {
            "cmd": "python toy_stages.py decode raw out/decode",
            "deps": ["toy_stages.py", "raw"],
            "outs": ["out/decode"],
            "metrics": [{"metrics/decode.json": {"cache": False}}],
            "plots": ["reports/toy"],
            "meta": {"partitioned_by": "session", "sessions_root": "raw"},
        },
        "dataset": {
            "cmd": "python toy_stages.py dataset raw out/decode out/processed",
            "deps": ["toy_stages.py", "raw", "out/decode"],
            "params": ["checks"],
            "outs": ["out/processed"],
            "metrics": [{"metrics/dataset.json": {"cache": False}}],
            "meta": {"partitioned_by": "session"},
        },
        "summary": {
            "cmd": "python toy_stages.py summary out/processed/dataset out/summary.json",
            "deps": ["toy_stages.py", "out/processed/dataset"],
            "outs": ["out/summary.json"],
        },
    }
}
PARAMS = {
    "checks": {
        "sync": {
            "min_qr_codes": 3,
            "qr_residual_p99_ms_max": 5.0,
            "qr_uncertainty_ms_max": 2.0,
            "tactile_gap_share_max": 0.05,
        },
        "quarantine_share_max": 0.3,
    }
}


def add_session(
    root: Path,
    session_id: str,
    residual_ms: float = 1.0,
    bad_demos: tuple[str, ...] = (),
    gap_samples: int = 0,
) -> Path:
    folder = root / "raw" / session_id
    folder.mkdir(parents=True)
    (folder / "session.yaml").write_text(yaml.safe_dump({"session_id": session_id, "task": "cup"}))
    sync = {"residual_ms": residual_ms, "bad_demos": list(bad_demos), "gap_samples": gap_samples}
    (folder / "sync.yaml").write_text(yaml.safe_dump(sync))
    return folder


def make_toy_project(root: Path, sessions: tuple[str, ...] = ("s01", "s02")) -> Path:
    """A git + DVC project at `root` with the toy stages and `sessions` under raw/."""
    root.mkdir(parents=True, exist_ok=True)
    shutil.copy(HERE / "toy_stages.py", root / "toy_stages.py")
    (root / "dvc.yaml").write_text(yaml.safe_dump(DVC_YAML, sort_keys=False))
    (root / "params.yaml").write_text(yaml.safe_dump(PARAMS, sort_keys=False))
    for session_id in sessions:
        add_session(root, session_id)
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=root, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "config", "core.analytics", "false"], cwd=root, check=True)
    return root


@pytest.fixture
def toy_project(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    monkeypatch.setenv("DVC_NO_ANALYTICS", "1")
    return make_toy_project(tmp_path / "toy")


def dvc(root: Path, *args: str, **env: str) -> str:
    """Run `dvc ARGS` in `root` as a user would (this venv's scripts on PATH); its output."""
    done = subprocess.run(
        [sys.executable, "-m", "dvc", *args],
        cwd=root,
        capture_output=True,
        text=True,
        env={**child_env(), **env},
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def copy_checkout(target: Path) -> Path:
    """This repository's tracked and unignored files (no data, no outputs) as a fresh git + DVC
    repo, with the sim params cut down to two short sessions."""
    listed = (
        subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, check=True, capture_output=True
        )
        .stdout.decode()
        .split("\0")
    )
    for rel in filter(None, listed):
        if (REPO / rel).is_file():
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, target / rel)
    subprocess.run(["git", "init", "-q"], cwd=target, check=True)
    params = yaml.safe_load((target / "params.yaml").read_text())
    params["sim"].update({k: v for k, v in MINI_SIM.items() if k in params["sim"]})
    (target / "params.yaml").write_text(yaml.safe_dump(tiny_graph(params), sort_keys=False))
    return target


@pytest.fixture(scope="session")
def recorded_checkout(tmp_path_factory) -> Path:
    """A copy of this repository whose simulation stages have run (every planned mini session exists:
    two of sim_record, one of sim_record_downstream)."""
    if not (REPO / "dvc.yaml").is_file():
        pytest.skip("the repository has no dvc.yaml yet")
    root = copy_checkout(tmp_path_factory.mktemp("real") / "recorded")
    for stage in ("sim_record", "sim_record_downstream"):
        dvc(root, "repro", "--single-item", stage, TOUCHWILD_MLFLOW="0")
    return root
