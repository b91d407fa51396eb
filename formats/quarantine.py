"""A stage's quarantine list for one session: `<out>/<session>/quarantine.json`.

Each entry names the demo (empty for a whole session), the stage, the file and the reason, so a
person can find and fix it, and its kind: "demo" (one demo quarantined), "session" (the whole
session) or "skipped" (a file or folder that is no demo, not read; reported so nothing is lost
silently). One shape on disk, written and read only here:
``{"entries": [{"demo_id": ..., "stage": ..., "path": ..., "reason": ..., "kind": ...}, ...]}``
(a missing `kind` is derived from `demo_id`). The session is the folder's name; the dataset's
quarantine table adds it as `session_id` (:meth:`QuarantineEntry.row`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.session import Rejected, demo_videos, list_session

QUARANTINE_FILE = "quarantine.json"


class QuarantineFormatError(ValueError):
    """A quarantine.json that does not follow the contract."""


@dataclass(frozen=True)
class QuarantineEntry:
    demo_id: str  # "" when the whole session is quarantined (or for a skipped file)
    stage: str
    path: str
    reason: str
    kind: str = ""  # "demo", "session" or "skipped"; "" derives it from demo_id

    def __post_init__(self) -> None:
        if not self.kind:
            object.__setattr__(self, "kind", "demo" if self.demo_id else "session")
        if self.kind not in KINDS:
            raise QuarantineFormatError(f"quarantine kind {self.kind!r}: expected one of {KINDS}")

    @property
    def whole_session(self) -> bool:
        return self.kind == "session"

    def row(self, session_id: str) -> dict:
        """A row of the dataset's quarantine table (`formats.schema.QUARANTINE_SCHEMA`)."""
        return {"session_id": session_id, **asdict(self)}

    @classmethod
    def rejected(cls, item: Rejected, stage: str) -> QuarantineEntry:
        """The entry of a file or folder `formats.session` rejected while listing."""
        return cls(item.demo_id, stage, str(item.path), item.reason, item.kind)


KINDS = ("demo", "session", "skipped")
_KEYS = [f.name for f in fields(QuarantineEntry)]
_REQUIRED = [key for key in _KEYS if key != "kind"]


def write_quarantine(folder: Path, entries: list[QuarantineEntry], keep_order: bool = False) -> None:
    """Write `<folder>/quarantine.json` atomically; entries sorted by demo and stage (a stage's
    units finish in any order) unless `keep_order`."""
    if not keep_order:
        entries = sorted(entries, key=lambda e: (e.demo_id, e.stage))
    document = {"entries": [asdict(e) for e in entries]}
    atomic_write_text(Path(folder) / QUARANTINE_FILE, json.dumps(document, indent=1) + "\n")


def read_quarantine(folder: Path) -> list[QuarantineEntry]:
    """The entries of `<folder>/quarantine.json`; [] when the file is absent."""
    path = Path(folder) / QUARANTINE_FILE
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        return []
    except ValueError as error:
        raise QuarantineFormatError(
            f"{path}: not valid JSON ({error}); re-run the stage that wrote it"
        ) from error
    entries = document.get("entries") if isinstance(document, dict) else None
    if not isinstance(entries, list) or not all(_is_entry(e) for e in entries):
        shape = '{"entries": [{' + ", ".join(_KEYS) + "} strings, ...]}"
        raise QuarantineFormatError(f"{path}: expected {shape}; re-run the stage that wrote it")
    return [QuarantineEntry(**{key: e[key] for key in _KEYS if key in e}) for e in entries]


def _is_entry(entry: object) -> bool:
    return (
        isinstance(entry, dict)
        and all(isinstance(entry.get(key), str) for key in _REQUIRED)
        and entry.get("kind", "") in ("", *KINDS)
    )


def whole_session(
    session_dir: Path, stage: str, path: Path, reason: str, skip: set[str] = frozenset()
) -> list[QuarantineEntry]:
    """One entry per demo video of a session that cannot be used at all (or one for the session)."""
    demos = [v.stem for v in demo_videos(session_dir) if v.stem not in skip]
    if not demos and not skip:
        demos = [""]
    return [QuarantineEntry(d, stage, str(path), reason) for d in demos]


def listing_entries(session_dir: Path, stage: str) -> list[QuarantineEntry]:
    """Entries for the files of a session folder that are not usable demos
    (`formats.session.list_session`): bad or clashing video names, files that are not videos."""
    return [QuarantineEntry.rejected(item, stage) for item in list_session(session_dir).rejected]
