"""`touchwild ui`: the Dagster webserver (with its daemon) and the MLflow UI, on 127.0.0.1.

Dagster keeps its state in `<repo>/.dagster_home/` (created, with a dagster.yaml, on first use),
so a fresh clone needs no setup. Both servers start in their own process groups with default
signal handlers and stop together on Ctrl-C. They print warnings and errors only: no access logs,
no per-tick daemon lines, no deprecation notices of the servers' own code.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import click

from touchwild.pipeline.dvc_run import child_env, reset_signals, stop_group

HOST = "127.0.0.1"
LOG_LEVEL = "warning"
# Notices about the servers' own code, not the user's: `dagster dev` (the location is a dg project,
# `dg dev` runs it too) and MLflow's use of starlette's WSGI middleware. Message prefixes (-W syntax).
QUIET_WARNINGS = (
    "ignore:Function `dev_command` is superseded",
    "ignore:starlette.middleware.wsgi is deprecated",
)
DAGSTER_YAML = """\
# Written by `touchwild ui` (see docs/dagster.md); edit freely, it is not overwritten.
concurrency:
  pools:
    default_limit: 1  # the "dvc" pool: DVC runs one stage per repository at a time
  runs:
    max_concurrent_runs: 4
telemetry:
  enabled: false
nux:
  enabled: false  # no "Join the Dagster community" sign-up dialog over the first page
"""


WORKSPACE_YAML = """\
# Written by `touchwild ui` on every start: the code location, whatever the current folder.
load_from:
  - python_module:
      module_name: touchwild.pipeline.definitions
      location_name: touchwild
      working_directory: {root}
"""


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def ensure_dagster_home(home: Path, root: Path) -> Path:
    """`home` with a dagster.yaml (written only when missing) and a workspace.yaml naming the code
    location `touchwild` with `root` as working directory (rewritten each time)."""
    home.mkdir(parents=True, exist_ok=True)
    if not (home / "dagster.yaml").exists():
        _write(home / "dagster.yaml", DAGSTER_YAML)
    _write(home / "workspace.yaml", WORKSPACE_YAML.format(root=json.dumps(str(root))))
    return home


def dagster_argv(home: Path, port: int) -> list[str]:
    """`dagster dev` (webserver + daemon) on the workspace that `ensure_dagster_home` wrote."""
    return [
        str(Path(sys.executable).parent / "dagster"),
        "dev",
        "-h",
        HOST,
        "-p",
        str(port),
        "-w",
        str(home / "workspace.yaml"),
        "--log-level",
        LOG_LEVEL,
    ]


def mlflow_argv(root: Path, port: int) -> list[str]:
    from touchwild.pipeline.tracking import tracking_uri

    return [
        str(Path(sys.executable).parent / "mlflow"),
        "ui",
        "--host",
        HOST,
        "--port",
        str(port),
        "--backend-store-uri",
        tracking_uri(root),
        "--default-artifact-root",
        (root / "mlruns").as_uri(),
        "--workers",
        "1",
        "--uvicorn-opts",
        f"--no-access-log --log-level {LOG_LEVEL}",
    ]


def mlflow_page(root: Path, ui: str) -> str:
    """The address of the touchwild experiment's runs table (the experiment made if missing, so a
    fresh clone's first visit lands there too, not on MLflow's GenAI onboarding)."""
    from mlflow import MlflowClient

    from touchwild.pipeline.tracking import experiment_id, tracking_uri, ui_address

    return ui_address(ui, experiment_id(MlflowClient(tracking_uri(root)), root))


def server_env(root: Path, dagster_home: Path, mlflow_port: int) -> dict[str, str]:
    env = child_env()
    env.update(
        DAGSTER_HOME=str(dagster_home),
        TOUCHWILD_DVC_ROOT=str(root),
        TOUCHWILD_MLFLOW_UI=f"http://{HOST}:{mlflow_port}",
        MLFLOW_LOGGING_LEVEL=LOG_LEVEL.upper(),
        PYTHONWARNINGS=",".join(filter(None, [env.get("PYTHONWARNINGS"), *QUIET_WARNINGS])),
    )
    return env


def start(argv: list[str], cwd: Path, env: dict[str, str], log: Path | None = None) -> subprocess.Popen:
    """Start a server in its own process group, default signal handlers, output to `log` if given."""
    # the child keeps its own copy of the descriptor; ours is closed once Popen returns
    with open(log, "ab") if log else contextlib.nullcontext() as out:
        return subprocess.Popen(
            argv,
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT if out else None,
            start_new_session=True,
            preexec_fn=reset_signals,
        )


def wait_http(url: str, proc: subprocess.Popen, timeout_s: float) -> None:
    """Wait until `url` answers; raise if `proc` exits or `timeout_s` passes first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise click.ClickException(
                f"{' '.join(proc.args[:2])} exited with {proc.returncode} before {url} answered"
            )
        try:
            urllib.request.urlopen(url, timeout=2).close()
            return
        except (urllib.error.URLError, OSError):
            time.sleep(0.5)
    raise click.ClickException(
        f"{url} did not answer within {timeout_s:.0f} s; see the server's output above"
    )


@click.command("ui")
@click.option(
    "--root",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="The DVC project (default: the repository around the current folder).",
)
@click.option("--dagster-port", default=3000, show_default=True)
@click.option("--mlflow-port", default=5000, show_default=True)
@click.option("--startup-timeout-s", default=180.0, show_default=True)
def ui(root: Path | None, dagster_port: int, mlflow_port: int, startup_timeout_s: float) -> None:
    """Start the Dagster UI and the MLflow UI on 127.0.0.1 and print their addresses."""
    from touchwild.pipeline.tracking import repo_root

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # so `finally` stops the servers
    root = (root or repo_root()).resolve()
    home = ensure_dagster_home(root / ".dagster_home", root)
    env = server_env(root, home, mlflow_port)
    dagster_url, mlflow_url = f"http://{HOST}:{dagster_port}", f"http://{HOST}:{mlflow_port}"
    # the experiment is made before the server opens the database
    pages = {"Dagster": dagster_url, "MLflow": mlflow_page(root, mlflow_url)}
    servers = {
        "Dagster": (start(dagster_argv(home, dagster_port), root, env), dagster_url),
        "MLflow": (start(mlflow_argv(root, mlflow_port), root, env), mlflow_url),
    }
    try:
        for name in servers:
            click.echo(f"{name}: {pages[name]}  (starting)")
        for name, (proc, url) in servers.items():
            wait_http(url, proc, startup_timeout_s)
            click.echo(f"{name} ready: {pages[name]}")
        click.echo(f"DAGSTER_HOME={home}; Ctrl-C stops both")
        while all(proc.poll() is None for proc, _ in servers.values()):
            time.sleep(1)
        raise click.ClickException("a server exited; see its output above")
    except KeyboardInterrupt:
        click.echo("stopping")
    finally:  # also on SIGTERM (SystemExit)
        for proc, _ in servers.values():
            stop_group(proc)
