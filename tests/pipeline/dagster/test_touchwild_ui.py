"""`touchwild ui`: both servers up, a terminal that shows what a user needs, both down on SIGTERM."""

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from test_dagster_browser import graphql, wait_for
from webdriver import free_port

from touchwild.pipeline.dvc_run import child_env, reset_signals

REPO = Path(__file__).resolve().parents[3]
NOISE = ("SupersessionWarning", "DeprecationWarning", '"GET /', "Checking for new runs for sensor")

pytestmark = pytest.mark.slow


def _answers(port: int) -> bool:
    try:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).close()
        return True
    except OSError:
        return False


def test_touchwild_ui_serves_both_quietly_and_stops(toy_project, tmp_path):
    ports = {"Dagster": free_port(), "MLflow": free_port()}
    terminal = tmp_path / "terminal.txt"
    argv = [str(Path(sys.executable).parent / "touchwild"), "ui", "--root", str(toy_project)]
    argv += ["--dagster-port", str(ports["Dagster"]), "--mlflow-port", str(ports["MLflow"])]
    with open(terminal, "wb") as out:
        ui = subprocess.Popen(
            argv,
            cwd=REPO,
            env=child_env(),
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=reset_signals,
        )
    try:
        wait_for("both servers", lambda: terminal.read_text().count(" ready: ") == 2, 240)
        for name, port in ports.items():
            assert f"{name} ready: http://127.0.0.1:{port}" in terminal.read_text()
        assert graphql(f"http://127.0.0.1:{ports['Dagster']}", "{ version }")["version"]
        for _ in range(3):
            urllib.request.urlopen(f"http://127.0.0.1:{ports['MLflow']}/health", timeout=10).close()
        time.sleep(20)  # the sensor ticks every 15 s
        assert (toy_project / ".dagster_home" / "dagster.yaml").is_file()
    finally:
        os.killpg(ui.pid, signal.SIGTERM)
        ui.wait(timeout=60)
    for port in ports.values():  # both servers went down with it
        # B023: wait_for calls the predicate only before this iteration ends
        wait_for(f"port {port} to close", lambda: not _answers(port), 30)  # noqa: B023
    text = terminal.read_text()
    assert not [word for word in NOISE if word in text], text
