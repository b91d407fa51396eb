"""`touchwild ui`: both servers up, a terminal that shows what a user needs, both down on SIGTERM;
what a browser with no stored state sees at the printed addresses."""

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from test_dagster_browser import graphql, wait_for
from webdriver import CHROMEDRIVER, CHROMIUM, Browser, free_port

from touchwild.pipeline.dvc_run import child_env, reset_signals

REPO = Path(__file__).resolve().parents[3]
NOISE = ("SupersessionWarning", "DeprecationWarning", '"GET /', "Checking for new runs for sensor")

pytestmark = pytest.mark.slow


@contextlib.contextmanager
def touchwild_ui(root: Path, terminal: Path, ports: dict[str, int]):
    """`touchwild ui --root ROOT` until both servers are ready; SIGTERM to its group after."""
    argv = [str(Path(sys.executable).parent / "touchwild"), "ui", "--root", str(root)]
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
        yield ui
    finally:
        os.killpg(ui.pid, signal.SIGTERM)
        ui.wait(timeout=60)


def _answers(port: int) -> bool:
    try:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).close()
        return True
    except OSError:
        return False


def test_touchwild_ui_serves_both_quietly_and_stops(toy_project, tmp_path):
    ports = {"Dagster": free_port(), "MLflow": free_port()}
    terminal = tmp_path / "terminal.txt"
    with touchwild_ui(toy_project, terminal, ports):
        for name, port in ports.items():
            assert f"{name} ready: http://127.0.0.1:{port}" in terminal.read_text()
        assert graphql(f"http://127.0.0.1:{ports['Dagster']}", "{ version }")["version"]
        for _ in range(3):
            urllib.request.urlopen(f"http://127.0.0.1:{ports['MLflow']}/health", timeout=10).close()
        time.sleep(20)  # the sensor ticks every 15 s
        assert (toy_project / ".dagster_home" / "dagster.yaml").is_file()
    for port in ports.values():  # both servers went down with it
        # B023: wait_for calls the predicate only before this iteration ends
        wait_for(f"port {port} to close", lambda: not _answers(port), 30)  # noqa: B023
    text = terminal.read_text()
    assert not [word for word in NOISE if word in text], text


@pytest.mark.skipif(
    not (shutil.which(CHROMIUM) and shutil.which(CHROMEDRIVER)),
    reason="needs Debian's chromium and chromium-driver",
)
def test_a_first_visit_sees_the_runs_and_no_sign_up_dialog(toy_project, tmp_path, monkeypatch):
    """A browser with no stored state: the printed MLflow page and a run's link show MLflow's runs
    view (not "Send your first trace"), Dagster's asset graph comes without the community dialog."""
    from mlflow import MlflowClient

    from touchwild.pipeline import stage_outputs
    from touchwild.pipeline.tracking import experiment_id, tracking_uri

    client = MlflowClient(tracking_uri(toy_project))
    run = client.create_run(experiment_id(client, toy_project), run_name="decode", tags={"stage": "decode"})
    client.set_terminated(run.info.run_id)
    ports = {"Dagster": free_port(), "MLflow": free_port()}
    monkeypatch.setenv(stage_outputs.MLFLOW_UI_ENV, f"http://127.0.0.1:{ports['MLflow']}")
    run_link = stage_outputs.mlflow_run_link(toy_project, "decode")
    terminal = tmp_path / "terminal.txt"
    browser = Browser(tmp_path / "profile", tmp_path / "driver.log")
    with touchwild_ui(toy_project, terminal, ports), browser:
        page = re.search(r"MLflow ready: (\S+)", terminal.read_text())[1]
        views = {page: ["decode", "1 matching run"], run_link: ["Runs", "decode", "Run ID"]}
        for address, words in views.items():
            browser.open(address)
            text = browser.wait_text(words)
            # GenAI's onboarding, and its side bar ("Judges") on a run page
            assert "Send your first trace" not in text and "Judges" not in text, (address, text)
        browser.open(f"http://127.0.0.1:{ports['Dagster']}/asset-groups")
        browser.wait_text(["decode", "dataset", "summary"])
        time.sleep(5)  # the dialog opens 1 s after the page asks the server whether to show it
        assert "Join the Dagster community" not in browser.text()
