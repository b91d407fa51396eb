"""Per-session caching for stages that work session by session (qr_decode, align, dataset).

DVC sees one stage with the raw root as its dependency; inside it, each session's output folder
`<out>/<session_id>/` carries a `_done.json` with the fingerprint of everything that made it (the
stage's params and the content of the session's inputs). A session whose fingerprint matches is
not recomputed, so adding one session re-runs only that session's work. A session's folder is
written into a temp folder and renamed when complete, so an interrupted stage never leaves a
folder that looks finished.

Work runs in a process pool. A plain `work(session_dir, tmp) -> metrics` runs one process per
session; a :class:`SplitWork` (``units`` / ``unit`` / ``finish``) runs one process per unit
(a demo), so a session with many demos keeps every core busy. Workers are forked (no imports to
repeat): native thread pools of the calling process do not exist in them, so OpenCV's is cut to
one thread first, and `formats.video` converts frames with a reformatter of each stream's own
(a worker that reused swscale state inherited with its threads hung).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

from tqdm import tqdm

from touchwild.formats.atomic import atomic_dir, clean_stale_temps

DONE_FILE = "_done.json"
_CHUNK = 1 << 20

SessionWork = Callable[[Path, Path], dict]  # (session input dir, temp output dir) -> metrics


@runtime_checkable
class SplitWork(Protocol):
    """A session's work split into units (its demos), each run in its own process.

    `units` runs first (in a worker; it may write shared files into `tmp`, e.g. a calibration),
    then `unit` once per unit in parallel, then `finish` with each unit's metrics, or its error
    text for units that raised, and returns the session's metrics. All three must be picklable.
    """

    def units(self, session_dir: Path, tmp: Path) -> list[str]: ...

    def unit(self, session_dir: Path, tmp: Path, unit: str) -> dict: ...

    def finish(
        self, session_dir: Path, tmp: Path, results: dict[str, dict], errors: dict[str, str]
    ) -> dict: ...


@dataclass
class StageReport:
    """What a per-session stage did: metrics per session, and which ran or came from cache."""

    metrics: dict[str, dict] = field(default_factory=dict)
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    fingerprints: dict[str, str] = field(default_factory=dict)  # session id -> input fingerprint


def fingerprint(paths: Iterable[Path], params: dict) -> str:
    """sha256 over the params (as sorted JSON) and each file's name and bytes, in the order given.

    Only names and contents count, never where the folders are: the callers list a session's
    files in a fixed order (sorting by full path would order a raw root and an output folder
    differently in another place, and a copied output folder would look changed).
    """
    digest = hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode())
    for path in map(Path, paths):
        digest.update(f"\0{path.name}\0{path.stat().st_size}\0".encode())
        with open(path, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def source_fingerprint(*modules: str) -> str:
    """sha256 of the source of the named modules or packages (every .py below a package).

    Put it in a stage's fingerprint params, so that changed code recomputes cached sessions
    (DVC reruns the stage because its code is a dependency; this makes the cache follow).
    """
    import importlib.util

    files: list[Path] = []
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ModuleNotFoundError(f"{name}: no such module to fingerprint")
        origin = Path(spec.origin)
        files += sorted(origin.parent.rglob("*.py")) if origin.name == "__init__.py" else [origin]
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_key(params, code: tuple[str, ...]) -> dict:
    """A stage's per-session fingerprint params: the params that change its outputs (the process
    count does not) and the source of the modules `code` that compute them, so that changed code
    recomputes cached sessions."""
    return {**params.model_dump(exclude={"workers"}), "code": source_fingerprint(*code)}


def session_totals(report: StageReport, keys: tuple[str, ...]) -> dict:
    """A per-session stage's headline: its sessions, the sum of each of `keys` over them, and how
    many failed (each session's own metrics go to `demo_rows`)."""
    totals = {k: sum(int(m.get(k) or 0) for m in report.metrics.values()) for k in keys}
    return {"sessions": len(report.fingerprints), **totals, "sessions_failed": len(report.failed)}


def demo_rows(report: StageReport) -> list[dict]:
    """One row per demo (`episode` = session/demo, then the demo's `per_demo` metrics) and one per
    failed session (`episode` = session/, its `error`): a per-session stage's plots CSV."""
    rows = [
        {"episode": f"{sid}/{demo}", **values}
        for sid, metrics in sorted(report.metrics.items())
        for demo, values in sorted(metrics.get("per_demo", {}).items())
    ]
    return rows + [{"episode": f"{sid}/", "error": error} for sid, error in sorted(report.failed.items())]


def session_files(session_dir: Path) -> list[Path]:
    """Every file a session stage may read: the session folder's files, ground truth excluded."""
    return sorted(p for p in Path(session_dir).iterdir() if p.is_file())


def run_sessions(
    name: str,
    jobs: dict[str, tuple[Path, list[Path]]],
    out_dir: Path,
    params: dict,
    work: SessionWork | SplitWork,
    workers: int | None = None,
) -> StageReport:
    """Run `work` for every session in `jobs` (id -> (input dir, files it reads)) not cached yet.

    Output folders of sessions no longer in `jobs` are removed (and listed in the report). A
    session whose work raises is reported in `failed` with the reason; the others go on.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(out_dir)  # temp folders of a run that was killed
    report = StageReport()
    for stale in sorted(p.name for p in out_dir.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if stale not in jobs:
            shutil.rmtree(out_dir / stale)
            report.removed.append(stale)
    todo: dict[str, tuple[Path, str]] = {}
    for session_id, (session_dir, files) in sorted(jobs.items()):
        key = fingerprint(files, params)
        report.fingerprints[session_id] = key
        done = _read_done(out_dir / session_id)
        if done is not None and done["fingerprint"] == key:
            report.cached.append(session_id)
            report.metrics[session_id] = done["metrics"]
        else:
            todo[session_id] = (session_dir, key)
    workers = workers or min(max(len(todo), 1), os.cpu_count() or 1)
    if not todo:
        return report
    _import_pandas_shim()
    pool = ProcessPoolExecutor(max_workers=workers, initializer=exit_with_parent, initargs=(os.getpid(),))
    with _one_opencv_thread(), pool:
        if isinstance(work, SplitWork):
            _run_split(name, pool, work, todo, out_dir, report)
        else:
            _run_whole(name, pool, work, todo, out_dir, report)
    return report


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def exit_with_parent(parent_pid: int) -> None:
    """Pool initializer: end this worker when the process that started it dies (a SIGKILL of the
    stage leaves no worker blocked forever). Linux: the kernel sends SIGKILL on the parent's death
    (prctl PR_SET_PDEATHSIG); elsewhere a daemon thread polls the parent id once a second."""
    import ctypes
    import signal
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != parent_pid:  # the parent died before prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _import_pandas_shim() -> None:
    """pyarrow imports pandas the first time it builds or converts an array (~0.4 s of CPU);
    done here once, the forked workers inherit it instead of each paying for it."""
    import pyarrow as pa

    pa.array([0]).to_numpy()


@contextmanager
def _one_opencv_thread() -> Iterator[None]:
    """One OpenCV thread in the workers: the pool already runs one process per core, and OpenCV's
    thread pool on top (resize, colour conversion) only oversubscribes them. Set in this process
    before the workers fork (setting it inside a forked worker can hang on the parent's pool
    threads, which do not exist there), restored afterwards."""
    import cv2

    previous = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


def _run_whole(name, pool, work, todo, out_dir, report) -> None:
    futures = {sid: pool.submit(_run_one, work, d, out_dir / sid, key) for sid, (d, key) in todo.items()}
    for session_id, future in tqdm(futures.items(), desc=name, unit="session"):
        try:
            report.metrics[session_id] = future.result()
            report.computed.append(session_id)
        except Exception as error:  # one bad session must not stop the others; it is reported
            report.failed[session_id] = f"{type(error).__name__}: {error}"


@dataclass
class _Pending:
    """One session in flight: its temp folder (an open atomic_dir) and what its units returned."""

    session_dir: Path
    key: str
    folder: object  # the atomic_dir context manager, entered
    tmp: Path
    waiting: int = 0
    results: dict[str, dict] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)


def _run_split(name, pool, work: SplitWork, todo, out_dir: Path, report: StageReport) -> None:
    """Plan every session, run all their units on one pool, finish each session as it completes."""
    pending: dict[str, _Pending] = {}
    running: dict[Future, tuple[str, str | None]] = {}  # future -> (session id, unit or None for planning)
    for session_id, (session_dir, key) in todo.items():
        folder = atomic_dir(out_dir / session_id)
        tmp = folder.__enter__()
        pending[session_id] = _Pending(session_dir, key, folder, tmp)
        running[pool.submit(work.units, session_dir, tmp)] = (session_id, None)
    progress = None  # made once the first session's demos are known: a bar of total 0 prints "0unit"
    while running:
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in finished:
            session_id, unit = running.pop(future)
            state = pending.get(session_id)
            if state is None:
                continue
            try:
                value = future.result()
            except Exception as error:
                if unit is None:
                    _abandon(session_id, state, error, pending, report)
                    continue
                state.errors[unit] = f"{type(error).__name__}: {error}"
                value = None
            if unit is None:
                units = list(value)
                state.waiting = len(units)
                progress = _more_demos(progress, name, len(units))
                for name_ in units:
                    running[pool.submit(work.unit, state.session_dir, state.tmp, name_)] = (session_id, name_)
            else:
                progress.update(1)
                state.waiting -= 1
                if value is not None:
                    state.results[unit] = value
            if state.waiting == 0:
                _finish(session_id, state, work, pending, report)
    if progress is not None:
        progress.close()


def _more_demos(progress: tqdm | None, name: str, demos: int) -> tqdm | None:
    """The stage's progress bar with `demos` more to do; none until there is a demo to do."""
    if not demos:
        return progress
    if progress is None:
        return tqdm(desc=name, unit="demo", total=demos)
    progress.total += demos
    progress.refresh()
    return progress


def _finish(session_id: str, state: _Pending, work: SplitWork, pending: dict, report: StageReport) -> None:
    try:
        metrics = work.finish(state.session_dir, state.tmp, state.results, state.errors)
        (state.tmp / DONE_FILE).write_text(
            json.dumps({"fingerprint": state.key, "metrics": metrics}, indent=1, sort_keys=True)
        )
    except Exception as error:
        _abandon(session_id, state, error, pending, report)
        return
    state.folder.__exit__(None, None, None)  # renames the temp folder into place
    del pending[session_id]
    report.metrics[session_id] = metrics
    report.computed.append(session_id)


def _abandon(session_id: str, state: _Pending, error: Exception, pending: dict, report: StageReport) -> None:
    state.folder.__exit__(type(error), error, error.__traceback__)  # removes the temp folder
    del pending[session_id]
    report.failed[session_id] = f"{type(error).__name__}: {error}"


def _run_one(work: SessionWork, session_dir: Path, target: Path, key: str) -> dict:
    with atomic_dir(target) as tmp:
        metrics = work(session_dir, tmp)
        (tmp / DONE_FILE).write_text(
            json.dumps({"fingerprint": key, "metrics": metrics}, indent=1, sort_keys=True)
        )
    return metrics


def _read_done(folder: Path) -> dict | None:
    try:
        return json.loads((folder / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
