"""The dataset's tables and folder: episodes, quarantine, calibration, and the hive-partitioned samples.

`assemble` builds `<out>/dataset/` from the per-session cache folders of the sessions now in
the raw root (so the tables always match the raw root), inside a temp folder renamed when
complete. Samples files are hard links to the cache's, so assembling copies no image data.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from urllib.parse import quote

import pyarrow as pa
import pyarrow.parquet as pq

from touchwild.formats.atomic import atomic_dir
from touchwild.formats.dataset import EPISODES_TABLE, INPUT_FINGERPRINT_KEY, QUARANTINE_TABLE
from touchwild.formats.quarantine import read_quarantine
from touchwild.formats.schema import EPISODES_SCHEMA, QUARANTINE_SCHEMA, SAMPLES_SCHEMA, check_schema
from touchwild.formats.session import check_id
from touchwild.pipeline.dataset.calibration import merge_sensor_records
from touchwild.pipeline.dataset.session import CALIBRATION_FILE, EPISODES_FILE, samples_file

SAMPLES_DIR = "samples"
CALIBRATION_DIR = "calibration"

EPISODES_EXTRA = pa.schema(
    [
        ("file", pa.string()),  # the demo's samples file, relative to the dataset folder
        ("qr_drift_ppm", pa.float64()),
        ("pad_residual_p99_ms_left", pa.float64()),
        ("pad_residual_p99_ms_right", pa.float64()),
        ("pair_rows", pa.int32()),
        ("rows_in_lead_in", pa.int32()),  # left out on purpose: the QR lead-in (dataset.skip_lead_in)
        ("rows_without_frame", pa.int32()),
        ("rows_without_tactile", pa.int32()),
        ("samples_without_pose", pa.int32()),
        ("trajectory_rows_dropped", pa.int32()),  # malformed rows of trajectory.csv for this demo
        ("duration_s", pa.float64()),
    ]
)
EPISODES_FULL = pa.schema(list(EPISODES_SCHEMA) + list(EPISODES_EXTRA))


def samples_path(task: str, session_id: str, demo_id: str) -> str:
    """`samples/task=<task>/<session>__<demo>.parquet`; the task is URI-escaped as hive expects."""
    return f"{SAMPLES_DIR}/task={quote(task, safe='')}/{session_id}__{demo_id}.parquet"


def episodes_table(rows: list[dict]) -> pa.Table:
    rows = sorted(rows, key=lambda r: (r["session_id"], r["demo_id"]))
    return pa.Table.from_pylist(
        [{name: r.get(name) for name in EPISODES_FULL.names} for r in rows], schema=EPISODES_FULL
    )


def quarantine_table(rows: list[dict]) -> pa.Table:
    rows = sorted(rows, key=lambda r: (r["session_id"], r["demo_id"], r["stage"]))
    return pa.Table.from_pylist(
        [{name: r.get(name) for name in QUARANTINE_SCHEMA.names} for r in rows], schema=QUARANTINE_SCHEMA
    )


def collect(
    cache_dir: Path, session_ids: list[str], failed: dict[str, str], upstream_quarantine
) -> tuple[list, list, list]:
    """(episode rows, quarantine rows, calibration records) over the current sessions' cache folders.

    A session whose dataset work failed contributes a session-level quarantine entry with the
    error, plus what qr_decode and align said about it (`upstream_quarantine(session_id)`, a list
    of `QuarantineEntry`).
    """
    episodes, quarantine, calibration = [], [], []
    for session_id in session_ids:
        if session_id in failed:
            quarantine += [e.row(session_id) for e in upstream_quarantine(session_id)]
            quarantine.append(
                {
                    "session_id": session_id,
                    "demo_id": "",
                    "stage": "dataset",
                    "path": str(cache_dir / session_id),
                    "reason": failed[session_id],
                    "kind": "session",
                }
            )
            continue
        folder = cache_dir / session_id
        episodes += json.loads((folder / EPISODES_FILE).read_text())
        quarantine += [e.row(session_id) for e in read_quarantine(folder)]
        calibration += json.loads((folder / CALIBRATION_FILE).read_text())
    for row in episodes:
        row["file"] = samples_path(row["task"], row["session_id"], row["demo_id"])
    return episodes, quarantine, calibration


def assemble(
    target: Path,
    cache_dir: Path,
    episodes: list[dict],
    quarantine: list[dict],
    calibration: list[dict],
    card: str,
    input_fingerprint: str = "",
) -> None:
    """Write the whole dataset folder atomically; `input_fingerprint` goes into episodes.parquet's
    metadata (`formats.dataset.INPUT_FINGERPRINT_KEY`)."""
    with atomic_dir(target) as tmp:
        for row in episodes:
            source = cache_dir / row["session_id"] / samples_file(row["demo_id"])
            check_schema(pq.read_schema(source).empty_table(), SAMPLES_SCHEMA, source)
            _link(source, tmp / row["file"])
        table = check_schema(episodes_table(episodes), EPISODES_SCHEMA, target / EPISODES_TABLE)
        metadata = {**(table.schema.metadata or {}), INPUT_FINGERPRINT_KEY: input_fingerprint.encode()}
        pq.write_table(table.replace_schema_metadata(metadata), tmp / EPISODES_TABLE)
        pq.write_table(
            check_schema(quarantine_table(quarantine), QUARANTINE_SCHEMA, target / QUARANTINE_TABLE),
            tmp / QUARANTINE_TABLE,
        )
        (tmp / CALIBRATION_DIR).mkdir()
        for sensor_id, doc in merge_sensor_records(calibration).items():
            (tmp / CALIBRATION_DIR / f"{check_id(sensor_id, 'sensor id')}.json").write_text(json.dumps(doc))
        (tmp / "README.md").write_text(card)


def _link(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)
    except OSError:  # another filesystem, or links not allowed: copy
        shutil.copy2(source, target)
