"""A deployment session on the simulated robot with a tiny random policy, sized for tests."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # tests/: the shared fixture modules

from _evaluation_fixtures import TASK, tiny_policy_dir

from touchwild.pipeline.deploy.config import DeployConfig
from touchwild.pipeline.deploy.session import SessionSpec

# a random policy's rows jump about: generous speed and range limits unless a test sets its own; and
# generous ages: the tests run niced beside other work, where the simulated world lags real time
AGE_MS = 5000.0
FAULT_AGE_MS = 1500.0  # where staleness is the point
LOOSE = {
    "max_step_m": 1.0,
    "max_step_deg": 180.0,
    "range_margin": 100.0,
    **{f"max_{source}_age_ms": AGE_MS for source in ("camera", "pad", "robot")},
}


def tiny_policy(folder: Path, proprio=None, actions=None) -> Path:
    return tiny_policy_dir(folder, proprio, actions) / "policy_ema.safetensors"


def still_actions(width_m: float):
    """(4, 8, 10) training actions that all stay put at `width_m`: a policy fitted on them predicts
    (within its normaliser's pinned range) no move and that width."""
    import torch

    actions = torch.zeros(4, 8, 10)
    actions[..., 3], actions[..., 7], actions[..., 9] = 1.0, 1.0, width_m
    return actions


def sim_spec(tmp_path: Path, policy: Path, duration_s: float = 1.5, safety=None, **changes) -> SessionSpec:
    """`touchwild deploy --robot sim --camera sim --left sim --right sim` on seed 500, each episode
    `duration_s` of the task's time (the env's limit)."""
    config = DeployConfig.model_validate(
        {"env": {"image_size_px": 32, "max_duration_s": duration_s}, "safety": {**LOOSE, **(safety or {})}}
    )
    spec = {
        "policy_file": policy,
        "session_dir": tmp_path / "deploy-1",
        "robot": "sim",
        "camera": "sim",
        "pads": {"left": "sim", "right": "sim"},
        "config": config,
        "task": TASK,
        "seeds": (500,),
    }
    return SessionSpec(**{**spec, **changes})
