"""`session.yaml` and the layout of one raw session folder.

A session is a folder holding `session.yaml`, one MP4 per demonstration, `tactile_left.csv`,
`tactile_right.csv` and optionally `trajectory.csv` (see DESIGN.md). Validation errors name the
file, the field and the fix.
"""

from __future__ import annotations

import os
import re
from collections import defaultdict
from collections.abc import Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from touchwild.formats.atomic import atomic_write_text

SESSION_FILE = "session.yaml"
PAD_FILES = {"left": "tactile_left.csv", "right": "tactile_right.csv"}
TRAJECTORY_FILE = "trajectory.csv"
CAPTURE_LOG_FILE = "capture_log.jsonl"  # the recorder's log (capture/capture_log.py)
GROUND_TRUTH_DIR = "ground_truth"
VIDEO_SUFFIXES = (".mp4", ".mov", ".m4v")  # what cameras write, in any case (GoPro: .MP4)
SESSION_FILES = {SESSION_FILE, TRAJECTORY_FILE, CAPTURE_LOG_FILE, *PAD_FILES.values()}

# Ids that become part of a path (session, demo, sensor, gripper): a letter or digit, then letters,
# digits, ".", "_" or "-"; no "/", no "..", no leading dot or blank (docs/raw_format.md).
ID_PATTERN = r"[A-Za-z0-9][A-Za-z0-9._-]*"
ID_MAX_CHARS = 128
_ID = re.compile(ID_PATTERN)


class SessionFormatError(ValueError):
    """A session folder or `session.yaml` that cannot be used."""


def id_problem(value: str) -> str | None:
    """Why `value` cannot be an id that names files, or None when it can."""
    if not isinstance(value, str) or not _ID.fullmatch(value):
        return (
            f"{value!r} is not a valid id: ids become file and folder names, so they must match "
            f"{ID_PATTERN} (a letter or digit, then letters, digits, '.', '_' or '-')"
        )
    if len(value) > ID_MAX_CHARS:
        return f"{value[:20]!r}... is {len(value)} characters long; an id has at most {ID_MAX_CHARS}"
    return None


def check_id(value: str, what: str) -> str:
    """`value` if it is a valid id, else a SessionFormatError naming `what` it is (e.g. "sensor id")."""
    problem = id_problem(value)
    if problem is not None:
        raise SessionFormatError(f"{what}: {problem}")
    return value


def _valid_id(value: str) -> str:
    problem = id_problem(value)
    if problem is not None:
        raise ValueError(problem)
    return value


Id = Annotated[str, AfterValidator(_valid_id)]


def _non_blank(value: str) -> str:
    if not value.strip():
        raise ValueError("is empty; give it a name (it labels and partitions the dataset)")
    return value


Label = Annotated[str, AfterValidator(_non_blank)]


class Sensors(BaseModel):
    model_config = ConfigDict(extra="forbid")
    left: Id = Field(description="id of the pad on the left finger")
    right: Id = Field(description="id of the pad on the right finger")

    @model_validator(mode="after")
    def _two_pads(self) -> Sensors:
        if self.left.casefold() == self.right.casefold():
            raise ValueError(
                f"left and right are both {self.left!r}; each pad needs its own id (calibration is kept "
                "per sensor id)"
            )
        return self


MAX_DISPLAY_LATENCY_MS = 1000.0  # a screen lights a code within a few frames; more is a typo


class SessionMeta(BaseModel):
    """The contents of `session.yaml`."""

    model_config = ConfigDict(extra="allow")
    session_id: Id
    task: Label
    environment: Label
    gripper: Id
    sensors: Sensors
    qr_display_latency_ms: float = Field(
        0.0,
        ge=0.0,
        le=MAX_DISPLAY_LATENCY_MS,
        allow_inf_nan=False,
        description="mean delay from a code's time to it being lit, 0..1000 ms",
    )
    notes: str = ""
    demo_tasks: dict[str, Label] = Field(
        default_factory=dict, description="per-demo task overrides, by video stem"
    )

    def task_of(self, demo_id: str) -> str:
        return self.demo_tasks.get(demo_id, self.task)


class DuplicateKeyError(yaml.YAMLError):
    """A mapping that gives one key twice (PyYAML would keep the last value silently)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor` may be overridden
                continue
            key, line = self.construct_object(key_node, deep=deep), key_node.start_mark.line + 1
            if isinstance(key, Hashable) and key in seen:
                raise DuplicateKeyError(f"key {key!r} is given twice (lines {seen[key]} and {line})")
            seen[key if isinstance(key, Hashable) else id(key)] = line
        return super().construct_mapping(node, deep)


def _load_yaml(path: Path):
    """The document in `path`; SessionFormatError naming the file when it is no YAML or repeats a key."""
    try:
        return yaml.load(path.read_text(encoding="utf-8-sig"), Loader=_UniqueKeyLoader)
    except DuplicateKeyError as error:
        raise SessionFormatError(f"{path}: {error}; keep one of them") from error
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise SessionFormatError(f"{path}: not valid YAML ({error}); fix the syntax") from error


def read_session_meta(session_dir: Path) -> SessionMeta:
    path = Path(session_dir) / SESSION_FILE
    if not path.is_file():
        raise SessionFormatError(f"{path}: missing; create it with `touchwild capture session new`")
    raw = _load_yaml(path)
    if not isinstance(raw, dict):
        raise SessionFormatError(f"{path}: expected a mapping of fields, got {type(raw).__name__}")
    try:
        return SessionMeta.model_validate(raw)
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in error.errors())
        raise SessionFormatError(
            f"{path}: {problems}; add or correct these fields (see DESIGN.md)"
        ) from error


def write_session_meta(meta: SessionMeta, session_dir: Path) -> Path:
    path = Path(session_dir) / SESSION_FILE
    atomic_write_text(path, yaml.safe_dump(meta.model_dump(mode="json"), sort_keys=False))
    return path


@dataclass(frozen=True)
class Rejected:
    """A file or folder the stages do not read, and why (it becomes a quarantine entry).

    kind "demo": a demo video that cannot be used (its demo is quarantined); "session": a whole
    session folder; "skipped": a file or folder that is no demo and no session file, not read.
    """

    session_id: str  # the session folder's name
    demo_id: str  # "" unless kind is "demo"
    path: Path
    reason: str
    kind: Literal["demo", "session", "skipped"]


@dataclass(frozen=True)
class SessionListing:
    """A session folder's files: the demo videos the stages read, and every other file, rejected."""

    videos: list[Path]  # in name order; stems are valid ids, unique ignoring case
    rejected: list[Rejected]

    @property
    def demo_ids(self) -> list[str]:
        """Every demo the folder holds: usable and quarantined (what the counts add up to)."""
        return sorted({v.stem for v in self.videos} | {r.demo_id for r in self.rejected if r.kind == "demo"})


def is_video(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def list_session(session_dir: Path) -> SessionListing:
    """Sort a session folder's files into demo videos and rejected files, with reasons.

    A video whose stem is not a valid id, or two videos whose stems differ only in case or
    extension (`demo_01.MP4` and `demo_01.mp4`), are quarantined as demos (both of a pair: the
    pipeline cannot tell which one the other files describe); a file that is neither a video
    (`VIDEO_SUFFIXES`, any case) nor a session file is skipped and reported. Hidden files (temp
    files of a write in progress) and sub-folders are not listed.
    """
    session_dir = Path(session_dir)
    session_id = session_dir.name
    videos: dict[str, list[Path]] = defaultdict(list)
    rejected: list[Rejected] = []
    for path in sorted(session_dir.iterdir()):
        if path.name.startswith(".") or not path.is_file() or path.name in SESSION_FILES:
            continue
        if not is_video(path):
            reason = (
                f"{path}: skipped, not a demo video ({', '.join(VIDEO_SUFFIXES)}, any case) nor a session "
                f"file ({', '.join(sorted(SESSION_FILES))}); move it out of the session folder if it is "
                "not needed, or convert it"
            )
            rejected.append(Rejected(session_id, "", path, reason, "skipped"))
            continue
        problem = id_problem(path.stem)
        if problem is not None:
            reason = f"{path}: video name {problem}; rename the file"
            rejected.append(Rejected(session_id, path.stem, path, reason, "demo"))
            continue
        videos[path.stem.casefold()].append(path)
    usable = []
    for same in videos.values():
        if len(same) == 1:
            usable.append(same[0])
            continue
        names = " and ".join(str(p) for p in same)
        for path in same:
            reason = (
                f"{path}: {len(same)} videos of one demo id ({names}); demo ids are the file names without "
                "extension and must differ in more than case: rename or remove all but one"
            )
            rejected.append(Rejected(session_id, path.stem, path, reason, "demo"))
    return SessionListing(sorted(usable), rejected)


def demo_videos(session_dir: Path) -> list[Path]:
    """The session's usable demonstration videos, in name order (their stems are the demo ids)."""
    return list_session(session_dir).videos


def find_sessions(raw_root: Path) -> list[Path]:
    """Every folder under `raw_root` that holds a `session.yaml`, sorted (see `walk_raw_root`)."""
    return sorted(f for f in walk_raw_root(raw_root)[0] if (f / SESSION_FILE).is_file())


def walk_raw_root(raw_root: Path) -> tuple[list[Path], list[Rejected]]:
    """Every folder the stages may read below `raw_root` (itself included), and the symbolic links
    they do not follow, each with why (kind "skipped").

    Ground truth and hidden folders (temp folders of a write in progress) are skipped. A link to a
    folder is followed, once: not one that leads back up (a loop), nor one to a folder read anyway
    (under the root, or through an earlier link), nor one whose target is missing.
    """
    root = Path(raw_root)
    if not root.is_dir():
        raise SessionFormatError(f"{root}: raw root not found; record or generate sessions there first")
    under_root = {os.path.realpath(d) for d, _, _ in os.walk(root)}
    read: dict[str, Path] = {}  # real path -> the path it was read as
    folders, links = [], []
    stack = [root]
    while stack:
        folder = stack.pop()
        real = os.path.realpath(folder)
        if real in read:  # reached again through another link
            reason = f"{folder}: skipped, the folder {real} through a symbolic link, read as {read[real]}"
            links.append(Rejected(folder.name, "", folder, reason, "skipped"))
            continue
        read[real] = folder
        folders.append(folder)
        for child in sorted(folder.iterdir(), reverse=True):  # popped in name order
            if _ignored((child.name,)):
                continue
            problem = _link_problem(child, folder, under_root) if child.is_symlink() else None
            if problem is not None:
                links.append(_skipped_link(child, problem))
            elif child.is_dir():
                stack.append(child)
    return folders, links


def _link_problem(link: Path, folder: Path, under_root: set[str]) -> str | None:
    """Why the symbolic link `link` in `folder` is not followed, or None (a file, or a new folder)."""
    target = Path(os.path.realpath(link))
    if not target.exists():
        return f"leads to {target}, which does not exist"
    if not target.is_dir():
        return None  # a linked file: read as the file it points to
    if Path(os.path.realpath(folder)).is_relative_to(target):
        return f"leads back up to {target}, which holds it (a loop)"
    if str(target) in under_root:
        return f"leads to {target}, a folder under the raw root read as itself"
    return None


def _skipped_link(link: Path, problem: str) -> Rejected:
    reason = f"{link}: skipped, a symbolic link that {problem}; not read through the link"
    return Rejected(link.name, "", link, reason, "skipped")


def _ignored(parts: tuple[str, ...]) -> bool:
    return GROUND_TRUTH_DIR in parts or any(part.startswith(".") for part in parts)


@dataclass(frozen=True)
class RawRoot:
    """The session folders under a raw root that the stages read, and the folders they do not."""

    sessions: dict[str, Path]  # session id (the folder's name) -> folder
    rejected: list[Rejected]  # kind "session" (a clash or a bad name) or "skipped" (no session.yaml, a link)


def scan_raw_root(raw_root: Path) -> RawRoot:
    """Find the sessions under `raw_root`; one bad folder never stops the others.

    Two folders of one name (in different sub-folders) are both rejected, each with a reason
    naming both paths: outputs are kept by session id, so either could be mistaken for the
    other; so are folders whose session.yaml gives one `session_id` (a session copied under
    another name would be in the dataset twice). A folder whose name is not a valid id is
    rejected; a folder holding videos or tactile CSVs but no session.yaml, and a symbolic link
    not followed (`walk_raw_root`), are reported as skipped.
    """
    folders, links = walk_raw_root(raw_root)
    by_name: dict[str, list[Path]] = defaultdict(list)
    for folder in sorted(f for f in folders if (f / SESSION_FILE).is_file()):
        by_name[folder.name].append(folder)
    sessions: dict[str, Path] = {}
    rejected: list[Rejected] = []
    for name, same in sorted(by_name.items()):
        problem = id_problem(name)
        if problem is not None:
            for folder in same:
                reason = f"{folder}: session folder name {problem}; rename the folder"
                rejected.append(Rejected(name, "", folder, reason, "session"))
        elif len(same) > 1:
            fix = "session ids are folder names and must be unique under the raw root: rename all but one"
            rejected += _clash(same, f"session folders named {name!r}", fix)
        else:
            sessions[name] = same[0]
    by_declared: dict[str, list[Path]] = defaultdict(list)
    for folder in sessions.values():
        by_declared[_declared_id(folder)].append(folder)
    by_declared.pop(None, None)
    for declared, same in sorted(by_declared.items()):
        if len(same) > 1:
            what = f"session folders whose {SESSION_FILE} says session_id {declared!r}"
            fix = "a session copied twice would be in the dataset twice: remove the copy or change an id"
            rejected += _clash(same, what, fix)
            for folder in same:
                del sessions[folder.name]
    rejected += _folders_without_session_yaml(folders) + links
    return RawRoot(sessions, rejected)


def _clash(folders: list[Path], what: str, fix: str) -> list[Rejected]:
    """One "session" rejection per folder of a clash, each naming them all."""
    names = " and ".join(str(f) for f in folders)
    return [
        Rejected(f.name, "", f, f"{f}: {len(folders)} {what} ({names}); {fix}", "session") for f in folders
    ]


def _declared_id(folder: Path) -> str | None:
    """The `session_id` of the folder's session.yaml, or None where it does not read (the stages
    quarantine that with its own reason)."""
    try:
        return read_session_meta(folder).session_id
    except SessionFormatError:
        return None


def _folders_without_session_yaml(folders: list[Path]) -> list[Rejected]:
    """Folders that hold recordings (videos, tactile CSVs) but no session.yaml: not read, reported."""
    out = []
    for folder in sorted(folders):
        if (folder / SESSION_FILE).is_file():
            continue
        recorded = [
            p for p in folder.iterdir() if p.is_file() and (is_video(p) or p.name in PAD_FILES.values())
        ]
        if recorded:
            reason = (
                f"{folder}: skipped, {len(recorded)} recording file(s) but no {SESSION_FILE}; create it with "
                "`touchwild capture session new --root <its parent> --session-id <its name> ...`"
            )
            out.append(Rejected(folder.name, "", folder, reason, "skipped"))
    return out
