"""Shared fixtures: tiny simulated sessions (cached per argument set) and helpers that damage them.

`make_sessions(...)` returns session folders that other tests share: never modify them in
place; `damage.copy(session, tmp_path)` first, then damage the copy.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from touchwild.formats.session import PAD_FILES, SESSION_FILE, Sensors, SessionMeta
from touchwild.formats.video import VideoStream, VideoWriter, probe_video
from touchwild.sim.clocks import CameraClockConfig, ClockConfig, DisplayConfig, PadClockConfig
from touchwild.sim.procedural import make_source
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.source import DemoSpec


def _record(
    root: Path,
    n_sessions: int,
    demos: int,
    duration_s: float,
    display_hz: float,
    task: str,
    environment: str,
    seed: int,
    pad_reset: bool,
    no_qr_demos: tuple[int, ...],
    pad: dict,
    page: str,
    camera: dict | None = None,
) -> list[Path]:
    pad_config = PadClockConfig(reset_probability=1.0 if pad_reset else 0.0, **pad)
    config = RecorderConfig(
        ClockConfig(
            camera=CameraClockConfig(**(camera or {})),
            display=DisplayConfig(refresh_hz=display_hz, page=page),
            pad=pad_config,
        ),
        preroll_s=0.5,
        gap_s_range=(0.5, 1.0),
        postroll_s=0.5,
        no_qr_demos=no_qr_demos,
    )
    sessions = []
    for i in range(n_sessions):
        meta = SessionMeta(
            session_id=f"sim-test-{i:02d}",
            task=task,
            environment=environment,
            gripper="tw-sim",
            sensors=Sensors(left=f"pad-L{i}", right=f"pad-R{i}"),
        )
        specs = [DemoSpec(task, environment, seed * 1000 + i * 10 + d, duration_s) for d in range(demos)]
        sessions.append(record_session(root, meta, specs, make_source, config, seed=seed * 1000 + i))
    return sessions


@pytest.fixture(scope="session")
def make_sessions(tmp_path_factory):
    """Factory: `make_sessions(n_sessions=1, demos=1, duration_s=3.0, display_hz=144.0, ...) -> [Path]`.

    Keyword options: task, environment, seed, pad_reset (each pad resets once mid-session),
    no_qr_demos (demo indices without a QR lead-in), pad (PadClockConfig overrides, e.g.
    {"drop_probability": 0.05}), page (the QR page: "timer" or "vsync"), camera
    (CameraClockConfig overrides, e.g. {"drift_ppm_range": (200.0, 200.0)}). Results are cached
    for the test session per argument set.
    """
    cache: dict[tuple, list[Path]] = {}

    def make(
        n_sessions: int = 1,
        demos: int = 1,
        duration_s: float = 3.0,
        display_hz: float = 144.0,
        *,
        task: str = "cube_pick",
        environment: str = "lab",
        seed: int = 0,
        pad_reset: bool = False,
        no_qr_demos: tuple[int, ...] = (),
        pad: dict | None = None,
        page: str = "timer",
        camera: dict | None = None,
    ) -> list[Path]:
        pad = dict(pad or {})
        camera = dict(camera or {})
        key = (
            n_sessions,
            demos,
            duration_s,
            display_hz,
            task,
            environment,
            seed,
            pad_reset,
            tuple(no_qr_demos),
            tuple(sorted(pad.items())),
            page,
            tuple(sorted(camera.items())),
        )
        if key not in cache:
            root = tmp_path_factory.mktemp("sim_sessions")
            cache[key] = _record(
                root,
                n_sessions,
                demos,
                duration_s,
                display_hz,
                task,
                environment,
                seed,
                pad_reset,
                tuple(no_qr_demos),
                pad,
                page,
                camera,
            )
        return cache[key]

    return make


class Damage:
    """Ways real recordings break; each acts in place on a session (or file) the test owns."""

    @staticmethod
    def copy(session: Path, dest_root: Path) -> Path:
        """A private copy of a shared session under `dest_root`."""
        target = Path(dest_root) / Path(session).name
        shutil.copytree(session, target)
        return target

    @staticmethod
    def truncate_video(video: Path, keep_fraction: float = 0.5) -> None:
        """Cut the MP4's bytes, as when the camera's battery dies mid-write."""
        data = Path(video).read_bytes()
        Path(video).write_bytes(data[: int(len(data) * keep_fraction)])

    @staticmethod
    def corrupt_video_tail(video: Path, fraction: float = 0.3) -> None:
        """Zero the last `fraction` of the frame data but keep the index (moov): the file opens,
        claims all its frames, and decoding stops early, like a card error at the end."""
        data = bytearray(Path(video).read_bytes())
        index, frames = data.rfind(b"moov") - 4, data.find(b"mdat") + 4
        if index < 0 or frames < 4 or index < frames:
            raise ValueError(f"{video}: not an MP4 with its index at the end")
        cut = int(index - (index - frames) * fraction)
        data[cut:index] = bytes(index - cut)
        Path(video).write_bytes(bytes(data))

    @staticmethod
    def tear_last_line(csv: Path, keep_chars: int = 40) -> None:
        """Cut the last row mid-line (no final newline), as a power cut during a write does."""
        text = Path(csv).read_text().rstrip("\n")
        head, _, last = text.rpartition("\n")
        Path(csv).write_text(head + "\n" + last[:keep_chars])

    @staticmethod
    def _rows(csv: Path) -> tuple[str, list[str]]:
        header, *rows = Path(csv).read_text().splitlines()
        return header, rows

    @staticmethod
    def _write(csv: Path, header: str, rows: list[str]) -> None:
        Path(csv).write_text("\n".join([header, *rows]) + "\n")

    @classmethod
    def insert_garbage_rows(cls, csv: Path, n: int = 3, seed: int = 0) -> list[int]:
        """Insert `n` unparseable lines at random places; returns their line indices (data rows)."""
        rng = np.random.default_rng(seed)
        header, rows = cls._rows(csv)
        garbage = [
            "\x00\x17garbage",
            "1,2,3",
            "x" * 50,
            ",".join(["nan"] * 387),
            "12,34,5," + ",".join(["7"] * 100),
        ]
        where = sorted(int(w) for w in rng.choice(len(rows), n, replace=False))
        for offset, index in enumerate(where):
            rows.insert(index + offset, garbage[offset % len(garbage)])
        cls._write(csv, header, rows)
        return [w + o for o, w in enumerate(where)]

    @classmethod
    def duplicate_rows(cls, csv: Path, indices: list[int]) -> None:
        """Repeat the given data rows right after themselves (a retransmission)."""
        header, rows = cls._rows(csv)
        for index in sorted(indices, reverse=True):
            rows.insert(index + 1, rows[index])
        cls._write(csv, header, rows)

    @classmethod
    def swap_rows(cls, csv: Path, indices: list[int]) -> None:
        """Swap each given data row with the next one (out-of-order arrival)."""
        header, rows = cls._rows(csv)
        for index in indices:
            rows[index], rows[index + 1] = rows[index + 1], rows[index]
        cls._write(csv, header, rows)

    @staticmethod
    def remove_yaml_field(session: Path, field: str) -> None:
        """Delete a top-level field from session.yaml."""
        path = Path(session) / SESSION_FILE
        data = yaml.safe_load(path.read_text())
        del data[field]
        path.write_text(yaml.safe_dump(data, sort_keys=False))

    @staticmethod
    def rename(session: Path, name: str) -> Path:
        """Make the session another one: its folder and session.yaml's `session_id` become `name`
        (a renamed folder alone is a copy of the same session, which the raw root rejects)."""
        path = Path(session) / SESSION_FILE
        path.write_text(
            yaml.safe_dump(yaml.safe_load(path.read_text()) | {"session_id": name}, sort_keys=False)
        )
        return Path(session).rename(Path(session).with_name(name))

    @staticmethod
    def delete_pad_file(session: Path, side: str) -> None:
        (Path(session) / PAD_FILES[side]).unlink()

    @staticmethod
    def keep_every(video: Path, step: int = 2) -> None:
        """Keep every `step`-th frame at the container's stated rate: a video whose frames were
        recorded at 1/step of the frame rate its container claims (a wrong re-mux)."""
        info = probe_video(video)
        partial = Path(video).with_name(f"retimed_{Path(video).name}")
        with VideoWriter(partial, info.fps, (info.width, info.height)) as writer:
            for frame in VideoStream(video):
                if frame.index % step == 0:
                    writer.write(frame.image)
        partial.replace(video)

    @staticmethod
    def cut_lead_in(video: Path, seconds: float = 2.5) -> int:
        """Re-encode the video without its first `seconds` (recording started after the QR was shown).

        Returns how many frames were cut. Ground truth no longer matches this video's frame indices.
        """
        info = probe_video(video)
        skip = int(round(seconds * info.fps))
        partial = Path(video).with_name(f"cut_{Path(video).name}")
        with VideoWriter(partial, info.fps, (info.width, info.height)) as writer:
            for frame in VideoStream(video):
                if frame.index >= skip:
                    writer.write(frame.image)
        partial.replace(video)
        return skip


@pytest.fixture(scope="session")
def damage() -> type[Damage]:
    return Damage
