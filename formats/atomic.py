"""Atomic writes: a temp file beside the target, then `os.replace`, so no reader ever sees half.

Temp names are hidden and carry the writer's process id: `.<target name>.<pid>.<random>.tmp`
(and `.<target name>.old` for the moment a folder is swapped). A killed writer leaves them
behind; :func:`clean_stale_temps` removes those whose process is gone (the stages call it on
their output folders at the start of every run).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


@contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """Yield a temp path in the target's folder; on success it replaces `target`."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_prefix(target), suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    tmp_path.chmod(0o666 & ~_umask())  # mkstemp makes 0600; the result should look like any new file
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        tmp_path.unlink(missing_ok=True)


def atomic_write_text(target: Path, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text)


def atomic_write_bytes(target: Path, data: bytes) -> None:
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


@contextmanager
def atomic_dir(target: Path) -> Iterator[Path]:
    """Yield a temp folder beside `target`; on success it replaces `target` whole."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=_prefix(target), suffix=".tmp", dir=target.parent))
    tmp.chmod(0o777 & ~_umask())
    try:
        yield tmp
        if target.exists():
            old = target.with_name(f".{target.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


_TEMP = re.compile(r"\.(?P<name>.+?)(?:\.(?P<pid>[0-9]+))?\.[a-z0-9_]{8}\.tmp")
_OLD = re.compile(r"\.(?P<name>.+)\.old")


def _prefix(target: Path) -> str:
    return f".{target.name}.{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def clean_stale_temps(folder: Path, names: set[str] | None = None) -> list[Path]:
    """Remove the temp files and folders of atomic writes in `folder` whose writer is gone (killed
    mid-write), for targets named in `names` (all when None); returns what it removed.

    A `.<name>.old` left between the two renames of `atomic_dir` goes back to `<name>` when that
    is missing (the previous, complete version), else it is removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed, live = [], set()
    entries = sorted(p for p in folder.iterdir() if p.name.startswith("."))
    for path in entries:
        match = _TEMP.fullmatch(path.name)
        if match is None or (names is not None and match["name"] not in names):
            continue
        if match["pid"] is not None and _alive(int(match["pid"])):
            live.add(match["name"])
            continue
        shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
        removed.append(path)
    for path in entries:
        match = _OLD.fullmatch(path.name)
        if match is None or not path.is_dir() or match["name"] in live:
            continue
        if names is not None and match["name"] not in names:
            continue
        target = folder / match["name"]
        if target.exists():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        else:
            os.replace(path, target)
    return removed
