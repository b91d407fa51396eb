"""Where a deployment's settings come from: a --config YAML, an evaluation's rollout job, the policy."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from touchwild.formats.params import ParamsError, read_params
from touchwild.pipeline.deploy.config import DeployConfig


def read_evaluation(folder: Path) -> dict:
    """An evaluation's summary.json (out/evaluate/NAME), which keeps its rollout job; a ValueError
    naming what is missing."""
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise ValueError(
            f"--evaluation {folder}: no summary.json (run `dvc repro evaluate@{Path(folder).name}`)"
        )
    summary = json.loads(path.read_text())
    if "rollout" not in summary:
        raise ValueError(
            f"--evaluation {folder}: its summary.json keeps no rollout job; re-run the evaluation"
        )
    return summary


def evaluate_env(params_file: Path | None) -> dict:
    """The `evaluate.env` section of a params file or profile (the closed-loop env evaluations run:
    the arm's stiffness, the lead, the action reference), {} without one."""
    if params_file is None:
        return {}
    return dict(read_params(Path(params_file)).get("evaluate", {}).get("env", {}))


def deploy_config(
    config_file: Path | None,
    policy_file: Path,
    env: dict | None = None,
    overrides: dict | None = None,
    base_env: dict | None = None,
) -> DeployConfig:
    """The DeployConfig of `config_file` (else the defaults) over `base_env` (a params file's
    `evaluate.env`), with an evaluation's `env` where given, `overrides` on top, and the policy's
    image size and obs horizon (as evaluate sets them)."""
    from touchwild.models.policy.config import read_policy_config

    data = yaml.safe_load(Path(config_file).read_text()) if config_file else {}
    if not isinstance(data, dict):
        raise ValueError(f"--config {config_file}: expected a mapping of DeployConfig fields")
    policy = read_policy_config(policy_file)  # a ValueError naming the file when it is no policy file
    merged_env = {**(base_env or {}), **data.get("env", {}), **(env or {})}
    merged_env.update(
        image_size_px=policy.vision_tactile.vision.image_size_px, obs_horizon=policy.obs_horizon
    )
    try:
        return DeployConfig.model_validate({**data, **(overrides or {}), "env": merged_env})
    except ValueError as error:
        raise ParamsError(Path(config_file) if config_file else None, [str(error)]) from error
