"""The Dagster UI in headless Chromium, on the toy project and on this repository's dvc.yaml:
stage assets, session partitions, a materialization launched by clicks, run to success, its
metadata; screenshots under reports/dagster/<project>/."""

import contextlib
import json
import shutil
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest
from webdriver import CHROMEDRIVER, CHROMIUM, Browser, free_port

from touchwild.pipeline.commands.ui import dagster_argv, ensure_dagster_home, server_env, start, wait_http
from touchwild.pipeline.dvc_run import stop_group

REPO = Path(__file__).resolve().parents[3]
SHOTS = REPO / "reports" / "dagster"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (shutil.which(CHROMIUM) and shutil.which(CHROMEDRIVER)),
        reason="needs Debian's chromium and chromium-driver",
    ),
]


def graphql(url: str, query: str, variables: dict | None = None) -> dict:
    body = json.dumps({"query": query, "variables": variables or {}}).encode()
    request = urllib.request.Request(
        f"{url}/graphql", data=body, headers={"Content-Type": "application/json"}
    )
    answer = json.loads(urllib.request.urlopen(request, timeout=30).read())
    assert "errors" not in answer, answer["errors"]
    return answer["data"]


def wait_for(what: str, probe, timeout_s: float, every_s: float = 1.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = probe()
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


def partition_keys(url: str, asset: str) -> list[str]:
    nodes = graphql(url, "{ assetNodes { assetKey { path } partitionKeys } }")["assetNodes"]
    return next(n["partitionKeys"] for n in nodes if n["assetKey"]["path"] == [asset])


def finished_runs(url: str) -> list[dict]:
    data = graphql(
        url,
        "{ runsOrError { ... on Runs { results { runId status assetSelection { path } "
        "tags { key value } } } } }",
    )
    return [r for r in data["runsOrError"]["results"] if r["status"] in ("SUCCESS", "FAILURE", "CANCELED")]


@dataclass(frozen=True)
class Scenario:
    """What the browser does on one project: which stage it launches, what it expects to see."""

    stage: str
    assets: tuple[str, ...]
    metadata: tuple[str, ...]  # words on the stage's partition page after the run
    figure: str | None  # a figure file named in the metadata's markdown


SCENARIOS = {
    "toy": Scenario(
        "decode",
        ("decode", "dataset", "summary"),
        ("metrics/decode.sessions", "metrics/session.codes", "rows/decode"),
        "s01_fit.png",
    ),
    "real": Scenario(
        "qr_decode",
        ("sim_record", "qr_decode", "align", "dataset", "sync_report"),
        ("metrics/qr_decode.demos", "metrics/session.demos"),  # qr_decode writes no tables: no row count
        None,
    ),
}


@pytest.fixture(params=sorted(SCENARIOS))
def project(request, tmp_path) -> tuple[str, Path]:
    """The toy project, or a copy of this repository with two recorded mini sessions."""
    if request.param == "toy":
        return "toy", request.getfixturevalue("toy_project")
    request.getfixturevalue("monkeypatch").setenv("TOUCHWILD_MLFLOW", "0")
    root = tmp_path / "checkout"
    shutil.copytree(request.getfixturevalue("recorded_checkout"), root, symlinks=True)
    return "real", root


@pytest.fixture
def dagster_ui(project, tmp_path):
    """`dagster dev` (webserver + daemon) on a free loopback port, a fresh DAGSTER_HOME."""
    port = free_port()
    home = ensure_dagster_home(tmp_path / "dagster_home", project[1])
    server = start(
        dagster_argv(home, port),
        project[1],
        server_env(project[1], home, free_port()),
        log=tmp_path / "dagster.log",
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_http(f"{url}/server_info", server, 240)
        yield url
    finally:
        stop_group(server)
        print((tmp_path / "dagster.log").read_text()[-3000:])


def test_materialize_from_the_ui(dagster_ui, project, tmp_path):
    url, (name, root) = dagster_ui, project
    plan, shots = SCENARIOS[name], SHOTS / name
    stage = plan.stage
    sessions = wait_for("the sensor to add the session partitions", lambda: partition_keys(url, stage), 120)
    assert len(sessions) == (2 if name == "toy" else 3)  # the real checkout: every planned mini session
    with Browser(tmp_path / "chromium_profile", tmp_path / "chromedriver.log") as browser:
        browser.open(f"{url}/asset-groups")
        browser.wait_text(list(plan.assets))
        time.sleep(3)  # node details (partitions, checks) load after the names; a zoomed-out graph hides them
        with contextlib.suppress(AssertionError):
            browser.click_text("Skip", timeout_s=5)  # the first-visit newsletter dialog
        browser.screenshot(shots / "asset_graph.png")

        browser.open(f"{url}/assets/{stage}?view=partitions")
        browser.wait_text([*sessions, f"Missing ({len(sessions)})"])
        browser.click_text("Materialize…")
        dialog = wait_for(
            "the launch dialog",
            lambda: next(
                (t for t in [browser.text()] if "Are you sure?" in t or "Launch runs to materialize" in t),
                None,
            ),
            30,
        )
        if "Are you sure?" in dialog:  # upstream sim_record was run by DVC, not through Dagster
            browser.click_text("Confirm")
        browser.wait_text(
            [f"Launch runs to materialize {stage}", "Backfills all partitions in a single run."]
        )
        browser.click_text("All")
        browser.click_text("Launch backfill")

        (run,) = wait_for("the backfill's run to finish", lambda: finished_runs(url), 400, every_s=2)
        assert run["status"] == "SUCCESS", run
        assert run["assetSelection"] == [{"path": [stage]}]
        browser.open(f"{url}/assets/{stage}?view=partitions")
        browser.wait_text([f"Materialized ({len(sessions)})"], timeout_s=60)
        browser.click_text(sessions[0], tag="*")
        browser.wait_text(list(plan.metadata), timeout_s=60)
        browser.screenshot(shots / "partition.png")
        if plan.figure:  # the figures' preview: inline, or behind a toggle where the markdown is long
            with contextlib.suppress(AssertionError):
                browser.click_text("[Show Markdown]", tag="*", timeout_s=10)
            browser.wait_text([plan.figure])
            time.sleep(1)  # the dialog fades in
            browser.screenshot(shots / "figures.png")
        browser.open(f"{url}/runs/{run['runId']}")
        browser.wait_text([f"Running stage '{stage}'"], timeout_s=60)  # DVC's own output in the run log
        browser.screenshot(shots / "run.png")
        browser.open(f"{url}/asset-groups")
        browser.wait_text(list(plan.assets))
        time.sleep(3)
        browser.screenshot(shots / "asset_graph_materialized.png")
    assert (root / "dvc.lock").is_file() and stage in (root / "dvc.lock").read_text()
    assert all((shots / n).stat().st_size > 10_000 for n in ("asset_graph.png", "partition.png", "run.png"))


@pytest.mark.parametrize("project", ["toy"], indirect=True)
def test_materialize_all_runs_the_whole_graph_from_one_launch(dagster_ui, project, tmp_path):
    """A new user's one click: "Materialize all" on the asset graph, every partition, one launch."""
    url, (_, root) = dagster_ui, project
    assets = SCENARIOS["toy"].assets
    wait_for("the sensor to add the session partitions", lambda: partition_keys(url, "decode"), 120)
    with Browser(tmp_path / "chromium_profile", tmp_path / "chromedriver.log") as browser:
        browser.open(f"{url}/asset-groups")
        browser.wait_text(list(assets))
        time.sleep(3)
        with contextlib.suppress(AssertionError):
            browser.click_text("Skip", timeout_s=5)
        browser.click_text("Materialize all…")  # the ellipsis: partitioned assets ask which partitions
        with contextlib.suppress(AssertionError):
            browser.click_text("Confirm", timeout_s=5)
        browser.wait_text(["Launch backfill"], timeout_s=30)
        browser.screenshot(SHOTS / "toy" / "materialize_all.png")
        browser.click_text("All")
        browser.click_text("Launch backfill")
        wait_for(
            "every stage in dvc.lock",
            lambda: (
                (root / "dvc.lock").is_file() and all(a in (root / "dvc.lock").read_text() for a in assets)
            ),
            400,
            every_s=2,
        )

    def every_run_finished():
        data = graphql(url, "{ runsOrError { ... on Runs { results { runId status } } } }")
        runs = data["runsOrError"]["results"]
        return runs if runs and all(r["status"] in ("SUCCESS", "FAILURE", "CANCELED") for r in runs) else None

    runs = wait_for("the runs to finish", every_run_finished, 120, every_s=2)
    assert {r["status"] for r in runs} == {"SUCCESS"}, runs
