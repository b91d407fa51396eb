"""`session.yaml` and the layout of one raw session folder.

A session is a folder holding `session.yaml`, one MP4 per demonstration, `tactile_left.csv`,
`tactile_right.csv` and optionally `trajectory.csv` (see DESIGN.md). Validation errors name the
file, the field and the fix.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from touchwild.formats.atomic import atomic_write_text

SESSION_FILE = "session.yaml"
PAD_FILES = {"left": "tactile_left.csv", "right": "tactile_right.csv"}
TRAJECTORY_FILE = "trajectory.csv"
GROUND_TRUTH_DIR = "ground_truth"
VIDEO_SUFFIXES = (".mp4", ".MP4")


class SessionFormatError(ValueError):
    """A session folder or `session.yaml` that cannot be used."""


class Sensors(BaseModel):
    model_config = ConfigDict(extra="forbid")
    left: str = Field(description="id of the pad on the left finger")
    right: str = Field(description="id of the pad on the right finger")


class SessionMeta(BaseModel):
    """The contents of `session.yaml`."""

    model_config = ConfigDict(extra="allow")
    session_id: str
    task: str
    environment: str
    gripper: str
    sensors: Sensors
    qr_display_latency_ms: float = Field(
        0.0, ge=0.0, description="mean delay from a code's time to it being lit"
    )
    notes: str = ""
    demo_tasks: dict[str, str] = Field(
        default_factory=dict, description="per-demo task overrides, by video stem"
    )

    def task_of(self, demo_id: str) -> str:
        return self.demo_tasks.get(demo_id, self.task)


def read_session_meta(session_dir: Path) -> SessionMeta:
    path = Path(session_dir) / SESSION_FILE
    if not path.is_file():
        raise SessionFormatError(f"{path}: missing; create it with `touchwild capture session new`")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise SessionFormatError(f"{path}: not valid YAML ({error}); fix the syntax") from error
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


def demo_videos(session_dir: Path) -> list[Path]:
    """The session's demonstration videos, in name order (their stems are the demo ids)."""
    return sorted(p for p in Path(session_dir).iterdir() if p.is_file() and p.suffix in VIDEO_SUFFIXES)


def find_sessions(raw_root: Path) -> list[Path]:
    """Every folder under `raw_root` that holds a `session.yaml`, sorted.

    Ground truth and hidden folders (temp folders of a write in progress) are skipped.
    """
    raw_root = Path(raw_root)
    if not raw_root.is_dir():
        raise SessionFormatError(f"{raw_root}: raw root not found; record or generate sessions there first")
    found = (p.relative_to(raw_root) for p in raw_root.rglob(SESSION_FILE))
    return sorted(
        raw_root / p.parent
        for p in found
        if GROUND_TRUTH_DIR not in p.parts and not any(part.startswith(".") for part in p.parts)
    )
