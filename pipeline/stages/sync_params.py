"""Typed params of the qr_decode and align stages, read from their params.yaml sections."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from touchwild.pipeline.session_cache import source_fingerprint
from touchwild.pipeline.sync.display_lattice import LatticeParams
from touchwild.pipeline.sync.pad_clock import PadClockParams
from touchwild.pipeline.sync.pairing import PairingParams
from touchwild.pipeline.sync.qr_scan import QrScanParams
from touchwild.pipeline.sync.video_clock import VideoClockParams


@dataclass(frozen=True)
class QrDecodeParams:
    scan: QrScanParams = field(default_factory=QrScanParams)
    clock: VideoClockParams = field(default_factory=VideoClockParams)
    lattice: LatticeParams = field(default_factory=LatticeParams)
    use_lattice: bool = True  # refine with the display's refresh lattice where blends identify it
    frame_time_tolerance_ms: float = 2.0  # container times must be frame_index / fps within this
    workers: int = 0  # processes; 0: one per core


@dataclass(frozen=True)
class AlignParams:
    pad_clock: PadClockParams = field(default_factory=PadClockParams)
    pairing: PairingParams = field(default_factory=PairingParams)
    workers: int = 0


def cache_key(params, code: tuple[str, ...]) -> dict:
    """A stage's per-session fingerprint params: the params that change its outputs (the process
    count does not) and the source of the modules `code` that compute them, so that changed code
    recomputes cached sessions."""
    return {**{k: v for k, v in dataclasses.asdict(params).items() if k != "workers"}, "code": source_fingerprint(*code)}


def from_dict(cls, data: dict | None, where: str):
    """Build dataclass `cls` from a mapping; unknown keys are errors naming `where`."""
    data = dict(data or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {sorted(names)}")
    hints = get_type_hints(cls)
    values: dict[str, Any] = {}
    for name, value in data.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            values[name] = from_dict(kind, value, f"{where}.{name}")
        elif isinstance(value, list):
            values[name] = tuple(value)
        else:
            values[name] = value
    return cls(**values)


def load_section(cls, params_file: Path | None, section: str):
    """`cls` from `section` of a params.yaml (defaults when the file is None)."""
    if params_file is None:
        return cls()
    path = Path(params_file)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: params file not found; pass --params with the project's params.yaml")
    return from_dict(cls, (yaml.safe_load(path.read_text()) or {}).get(section), f"{path}:{section}")
