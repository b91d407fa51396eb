"""Replay buffers written to the paper's release layout, independently of the importer.

The layout and codecs are those of the release's `04_generate_replay_buffer_tactile.py` on UMI's
ReplayBuffer: zarr format 2; `data/camera0_rgb` (N, H, W, 3) uint8 in one-frame chunks under
JPEG-XL (level 99, numcodecs id "imagecodecs_jpegxl"); the low-dim arrays and `meta/episode_ends`
under Blosc lz4; a `ZipStore` with stored (uncompressed) members, or a folder.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numcodecs
import numpy as np
import zarr
from imagecodecs.numcodecs import Jpegxl, register_codecs

BLOSC = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE)  # UMI's "default"


@dataclass
class ReleaseContent:
    """What a test buffer holds, for value-by-value comparison."""

    rgb: np.ndarray  # (N, H, W, 3) uint8
    tactile: np.ndarray  # (N, 12, 64) float32, left | right
    pos: np.ndarray  # (N, 3) float32
    rot: np.ndarray  # (N, 3) float32 axis-angle: a turn about z of 0.1 rad per row
    width: np.ndarray  # (N, 1) float32
    episode_ends: np.ndarray  # (E,) int64


def release_content(episode_lengths: list[int], size_px: int = 224, seed: int = 0) -> ReleaseContent:
    """Smooth images (JPEG-friendly: a gradient whose level follows the row), random pads in [0, 1]
    with each frame's maximum at 1 (the release's per-frame normalisation), poses in closed form."""
    n = sum(episode_lengths)
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0, 120, size_px, dtype=np.float32)  # (S,)
    rows = np.arange(n, dtype=np.float32)[:, None, None]  # (N, 1, 1)
    gray = ramp[None, :, None] + ramp[None, None, :] * 0.5 + rows * 3  # (N, S, S)
    rgb = np.stack([gray, gray * 0.5 + 40, 200 - gray * 0.5], axis=-1).clip(0, 255).astype(np.uint8)
    tactile = rng.random((n, 12, 64), dtype=np.float32)
    tactile /= tactile.max(axis=(1, 2), keepdims=True)
    angle = np.arange(n, dtype=np.float32) * 0.1
    rot = np.stack([np.zeros(n), np.zeros(n), angle], axis=1).astype(np.float32)
    pos = np.stack([np.arange(n) * 0.01, np.full(n, 0.2), np.full(n, -0.1)], axis=1).astype(np.float32)
    width = (0.08 - 0.001 * np.arange(n)).astype(np.float32)[:, None]
    return ReleaseContent(rgb, tactile, pos, rot, width, np.cumsum(episode_lengths).astype(np.int64))


def write_release_buffer(path: Path, content: ReleaseContent, skip: tuple[str, ...] = ()) -> Path:
    """Write `content` as a release replay buffer at `path` (`*.zarr.zip`: a ZipStore, else a folder),
    leaving out the arrays named in `skip` (e.g. "data/robot0_eef_pos")."""
    register_codecs(verbose=False)
    path = Path(path)
    zipped = path.name.endswith(".zip")
    store = zarr.storage.ZipStore(path, mode="w", compression=zipfile.ZIP_STORED) if zipped else path
    root = zarr.open_group(store, mode="w", zarr_format=2)
    arrays = {
        "data/camera0_rgb": (content.rgb, Jpegxl(level=99, numthreads=1), (1, *content.rgb.shape[1:])),
        "data/camera0_tactile": (content.tactile, BLOSC, None),
        "data/robot0_eef_pos": (content.pos, BLOSC, None),
        "data/robot0_eef_rot_axis_angle": (content.rot, BLOSC, None),
        "data/robot0_gripper_width": (content.width, BLOSC, None),
        "data/robot0_demo_start_pose": (np.zeros((len(content.rgb), 6)), BLOSC, None),
        "meta/episode_ends": (content.episode_ends, None, None),
    }
    for name, (values, compressor, chunks) in arrays.items():
        if name in skip:
            continue
        group, _, leaf = name.partition("/")
        target = root.require_group(group).create_array(
            leaf,
            shape=values.shape,
            dtype=values.dtype,
            chunks=chunks or values.shape,
            compressors=compressor,
        )
        target[...] = values
    if zipped:
        store.close()
    return path
