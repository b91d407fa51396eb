"""A stage's per-session quarantine list: `<out>/<session>/quarantine.json`.

Each entry names the demo (empty for a whole session without videos), the stage, the file and
the reason, so a person can find and fix it; the dataset stage collects them into its table.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.session import demo_videos

QUARANTINE_FILE = "quarantine.json"


@dataclass(frozen=True)
class QuarantineEntry:
    demo_id: str
    stage: str
    path: str
    reason: str


def write_quarantine(folder: Path, entries: list[QuarantineEntry]) -> None:
    entries = sorted(entries, key=lambda e: (e.demo_id, e.stage))
    atomic_write_text(Path(folder) / QUARANTINE_FILE, json.dumps({"entries": [asdict(e) for e in entries]}, indent=1) + "\n")


def whole_session(session_dir: Path, stage: str, path: Path, reason: str, skip: set[str] = frozenset()) -> list[QuarantineEntry]:
    """One entry per demo video of a session that cannot be used at all (or one for the session)."""
    demos = [v.stem for v in demo_videos(session_dir) if v.stem not in skip]
    if not demos and not skip:
        demos = [""]
    return [QuarantineEntry(d, stage, str(path), reason) for d in demos]
