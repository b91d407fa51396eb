"""A released replay buffer -> the Parquet dataset of DESIGN.md, as the ingest writes it.

Recipe: open and check the buffer; per episode, restack the pads to 24x32 (left rows 0-11), turn
axis-angle into the dataset's quaternion, re-encode each frame as the dataset's JPEG and write the
samples with the dataset stage's writer; then assemble `<out>/dataset/` with the dataset stage's
tables and card. What the release lacks is said in the card and in every episode's flags
(`RELEASE_FLAGS`): per-frame normalised tactile, no QR clock fit, times from the frame rate.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from touchwild.formats.actions import axis_angle_to_quat_xyzw
from touchwild.formats.atomic import clean_stale_temps
from touchwild.formats.dataset import mark_stale
from touchwild.formats.pads import PAD_COLS
from touchwild.formats.preprocess import ImagePrep, encode_jpeg, prepare_image, stack_pads
from touchwild.formats.session import check_id
from touchwild.pipeline.dataset.card import DatasetSummary, render_card, summarize
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dataset.samples import DemoLabels, SamplesWriter
from touchwild.pipeline.dataset.session import samples_file
from touchwild.pipeline.dataset.tables import assemble, samples_path
from touchwild.pipeline.interop.replay_buffer import (
    POSITION,
    RGB,
    ROTATION,
    TACTILE,
    WIDTH,
    ReplayBuffer,
    open_replay_buffer,
)
from touchwild.pipeline.session_cache import cache_key, fingerprint

DATASET_DIR = "dataset"
STAGE = "release_import"  # the quarantine table's stage column
WORK_DIR = "release_import"  # `.release_import.<pid>.<random>.tmp` under --out while it runs
CODE = ("touchwild.pipeline.interop", "touchwild.pipeline.dataset", "touchwild.formats")  # makes the outputs
RELEASE_FLAGS = ["tactile_per_frame_normalised", "no_qr_clock", "times_from_frame_rate"]
RELEASE_LACKS = [
    "**absolute force**: the release divides each pad frame by its own maximum, so `tactile` is "
    "per-frame normalised (1 = that frame's strongest taxel), not the calibrated absolute scale of an "
    "ingested dataset; a light touch and a hard press can look alike",
    "**a QR clock fit**: the release's frames and pad samples were matched when it was made; "
    "`tactile_time_ns` = `image_time_ns` and no sync figures exist (qr_* columns are null)",
    "**host-clock times**: `image_time_ns` = buffer row / rate (ns from the buffer's first frame, "
    "not Unix time), at the stated rate",
]


@dataclass(frozen=True)
class ReleaseLabels:
    """What the buffer does not say: its session id, task, environment and frame rate."""

    session_id: str
    task: str
    environment: str
    rate_hz: float


@dataclass(frozen=True)
class ImportResult:
    dataset_dir: Path
    summary: DatasetSummary
    other_arrays: list[str]  # under data/, not imported


def default_name(path: Path) -> str:
    """The buffer's file name without `.zarr.zip` / `.zarr`: the default session id and task."""
    name = Path(path).name
    for suffix in (".zip", ".zarr"):
        name = name.removesuffix(suffix)
    return name


def import_release(zarr_path: Path, out: Path, labels: ReleaseLabels, params: DatasetParams) -> ImportResult:
    """Write `<out>/dataset/` from the replay buffer at `zarr_path`; an existing one is marked stale first."""
    zarr_path, out = Path(zarr_path), Path(out)
    check_id(labels.session_id, "session id (--session)")
    if not labels.rate_hz > 0:
        raise ValueError(f"frame rate {labels.rate_hz} Hz: give the release's camera rate (--rate-hz), > 0")
    target = out / DATASET_DIR
    with open_replay_buffer(zarr_path) as buffer:
        mark_stale(target, f"`touchwild import release --zarr {zarr_path}` began and has not finished")
        clean_stale_temps(out, names={DATASET_DIR, WORK_DIR})
        out.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{WORK_DIR}.{os.getpid()}.", suffix=".tmp", dir=out))
        try:
            episodes, quarantine = _write_episodes(buffer, work / labels.session_id, labels, params)
            summary = summarize(episodes, quarantine, {labels.session_id: len(buffer.episode_ends)})
            summary.input_fingerprint = fingerprint(
                _store_files(zarr_path),
                {"params": cache_key(params, CODE), "labels": vars(labels)},
            )
            card = render_card(summary) + _release_section(zarr_path, labels, buffer)
            assemble(target, work, episodes, quarantine, [], card, summary.input_fingerprint)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return ImportResult(target, summary, buffer.other_arrays)


def _store_files(path: Path) -> list[Path]:
    return sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]


def _write_episodes(
    buffer: ReplayBuffer, folder: Path, labels: ReleaseLabels, params: DatasetParams
) -> tuple[list[dict], list[dict]]:
    """Each episode's samples file in `folder`; (episode rows, quarantine rows)."""
    folder.mkdir(parents=True)
    episodes, quarantine = [], []
    with tqdm(total=buffer.frames, unit="frame", desc=f"import {buffer.path.name}") as progress:
        for index, (start, stop) in enumerate(buffer.episodes()):
            demo = DemoLabels(labels.session_id, f"episode_{index:04d}", labels.task, labels.environment)
            path = folder / samples_file(demo.demo_id)
            try:
                without_pose = _write_samples(
                    buffer, start, stop, path, demo, labels.rate_hz, params, progress
                )
            except _Unusable as error:
                path.unlink(missing_ok=True)
                progress.update(stop - progress.n)  # the rows it did not reach
                quarantine.append(
                    {
                        **{k: getattr(demo, k) for k in ("session_id", "demo_id")},
                        "stage": STAGE,
                        "path": str(buffer.path),
                        "reason": str(error),
                        "kind": "demo",
                    }
                )
                continue
            episodes.append(_episode_row(demo, stop - start, without_pose, labels.rate_hz))
    return episodes, quarantine


class _Unusable(ValueError):
    """An episode whose values the dataset cannot hold (it is quarantined, the rest go on)."""


def _write_samples(
    buffer: ReplayBuffer,
    start: int,
    stop: int,
    path: Path,
    demo: DemoLabels,
    rate_hz: float,
    params: DatasetParams,
    progress: tqdm,
) -> int:
    """Write rows [start, stop) as one demo's samples; returns how many have no usable pose."""
    prep = ImagePrep(params.image_size_px, params.crop_fraction)
    writer = SamplesWriter(path, demo, params.row_group_rows)
    without_pose = 0
    try:
        for a in range(start, stop, params.row_group_rows):
            b = min(a + params.row_group_rows, stop)
            tactile = buffer.read(TACTILE, a, b).astype(np.float32)  # (B, 12, 64)
            bad = ~(np.isfinite(tactile) & (tactile >= 0) & (tactile <= 1)).all(axis=(1, 2))  # (B,)
            if bad.any():
                raise _Unusable(
                    f"{TACTILE} row {a + int(np.flatnonzero(bad)[0])}: values outside [0, 1] or not finite "
                    f"({int(bad.sum())} rows of rows {a}-{b - 1}); expected the release's per-frame "
                    "normalised pads"
                )
            pads = stack_pads(tactile[..., :PAD_COLS], tactile[..., PAD_COLS:])  # (B, 24, 32)
            rotation = axis_angle_to_quat_xyzw(buffer.read(ROTATION, a, b))  # (B, 4)
            pose = np.concatenate([buffer.read(POSITION, a, b), rotation], axis=1)  # (B, 7)
            width = buffer.read(WIDTH, a, b).reshape(-1)  # (B,)
            has_pose = np.isfinite(pose).all(axis=1) & np.isfinite(width)  # (B,)
            pose, width = np.where(has_pose[:, None], pose, 0.0), np.where(has_pose, width, 0.0)
            rgb = buffer.read(RGB, a, b)  # (B, H, W, 3)
            for i in range(b - a):
                time_ns = round((a + i) * 1e9 / rate_hz)
                jpeg = encode_jpeg(prepare_image(rgb[i, :, :, ::-1], prep), params.jpeg_quality)  # BGR in
                writer.add(
                    a + i - start,
                    time_ns,
                    time_ns,
                    jpeg,
                    pads[i],
                    pose[i],
                    bool(has_pose[i]),
                    float(width[i]),
                    False,
                )
            without_pose += int((~has_pose).sum())
            progress.update(b - a)
    finally:
        writer.close()
    return without_pose


def _episode_row(demo: DemoLabels, samples: int, without_pose: int, rate_hz: float) -> dict:
    """The episodes-table row of an imported demo: nothing dropped, no sync figures."""
    flags = RELEASE_FLAGS + (["pose_partial"] if 0 < without_pose < samples else [])
    return {
        **vars(demo),
        "file": samples_path(demo.task, demo.session_id, demo.demo_id),
        "samples": samples,
        "video_frames": samples,
        "qr_codes": 0,
        "pad_drops_left": 0,
        "pad_drops_right": 0,
        "tactile_gap_samples": 0,
        "has_pose": without_pose < samples,
        "flags": flags,
        "pair_rows": samples,
        "rows_in_lead_in": 0,
        "rows_without_frame": 0,
        "rows_without_tactile": 0,
        "samples_without_pose": without_pose,
        "trajectory_rows_dropped": 0,
        "duration_s": (samples - 1) / rate_hz,
    }


def _release_section(zarr_path: Path, labels: ReleaseLabels, buffer: ReplayBuffer) -> str:
    lines = [
        "",
        "## Imported from a release replay buffer",
        "",
        f"- source: `{zarr_path}` ({buffer.frames} frames, {len(buffer.episode_ends)} episodes), "
        f"by `touchwild import release`",
        f"- session `{labels.session_id}`, task `{labels.task}`, environment `{labels.environment}`, "
        f"{labels.rate_hz:g} Hz (stated, not measured)",
        "- `tactile`: the (12, 64) pads side by side restacked to 24x32, left rows 0-11; `pose`: the "
        "release's end-effector pose (`robot0_eef_pos`, axis-angle `robot0_eef_rot_axis_angle` as a "
        "quaternion), not the camera's; `image_jpeg`: its JPEG-XL frames re-encoded as this dataset's JPEG",
        f"- every episode is flagged {', '.join(f'`{f}`' for f in RELEASE_FLAGS)}. The release lacks:",
        *[f"  - {lack}" for lack in RELEASE_LACKS],
        "- arrays not imported: " + (", ".join(f"`{n}`" for n in buffer.other_arrays) or "none"),
    ]
    return "\n".join(lines) + "\n"
