"""`touchwild metrics`: one narrow table per stage, split where runs report different keys."""

from __future__ import annotations

import json
import subprocess
import sys

import yaml
from click.testing import CliRunner

from touchwild.pipeline.cli import main

DVC_YAML = {
    "stages": {
        "dataset": {"cmd": "true", "metrics": [{"out/dataset.json": {"cache": False}}]},
        "evaluate": {
            "foreach": ["tube-a", "tube-b", "board-a"],
            "do": {"cmd": "true", "metrics": [{"out/evaluate/${item}.json": {"cache": False}}]},
        },
    }
}
WRITTEN = {
    "out/dataset.json": {"samples": 18666, "quarantined": 0},
    "out/evaluate/tube-a.json": {"Grasp": 0.5, "Whole Task": 0.25},
    "out/evaluate/tube-b.json": {"Grasp": 1.0, "Whole Task": 0.123456},
    "out/evaluate/board-a.json": {"First Erase": 0.0, "Whole Task": 0.0},
}


def _project(root):
    subprocess.run([sys.executable, "-m", "dvc", "init", "--no-scm", "-q"], cwd=root, check=True)
    (root / "dvc.yaml").write_text(yaml.safe_dump(DVC_YAML))
    for name, metrics in WRITTEN.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(json.dumps(metrics))


def test_each_stage_gets_its_own_table_and_each_key_set_its_own_rows(tmp_path):
    _project(tmp_path)
    result = CliRunner().invoke(main, ["metrics", "--root", str(tmp_path)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    headers = [line.split() for line in lines if line.startswith("run ")]
    assert headers == [
        ["run", "samples", "quarantined"],
        ["run", "Grasp", "Whole", "Task"],
        ["run", "First", "Erase", "Whole", "Task"],
    ]
    rows = {line.split()[0]: line.split()[1:] for line in lines if line.startswith(("tube", "board"))}
    assert rows == {"tube-a": ["0.5", "0.25"], "tube-b": ["1", "0.1235"], "board-a": ["0", "0"]}
    assert max(map(len, lines)) <= 120


def test_a_stage_without_metrics_is_named_with_those_that_have_some(tmp_path):
    _project(tmp_path)
    result = CliRunner().invoke(main, ["metrics", "--root", str(tmp_path), "policy"])
    assert result.exit_code != 0
    assert "no metrics written by policy; stages with metrics: dataset, evaluate" in result.output
