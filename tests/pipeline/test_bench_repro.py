"""`touchwild bench repro`: a real `dvc repro` of a toy project, timed per stage from its own log."""

from __future__ import annotations

import subprocess
import sys

import yaml
from click.testing import CliRunner

from touchwild.pipeline.bench.repro import read_log, stage_times
from touchwild.pipeline.cli import main

SLEEP_S = 0.4
SLEEP = f"{sys.executable} -c 'import time; time.sleep({SLEEP_S})'"
DVC_YAML = {
    "stages": {
        "first": {
            "cmd": f"{SLEEP} && printf 'bar 1\\rbar 2\\n' && echo a > a.txt",  # a progress bar's two states
            "outs": ["a.txt"],
        },
        "evaluate": {
            "foreach": ["x", "y"],
            "do": {
                "cmd": f"{SLEEP} && echo ${{item}} > ${{item}}.txt",
                "deps": ["a.txt"],
                "outs": ["${item}.txt"],
            },
        },
    }
}


def _project(root):
    subprocess.run([sys.executable, "-m", "dvc", "init", "--no-scm", "-q"], cwd=root, check=True)
    (root / "dvc.yaml").write_text(yaml.safe_dump(DVC_YAML))


def test_it_runs_dvc_and_times_every_stage_that_ran_from_the_log_it_writes(tmp_path):
    _project(tmp_path)
    log = tmp_path / "repro.log"
    result = CliRunner().invoke(
        main, ["bench", "repro", "--project", str(tmp_path), "--log", str(log), "--budget-min", "1"]
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "y.txt").read_text() == "y\n"  # dvc did run the graph
    logged = [line for _, line in read_log(log)]
    assert "bar 2" in logged and "bar 1" not in logged  # a progress bar's last state only
    assert not any("\r" in line for line in logged)
    times = stage_times(read_log(log))
    assert sorted(t.name for t in times) == ["evaluate@x", "evaluate@y", "first"]
    assert all(t.seconds >= SLEEP_S for t in times)  # each includes its command's sleep
    rows = {line.split()[0]: line.split() for line in result.output.splitlines() if line.startswith("  ")}
    assert rows["evaluate"][1] == "2" and rows["first"][1] == "1" and rows["total"][1] == "3"
    assert "PASS" in rows  # well within a minute

    again = CliRunner().invoke(main, ["bench", "repro", "--project", str(tmp_path), "--log", str(log)])
    assert again.exit_code == 1 and "no stage ran" in again.output  # everything up to date


def test_a_stage_runs_to_the_next_ones_start_and_the_last_to_the_end_of_the_log(tmp_path):
    log = tmp_path / "repro.log"
    log.write_text(
        "100.0 $ dvc repro\n"
        "101.5 Running stage 'sim_record':\n"
        "not stamped, left out\n"
        "160.0 Running stage 'policy@a':\n"
        "190.0 Running stage 'policy@b':\n"
        "250.0 Stage 'policy@c' didn't change, skipping\n"
        "251.0 Running stage 'evaluate@b':\n"
        "262.0 Use `dvc push` to send your updates to remote storage.\n"
    )
    times = {t.name: t.seconds for t in stage_times(read_log(log))}
    assert times == {"sim_record": 58.5, "policy@a": 30.0, "policy@b": 60.0, "evaluate@b": 11.0}
    result = CliRunner().invoke(main, ["bench", "repro", "--from-log", str(log), "--budget-min", "2"])
    assert result.exit_code == 0, result.output
    assert "FAIL  2.7 min against the 2-min budget = 1.33x" in result.output
    assert "no epoch-second prefix" in result.output
