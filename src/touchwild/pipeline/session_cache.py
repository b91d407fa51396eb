"""Per-session caching for stages that work session by session (qr_decode, align, dataset).

DVC sees one stage with the raw root as its dependency; inside it, each session's output folder
`<out>/<session_id>/` carries a `_done.json` with the fingerprint of everything that made it (the
stage's params and the content of the session's inputs). A session whose fingerprint matches is
not recomputed, so adding one session re-runs only that session's work. A session's folder is
written into a temp folder and renamed when complete, so an interrupted stage never leaves a
folder that looks finished. Sessions run in parallel, one process each.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from tqdm import tqdm

from touchwild.formats.atomic import atomic_dir

DONE_FILE = "_done.json"
_CHUNK = 1 << 20

SessionWork = Callable[[Path, Path], dict]  # (session input dir, temp output dir) -> metrics


@dataclass
class StageReport:
    """What a per-session stage did: metrics per session, and which ran or came from cache."""

    metrics: dict[str, dict] = field(default_factory=dict)
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)


def fingerprint(paths: Iterable[Path], params: dict) -> str:
    """sha256 over the params (as sorted JSON) and each file's relative name and bytes."""
    digest = hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode())
    for path in sorted(Path(p) for p in paths):
        digest.update(path.name.encode())
        with open(path, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def session_files(session_dir: Path) -> list[Path]:
    """Every file a session stage may read: the session folder's files, ground truth excluded."""
    return sorted(p for p in Path(session_dir).iterdir() if p.is_file())


def run_sessions(
    name: str,
    jobs: dict[str, tuple[Path, list[Path]]],
    out_dir: Path,
    params: dict,
    work: SessionWork,
    workers: int | None = None,
) -> StageReport:
    """Run `work` for every session in `jobs` (id -> (input dir, files it reads)) not cached yet.

    Output folders of sessions no longer in `jobs` are removed (and listed in the report). A
    session whose `work` raises is reported in `failed` with the reason; the others go on.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    report = StageReport()
    for stale in sorted(p.name for p in out_dir.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if stale not in jobs:
            shutil.rmtree(out_dir / stale)
            report.removed.append(stale)
    todo: dict[str, tuple[Path, str]] = {}
    for session_id, (session_dir, files) in sorted(jobs.items()):
        key = fingerprint(files, params)
        done = _read_done(out_dir / session_id)
        if done is not None and done["fingerprint"] == key:
            report.cached.append(session_id)
            report.metrics[session_id] = done["metrics"]
        else:
            todo[session_id] = (session_dir, key)
    workers = workers or min(len(todo), os.cpu_count() or 1) or 1
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {sid: pool.submit(_run_one, work, d, out_dir / sid, key) for sid, (d, key) in todo.items()}
        for session_id, future in tqdm(futures.items(), desc=name, unit="session", disable=not futures):
            try:
                report.metrics[session_id] = future.result()
                report.computed.append(session_id)
            except Exception as error:  # one bad session must not stop the others; it is reported
                report.failed[session_id] = f"{type(error).__name__}: {error}"
    return report


def _run_one(work: SessionWork, session_dir: Path, target: Path, key: str) -> dict:
    with atomic_dir(target) as tmp:
        metrics = work(session_dir, tmp)
        (tmp / DONE_FILE).write_text(json.dumps({"fingerprint": key, "metrics": metrics}, indent=1, sort_keys=True))
    return metrics


def _read_done(folder: Path) -> dict | None:
    try:
        return json.loads((folder / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
