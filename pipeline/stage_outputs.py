"""What a DVC stage run left behind, read for display: metrics, row counts, figures, its MLflow run.

Plain Python values (no orchestrator types), read from the files the stage declares in `dvc.yaml`,
so any door (Dagster metadata, a report, a test) shows the same numbers.
"""

from __future__ import annotations

import base64
import json
import os
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import pyarrow as pa
import pyarrow.compute
import yaml

from touchwild.pipeline.dvc_graph import DvcStage, rel_posix
from touchwild.pipeline.session_cache import DONE_FILE

FIGURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".svg")
MLFLOW_UI_ENV = "TOUCHWILD_MLFLOW_UI"
DEFAULT_MLFLOW_UI = "http://127.0.0.1:5000"


def flatten(tree: object, prefix: str = "") -> dict[str, object]:
    """Nested dicts to {"a.b.c": leaf}; lists of scalars stay as they are."""
    if not isinstance(tree, dict):
        return {prefix: tree} if prefix else {}
    flat: dict[str, object] = {}
    for key, value in tree.items():
        flat.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return flat


def read_metrics(stage: DvcStage) -> dict[str, object]:
    """Every number in the stage's metrics files, keyed "<file stem>.<dotted key>"."""
    metrics: dict[str, object] = {}
    for path in stage.metrics:
        if path.is_file():
            loaded = (
                json.loads(path.read_text()) if path.suffix == ".json" else yaml.safe_load(path.read_text())
            )
            metrics.update(flatten(loaded, path.stem))
    return metrics


def metrics_for(stage: DvcStage, sessions: list[str]) -> dict[str, object]:
    """`read_metrics`, without other sessions' entries (keys `<file>.sessions.<id>.…`) where
    `sessions` are named."""

    def wanted(key: str) -> bool:
        parts = key.split(".")
        at = parts.index("sessions") if "sessions" in parts[:-1] else None
        return at is None or parts[at + 1] in sessions

    metrics = read_metrics(stage)
    return {k: v for k, v in metrics.items() if wanted(k)} if sessions else metrics


def session_dir(stage: DvcStage, session_id: str) -> Path | None:
    """The finished output folder of one session (`<out>/<id>/` or `<out>/<cache>/<id>/`), if any;
    plot folders count (a figures stage caches its sessions there)."""
    for out in stage.outs:
        children = [c for c in out.iterdir() if c.is_dir()] if out.is_dir() else []
        for folder in [out / session_id, *(c / session_id for c in children)]:
            if (folder / DONE_FILE).is_file():
                return folder
    return None


def session_metrics(stage: DvcStage, session_id: str) -> dict[str, object]:
    """The metrics the stage recorded for one session in its `_done.json`."""
    folder = session_dir(stage, session_id)
    if folder is None:
        return {}
    return flatten(json.loads((folder / DONE_FILE).read_text()).get("metrics", {}))


@dataclass(frozen=True)
class TableFile:
    """One Parquet file of a table: a `.parquet` file, or a part inside hive folders (`task=x/`)."""

    table: str  # the table folder's or file's name ("samples", "episodes"), or the cache's out name
    path: Path
    partition: dict[str, str]  # hive keys on the way down, e.g. {"task": "pick"}
    session: str | None  # the per-session cache folder it sits in, if any

    def read(self, columns: list[str] | None = None, sessions: set[str] | None = None) -> pa.Table:
        """Its rows (partition columns added), only `sessions`' where it has a session_id column."""
        import pyarrow.parquet as pq

        names = pq.read_schema(self.path).names
        wanted = None if columns is None else [c for c in names if c in columns or c == "session_id"]
        table = pq.read_table(self.path, columns=wanted)  # only the columns asked for: samples hold images
        for key, value in ((k, v) for k, v in self.partition.items() if k not in table.column_names):
            table = table.append_column(key, pa.array([value] * table.num_rows, pa.string()))
        if sessions is not None and "session_id" in table.column_names:
            table = table.filter(
                pa.compute.is_in(table["session_id"], pa.array(sorted(sessions), pa.string()))
            )
        return table.select(columns) if columns else table


def _describe(base: Path, path: Path) -> TableFile:
    parts = path.relative_to(base).parts
    cache = next(
        (i for i in range(len(parts) - 1) if (base.joinpath(*parts[: i + 1]) / DONE_FILE).is_file()), None
    )
    if cache is not None:  # <out>/[...]/<session>/<file>: named after the folder holding the sessions
        return TableFile(parts[cache - 1] if cache else base.name, path, {}, parts[cache])
    hive = [p for p in parts[:-1] if "=" in p]
    partition = dict(unquote(p).split("=", 1) for p in hive)
    first_hive = next((i for i, p in enumerate(parts) if "=" in p), None)
    if first_hive is None:  # a plain file: the table is the file
        return TableFile(path.stem, path, partition, None)
    return TableFile(parts[first_hive - 1] if first_hive else base.name, path, partition, None)


def table_files(folders: list[Path], sessions: set[str] | None = None) -> list[TableFile]:
    """The Parquet files under `folders`; per-session cache folders only where no assembled table
    exists (their content is in it), and only `sessions`' caches where given."""
    files = []
    for base in folders:
        if base.is_file() and base.suffix == ".parquet":
            files.append(TableFile(base.stem, base, {}, None))
        elif base.is_dir():
            files += [_describe(base, p) for p in sorted(base.rglob("*.parquet"))]
    if any(f.session is None for f in files):
        return [f for f in files if f.session is None]
    return [f for f in files if sessions is None or f.session in sessions]


def row_counts(folders: list[Path], sessions: set[str] | None = None) -> dict[str, int]:
    """Rows per table under `folders` (only `sessions`' rows where given)."""
    import pyarrow.parquet as pq

    counts: dict[str, int] = {}
    for file in table_files(folders, sessions):
        names = pq.read_schema(file.path).names
        if sessions is not None and "session_id" in names:
            rows = file.read(["session_id"], sessions).num_rows
        else:
            rows = pq.ParquetFile(file.path).metadata.num_rows
        counts[file.table] = counts.get(file.table, 0) + rows
    return counts


def figures(stage: DvcStage, session_id: str | None = None) -> list[Path]:
    """The stage's plot files (inside its plot folders too); where a session is named, only those
    in its folder (`.../<id>/...`) or named after it (`<id>_fit.png`)."""
    found = []
    for plot in stage.plots:
        candidates = sorted(plot.rglob("*")) if plot.is_dir() else [plot]
        found += [p for p in candidates if p.is_file() and p.suffix.lower() in FIGURE_SUFFIXES]
    if session_id is not None:
        found = [
            p
            for p in found
            if any(
                part == session_id or part.startswith((f"{session_id}_", f"{session_id}."))
                for part in rel_posix(p, stage.wdir).split("/")
            )
        ]
    return found


def preview(stage: DvcStage) -> str | None:
    """The Markdown of the first `preview.md` at the top of one of the stage's output folders."""
    for folder in (*stage.outs, *stage.plots):
        path = folder / "preview.md"
        if path.is_file():
            return path.read_text()
    return None


def thumbnail_data_uri(path: Path, width_px: int = 480) -> str | None:
    """A small JPEG of a raster figure as a data URI (None for vector or unreadable files)."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)  # (H, W, 3) BGR, None if unreadable
    if image is None:
        return None
    scale = min(1.0, width_px / image.shape[1])
    small = cv2.resize(
        image, (round(image.shape[1] * scale), round(image.shape[0] * scale)), interpolation=cv2.INTER_AREA
    )
    ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return "data:image/jpeg;base64," + base64.b64encode(jpeg.tobytes()).decode() if ok else None


def mlflow_run_link(root: Path, stage_name: str) -> str | None:
    """The UI address of the newest MLflow run of `stage_name` (the run that made its current
    outputs: a run DVC skipped as unchanged logs none); None without a tracking store."""
    import mlflow

    from touchwild.pipeline.tracking import EXPERIMENT, tracking_uri, ui_address

    uri = tracking_uri(Path(root))
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).is_file():
        return None
    client = mlflow.MlflowClient(tracking_uri=uri)
    experiment = client.get_experiment_by_name(EXPERIMENT)
    if experiment is None:
        return None
    runs = client.search_runs(
        [experiment.experiment_id],
        filter_string=f"tags.stage = '{stage_name}'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    if not runs:
        return None
    ui = os.environ.get(MLFLOW_UI_ENV, DEFAULT_MLFLOW_UI)
    return ui_address(ui, experiment.experiment_id, runs[0].info.run_id)
