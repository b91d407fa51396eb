"""Contact sheet: a demo's frames with their colormapped tactile beside them, to see alignment at a glance.

Per demo one row of tiles: half spread over the whole demo, half around contact onset (the
first sample whose total pressure passes a tenth of the demo's peak), where a timing error
shows as fingers touching in the image before or after the pads light up. Each tile is the
224x224 frame above the stacked 24x32 tactile image (left pad on top) through the fixed colormap.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq

from touchwild.formats.atomic import atomic_path
from touchwild.formats.pads import TACTILE_SHAPE
from touchwild.formats.preprocess import colormap, decode_jpeg

TACTILE_TILE_H = 168  # 24x32 upscaled by 7, under a 224-wide frame
CAPTION_H = 18
ONSET_STRIDE = 3  # rows between onset tiles (~50 ms at 60 fps)


def pick_rows(tactile_sum: np.ndarray, count: int) -> np.ndarray:
    """(N,) per-sample total pressure -> up to `count` sorted row indices (spread + onset)."""
    n = len(tactile_sum)
    if n == 0:
        return np.zeros(0, int)
    spread = np.linspace(0, n - 1, max(count - count // 2, 1)).round().astype(int)
    peak = tactile_sum.max()
    onset = int(np.argmax(tactile_sum > 0.1 * peak)) if peak > 0 else n // 2
    half = count // 2
    near = onset + ONSET_STRIDE * (np.arange(half) - half // 2)
    return np.unique(np.clip(np.concatenate([spread, near]), 0, n - 1))[:count] if half else spread


def _tile(jpeg: bytes, tactile: np.ndarray, caption: str) -> np.ndarray:
    """One (CAPTION_H + 224 + 168, 224, 3) uint8 BGR tile; `tactile` is (24, 32) in [0, 1]."""
    image = cv2.cvtColor(decode_jpeg(jpeg), cv2.COLOR_RGB2BGR)  # (224, 224, 3)
    width = image.shape[1]
    rgb = (np.moveaxis(colormap(tactile), 0, -1) * 255).astype(np.uint8)  # (24, 32, 3)
    touch = cv2.resize(
        cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), (width, TACTILE_TILE_H), interpolation=cv2.INTER_NEAREST
    )
    cv2.line(
        touch, (0, TACTILE_TILE_H // 2), (width, TACTILE_TILE_H // 2), (255, 255, 255), 1
    )  # left | right pad
    label = np.full((CAPTION_H, width, 3), 255, np.uint8)
    cv2.putText(label, caption, (3, CAPTION_H - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([label, image, touch])


def demo_strip(samples_file: Path, count: int) -> np.ndarray:
    """(tile height, count * 224, 3) uint8 BGR strip of one demo's picked samples."""
    table = pq.read_table(
        samples_file,
        columns=["demo_id", "frame_index", "image_time_ns", "tactile_time_ns", "image_jpeg", "tactile"],
    ).sort_by("frame_index")
    tactile = np.asarray(table.column("tactile").combine_chunks().flatten(), np.float32)
    tactile = tactile.reshape(-1, *TACTILE_SHAPE)  # (N, 24, 32)
    rows = pick_rows(tactile.sum(axis=(1, 2)), count)
    t0 = table.column("image_time_ns")[0].as_py()
    tiles = []
    for r in rows:
        r = int(r)
        dt_ms = (table.column("tactile_time_ns")[r].as_py() - table.column("image_time_ns")[r].as_py()) / 1e6
        caption = (
            f"f{table.column('frame_index')[r].as_py()} "
            f"{(table.column('image_time_ns')[r].as_py() - t0) / 1e9:.2f}s dt{dt_ms:+.1f}ms"
        )
        tiles.append(_tile(table.column("image_jpeg")[r].as_py(), tactile[r], caption))
    return np.hstack(tiles)


def write_contact_sheet(samples_files: list[tuple[str, Path]], count: int, out_png: Path) -> Path:
    """One PNG with a strip per (demo id, samples file); strips are left-aligned on white."""
    strips = []
    for demo_id, path in samples_files:
        strip = demo_strip(path, count)
        title = np.full((22, strip.shape[1], 3), 255, np.uint8)
        cv2.putText(title, demo_id, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        strips.append(np.vstack([title, strip]))
    width = max(s.shape[1] for s in strips)
    sheet = np.vstack(
        [np.pad(s, ((0, 0), (0, width - s.shape[1]), (0, 0)), constant_values=255) for s in strips]
    )
    with atomic_path(Path(out_png)) as tmp:
        ok, data = cv2.imencode(".png", sheet)
        if not ok:
            raise ValueError(f"{out_png}: PNG encoding failed")
        tmp.write_bytes(data.tobytes())
    return Path(out_png)
