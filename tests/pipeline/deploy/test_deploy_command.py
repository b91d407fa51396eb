"""`touchwild deploy` and `touchwild bench deploy` as a user runs them, on the simulated robot."""

from __future__ import annotations

import json

import torch
import yaml
from _deploy_fixtures import LOOSE, still_actions, tiny_policy
from click.testing import CliRunner
from safetensors.torch import save_file

from touchwild.pipeline.cli import main


def _deploy(tmp_path, policy, *extra, duration_s: float = 1.5):
    config = tmp_path / "deploy.yaml"
    config.write_text(yaml.safe_dump({"env": {"max_duration_s": duration_s}, "safety": LOOSE}))
    args = ["deploy", "--policy", str(policy), "--robot", "sim", "--task", "test_tube_collection"]
    args += ["--camera", "sim", "--left", "sim", "--right", "sim", "--session", str(tmp_path / "deploy-1")]
    return CliRunner().invoke(main, [*args, "--seed", "500", "--config", str(config), *extra])


def test_deploy_runs_an_episode_and_reports_its_end_budget_and_log(tmp_path):
    params = tmp_path / "params.yaml"  # the simulated robot is the evaluations' env: its arm, its lead
    params.write_text(
        yaml.safe_dump({"evaluate": {"env": {"weld_timeconst_s": 0.02, "action_lead_s": 0.03}}})
    )
    result = _deploy(tmp_path, tiny_policy(tmp_path / "policy"), "--params", str(params))
    assert result.exit_code == 0, result.output
    assert "episode_seed500: " in result.output and "ended: time_limit" in result.output
    assert "budget at 10 Hz over " in result.output and "Whole Task 0/1 [0.00, 0.79]" in result.output
    summary = json.loads((tmp_path / "deploy-1" / "deploy" / "summary.json").read_text())
    assert summary["config"]["env"]["image_size_px"] == 32  # the policy's, as evaluate sets it
    assert (
        summary["config"]["env"]["weld_timeconst_s"] == 0.02
        and summary["config"]["env"]["action_lead_s"] == 0.03
    )
    assert summary["config"]["env"]["max_duration_s"] == 1.5  # --config's, over the params file's
    assert summary["episodes"][0]["end_reason"] == "time_limit"


def test_deploy_exits_non_zero_naming_the_limit_that_stopped_it(tmp_path):
    result = _deploy(
        tmp_path, tiny_policy(tmp_path / "policy"), "--stall-camera-after-s", "1.5", duration_s=12.0
    )
    assert result.exit_code == 1
    assert "Error: 1 stop(s); the last: stale_camera: camera sim: the newest sample is" in result.output


def test_deploy_refuses_a_file_of_another_architecture(tmp_path):
    other = tmp_path / "encoder_ema.safetensors"
    save_file({"w": torch.zeros(2)}, str(other), metadata={"format": "touchwild.encoder/1"})
    result = _deploy(tmp_path, other)
    assert result.exit_code == 1
    assert f"{other}: not a touchwild policy file" in result.output
    assert not (tmp_path / "deploy-1").exists()


def test_bench_deploy_prints_the_budget_beside_the_policy_alone(tmp_path):
    args = [
        "bench",
        "deploy",
        "--policy",
        str(tiny_policy(tmp_path / "policy")),
        "--task",
        "test_tube_collection",
    ]
    config = tmp_path / "deploy.yaml"  # the ages: the world lags when the machine is busy
    config.write_text(yaml.safe_dump({"safety": LOOSE}))
    args += ["--config", str(config), "--episodes", "1", "--max-duration-s", "1.5", "--repeats", "3"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "baseline: policy.act alone, 1 thread(s): p50 " in result.output
    assert "budget at 10 Hz over " in result.output and "observation age p50 " in result.output
    assert "at p99 (slack p1 " in result.output.splitlines()[-1]  # the verdict, whichever it is


def test_deploy_against_an_evaluation_runs_its_seeds_and_prints_both_rates(tmp_path):
    from touchwild.pipeline.evaluate.rollouts import RolloutJob
    from touchwild.pipeline.evaluate.stats import wilson
    from touchwild.sim.env import EnvConfig

    policy = tiny_policy(tmp_path / "policy", actions=still_actions(0.05))
    env = EnvConfig(image_size_px=32, max_duration_s=0.8, action_lead_s=0.02, weld_timeconst_s=0.01)
    job = RolloutJob(policy, "test_tube_collection", env, 4)
    evaluation = tmp_path / "out" / "evaluate" / "tube"
    evaluation.mkdir(parents=True)
    summary = {"evaluation": "tube", "seeds": [700, 701], "columns": {"Whole Task": wilson(1, 2).as_dict()}}
    (evaluation / "summary.json").write_text(json.dumps({**summary, "rollout": job.to_dict()}))
    args = ["deploy", "--evaluation", str(evaluation), "--robot", "sim", "--camera", "sim"]
    args += ["--left", "sim", "--right", "sim", "--session", str(tmp_path / "deploy-1")]
    config = tmp_path / "deploy.yaml"  # the ages: the world lags when the machine is busy
    config.write_text(yaml.safe_dump({"safety": LOOSE}))
    result = CliRunner().invoke(main, [*args, "--config", str(config)])
    assert result.exit_code == 0, result.output
    assert "episode_seed700: " in result.output and "episode_seed701: " in result.output
    assert "Whole Task 0/2 [0.00, 0.66]; evaluation tube: 1/2 [0.09, 0.91]" in result.output
    deployed = json.loads((tmp_path / "deploy-1" / "deploy" / "summary.json").read_text())
    assert deployed["config"]["execute_steps"] == 4
    assert (
        deployed["config"]["env"]["action_lead_s"] == 0.02
        and deployed["config"]["env"]["weld_timeconst_s"] == 0.01
    )


def test_deploy_never_writes_into_a_folder_that_holds_something(tmp_path):
    recording = tmp_path / "deploy-1"
    recording.mkdir()
    (recording / "tactile_left.csv").write_text("a recording's\n")
    result = _deploy(tmp_path, tiny_policy(tmp_path / "policy"))
    assert (
        result.exit_code == 1
        and f"{recording} is not empty: deploy into a new session folder" in result.output
    )
    assert (recording / "tactile_left.csv").read_text() == "a recording's\n"
