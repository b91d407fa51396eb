"""The `state` oracle row through the policy stage and the closed loop: privileged state from the
sessions' ground truth under --raw (MuJoCo demos), the saved file's encoder, episodes driven with
the env's privileged observation; clear errors without --raw or without recorded oracle columns."""

from __future__ import annotations

import pytest
import yaml
from _dataset_fixtures import record_mujoco_dataset
from _params_fixtures import TINY_POLICY
from click.testing import CliRunner

from touchwild.models.policy.config import read_policy_config
from touchwild.pipeline.cli import main
from touchwild.pipeline.evaluate.rollouts import RolloutJob, run_episodes
from touchwild.sim.env import EnvConfig

TASK = "pencil_insertion"
pytestmark = pytest.mark.slow  # records MuJoCo demos (~20 s)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(raw root, dataset folder, stage-1 folder) of three 3-s pencil demos in the MuJoCo world."""
    import torch
    from _params_fixtures import TINY_PRETRAIN

    from touchwild.models.checkpoint import save_weights
    from touchwild.models.config import EncoderConfig
    from touchwild.models.encoder import VisuoTactileEncoder

    root = tmp_path_factory.mktemp("oracle")
    raw, dataset = record_mujoco_dataset(root, TASK, "oracle", [50, 51, 52])
    stage1 = root / "stage1"
    stage1.mkdir()
    torch.manual_seed(3)
    encoder = EncoderConfig.model_validate({**TINY_PRETRAIN["model"]["encoder"], "fusion": "cls"})
    save_weights(stage1 / "encoder_ema.safetensors", VisuoTactileEncoder(encoder))
    return raw, dataset, stage1


def _policy(recorded, tmp_path, raw_given: bool = True):
    raw, dataset, stage1 = recorded
    params = tmp_path / "params.yaml"
    run = {"task": TASK, "encoder": "state", "pretrain": "full"}
    split = {"val_fraction": 0.34, "seed": 42}
    params.write_text(yaml.safe_dump({"policy": {**TINY_POLICY, "split": split, "runs": {"oracle": run}}}))
    args = ["stage", "policy", "--dataset", str(dataset), "--stage1", str(stage1), "--variant", "oracle"]
    args += ["--out", str(tmp_path / "policy"), "--params", str(params)]
    args += ["--raw", str(raw)] if raw_given else []
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_the_oracle_trains_on_the_ground_truth_and_drives_the_env_with_the_privileged_state(
    recorded, tmp_path, monkeypatch
):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    result = _policy(recorded, tmp_path)
    assert result.exit_code == 0, result.output
    weights = tmp_path / "policy" / "policy_ema.safetensors"
    config = read_policy_config(weights)
    assert config.encoder == "state" and all(k.startswith("oracle_") for k in config.state_keys)
    assert "oracle_in_hand_angle_deg" in config.state_keys
    env = EnvConfig(image_size_px=32, max_duration_s=1.0, action_reference="observed")
    (episode,) = run_episodes(RolloutJob(weights, TASK, env, 4), [4242], workers=1)
    assert episode.chunks >= 2 and episode.steps > 0 and "Whole Task" in episode.stages


def test_the_oracle_without_raw_or_oracle_columns_is_a_clear_error(recorded, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    result = CliRunner().invoke(main, ["stage", "policy", "--help"])
    assert "--raw" in result.output
    missing = _policy(recorded, tmp_path, raw_given=False)
    assert missing.exit_code != 0 and "pass --raw" in missing.output
    raw, _, _ = recorded
    stripped = tmp_path / "stripped"
    import shutil

    import pyarrow.parquet as pq

    for session in sorted(raw.iterdir()):
        copy = shutil.copytree(session, stripped / session.name)
        state = copy / "ground_truth" / "state.parquet"
        table = pq.read_table(state)
        pq.write_table(table.select([c for c in table.column_names if not c.startswith("oracle_")]), state)
    result = _policy((stripped, *recorded[1:]), tmp_path)
    assert result.exit_code != 0 and "no complete oracle_* columns" in result.output


def test_bench_fit_measures_the_oracle_on_its_demos_windows(recorded, tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    assert _policy(recorded, tmp_path).exit_code == 0
    raw, dataset, _ = recorded
    weights = tmp_path / "policy" / "policy_ema.safetensors"
    args = ["bench", "fit", "--task", TASK, "--policy", str(weights), "--dataset", str(dataset)]
    result = CliRunner().invoke(main, [*args, "--raw", str(raw), "--windows", "6", "--draws", "2"])
    assert result.exit_code == 0, result.output
    assert "6 windows of 3 demos, 2 draws each" in result.output
    steps = [line.split()[0] for line in result.output.splitlines()[2:]]
    horizon = read_policy_config(weights).action_horizon
    assert steps == [str(s) for s in sorted({1, min(4, horizon), min(8, horizon), horizon})]
    one = CliRunner().invoke(main, [*args, "--raw", str(raw), "--draws", "1"])
    assert one.exit_code != 0 and "at least 2 draws" in one.output
