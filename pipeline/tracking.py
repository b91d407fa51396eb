"""MLflow: one run per stage run, tagged with the stage, the git commit and the input data hashes.

Tags: `stage` (the DVC stage name), `git_commit` (HEAD, `-dirty` when tracked files changed),
`input_hash.<name>` (sha256 of each input's content).

    with stage_run("qr_decode", params=params, inputs=[raw_dir]) as run:
        ...
        run.log_metrics({"codes_read": 12, "sessions": {"s1": {"residual_p99_ms": 0.8}}})
        run.log_figure(path)

Tracking URI: `MLFLOW_TRACKING_URI` if set, else `sqlite:///<repo root>/mlflow.db`; artifacts
go to `<repo root>/mlruns/`. `TOUCHWILD_MLFLOW=0` turns tracking off. Tracking never fails a
stage: if MLflow cannot be used, one warning is printed and the run's calls do nothing.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import subprocess
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

EXPERIMENT = "touchwild"
# MLflow 3 opens an experiment without this tag in its GenAI view (traces, evaluation runs);
# the stages log training-style runs, so the UI should open on the runs table.
EXPERIMENT_KIND = {"mlflow.experimentKind": "custom_model_development"}
# MLflow 3.18's UI picks its view from the address (else the browser's stored choice, else GenAI),
# on experiment and run pages alike; every address we print or link names the runs view.
RUNS_VIEW = "workflowType=machine_learning"
_CHUNK = 1 << 20
_warned = False


def repo_root(start: Path | None = None) -> Path:
    """The nearest folder at or above `start` (default: cwd) holding dvc.yaml or .git; else cwd."""
    start = Path(start or Path.cwd()).resolve()
    for folder in (start, *start.parents):
        if (folder / "dvc.yaml").is_file() or (folder / ".git").exists():
            return folder
    return start


def tracking_uri(root: Path) -> str:
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{root / 'mlflow.db'}"


def ui_address(ui: str, experiment_id: str, run_id: str | None = None) -> str:
    """The MLflow UI page of an experiment's runs table, or of one run, in the runs view."""
    page = f"#/experiments/{experiment_id}" + (f"/runs/{run_id}" if run_id else "")
    return f"{ui.rstrip('/')}/{page}?{RUNS_VIEW}"


def experiment_id(client, root: Path) -> str:
    """The id of the touchwild experiment, created (tagged for model development, artifacts in
    `<root>/mlruns/`) if missing."""
    experiment = client.get_experiment_by_name(EXPERIMENT)
    if experiment is None:
        return client.create_experiment(
            EXPERIMENT, artifact_location=(root / "mlruns").as_uri(), tags=EXPERIMENT_KIND
        )
    if experiment.tags.get("mlflow.experimentKind") is None:
        client.set_experiment_tag(experiment.experiment_id, *next(iter(EXPERIMENT_KIND.items())))
    return experiment.experiment_id


def git_commit(root: Path) -> str:
    """HEAD's hash, with `-dirty` when tracked files changed; "unknown" outside git."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        return head + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def tree_hash(path: Path) -> str:
    """sha256 over every file under `path` (relative name and bytes), or of the file itself."""
    path = Path(path)
    digest = hashlib.sha256()
    files = (
        sorted(p for p in path.rglob("*") if p.is_file())
        if path.is_dir()
        else [path]
        if path.is_file()
        else []
    )
    for file in files:
        digest.update(file.relative_to(path).as_posix().encode() if path.is_dir() else file.name.encode())
        with open(file, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def flatten(data: dict, prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> {"a.b.c": value}."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def _key(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_\-. /]", "_", name)[:250]


class StageRun:
    """Logging calls for one stage run; each does nothing once MLflow has failed."""

    def __init__(self, stage: str, client=None, run_id: str | None = None):
        self.stage = stage
        self._client = client
        self.run_id = run_id

    @property
    def active(self) -> bool:
        return self._client is not None

    def log_params(self, params: dict) -> None:
        if not self.active:
            return  # importing mlflow.entities alone costs ~1.7 s
        from mlflow.entities import Param

        items = [Param(_key(k), str(v)[:6000]) for k, v in flatten(params).items()]
        self._call(
            lambda: [
                self._client.log_batch(self.run_id, params=items[i : i + 100])
                for i in range(0, len(items), 100)
            ]
        )

    def log_metrics(self, metrics: dict, step: int = 0) -> None:
        """Every finite number in (nested) `metrics`; booleans count as 0/1."""
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(_key(k), float(v), now, step)
            for k, v in flatten(metrics).items()
            if isinstance(v, (int, float)) and math.isfinite(float(v))
        ]
        self._call(
            lambda: [
                self._client.log_batch(self.run_id, metrics=items[i : i + 1000])
                for i in range(0, len(items), 1000)
            ]
        )

    def set_tags(self, tags: dict[str, str]) -> None:
        self._call(
            lambda: [self._client.set_tag(self.run_id, _key(k), str(v)[:5000]) for k, v in tags.items()]
        )

    def tag_input(self, name: str, digest: str) -> None:
        """Record an input's data hash, e.g. one the stage computed anyway (session fingerprints)."""
        self.set_tags({f"input_hash.{name}": digest})

    def log_figure(self, path: Path) -> None:
        self.log_artifact(path, "figures")

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        if Path(path).exists():
            self._call(lambda: self._client.log_artifact(self.run_id, str(path), artifact_path))

    def log_json(self, name: str, data: dict | list) -> None:
        """`data` as the artifact `name` (e.g. "clock_fits.json"), written through a temp folder."""
        if not self.active:
            return
        import json
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / name
            path.write_text(json.dumps(data, indent=1, sort_keys=True, default=str) + "\n")
            self.log_artifact(path)

    def _call(self, action) -> None:
        if self._client is None:
            return
        try:
            action()
        except Exception as error:  # tracking must never fail the stage
            _warn(error)
            self._client = None


@contextmanager
def stage_run(stage: str, params: dict | None = None, inputs: Sequence[Path] = ()) -> Iterator[StageRun]:
    """One MLflow run around a stage; status FAILED if the body raises (the error propagates)."""
    run = _start(stage, params or {}, inputs)
    status = "FAILED"
    try:
        yield run
        status = "FINISHED"
    finally:
        run._call(lambda: run._client.set_terminated(run.run_id, status))


def _start(stage: str, params: dict, inputs: Sequence[Path]) -> StageRun:
    if os.environ.get("TOUCHWILD_MLFLOW", "1") == "0":
        return StageRun(stage)
    root = repo_root()
    try:
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri(root))
        experiment = experiment_id(client, root)
        commit = git_commit(root)
        tags = {"stage": stage, "git_commit": commit, "mlflow.source.git.commit": commit}
        tags.update({f"input_hash.{Path(p).name or p}": tree_hash(Path(p)) for p in inputs})
        created = client.create_run(experiment, run_name=stage, tags=tags)
    except Exception as error:
        _warn(error)
        return StageRun(stage)
    run = StageRun(stage, client, created.info.run_id)
    run.log_params(params)
    return run


def _warn(error: Exception) -> None:
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(
            f"MLflow tracking is off for this process ({type(error).__name__}: {error}); the stage goes on",
            stacklevel=3,
        )
