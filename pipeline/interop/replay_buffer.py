"""UMI-style zarr replay buffers (the paper's released datasets), opened read-only and checked.

The layout is diffusion_policy's ReplayBuffer as the release writes it: `data/<name>` arrays with
one row per camera frame and `meta/episode_ends` (E,), each episode's exclusive end row. A folder
(`*.zarr`) or UMI's ZipStore (`*.zarr.zip`). Camera frames are JPEG-XL chunks under the numcodecs
id "imagecodecs_jpegxl", which the release registers from its `imagecodecs_numcodecs.py` and
imagecodecs' own numcodecs module registers too; the low-dim arrays are Blosc. Nothing is unpickled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from touchwild.formats.pads import PAD_COLS, PAD_ROWS, PAD_SIDES

RGB = "data/camera0_rgb"
TACTILE = "data/camera0_tactile"
POSITION = "data/robot0_eef_pos"
ROTATION = "data/robot0_eef_rot_axis_angle"
WIDTH = "data/robot0_gripper_width"
EPISODE_ENDS = "meta/episode_ends"
TACTILE_SHAPE = (PAD_ROWS, len(PAD_SIDES) * PAD_COLS)  # (12, 64): left | right, side by side

# name -> (trailing shape, None = any size; dtype kind; what the release stores there)
EXPECTED = {
    RGB: ((None, None, 3), "u", "uint8 RGB frames (N, H, W, 3)"),
    TACTILE: (TACTILE_SHAPE, "f", "float (N, 12, 64): the two 12x32 pads side by side, left | right"),
    POSITION: ((3,), "f", "float (N, 3) end-effector position (m)"),
    ROTATION: ((3,), "f", "float (N, 3) end-effector rotation, axis-angle (rad)"),
    WIDTH: ((1,), "f", "float (N, 1) gripper width (m)"),
}


class ReplayBufferError(ValueError):
    """A replay buffer that does not have the release's layout; the message names the array."""


@dataclass
class ReplayBuffer:
    """An opened, checked replay buffer: every array of `EXPECTED` has N rows; `episode_ends` cover them."""

    path: Path
    arrays: dict  # name -> zarr array, for every name in EXPECTED
    episode_ends: np.ndarray  # (E,) int64, strictly increasing, the last = N
    other_arrays: list[str] = field(default_factory=list)  # under data/, not imported
    _store: object = None

    @property
    def frames(self) -> int:
        return int(self.episode_ends[-1])

    def episodes(self) -> list[tuple[int, int]]:
        """(start, stop) rows of each episode."""
        starts = np.concatenate([[0], self.episode_ends[:-1]])
        return [(int(a), int(b)) for a, b in zip(starts, self.episode_ends)]

    def read(self, name: str, start: int, stop: int) -> np.ndarray:
        """Rows [start, stop) of array `name`, decoded."""
        try:
            return np.asarray(self.arrays[name][start:stop])
        except Exception as error:  # a codec or store failure: say which array and rows
            raise ReplayBufferError(
                f"{self.path}: {name} rows {start}-{stop - 1} do not decode ({type(error).__name__}: {error})"
            ) from error

    def close(self) -> None:
        if self._store is not None:
            self._store.close()

    def __enter__(self) -> ReplayBuffer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _register_codecs() -> None:
    from imagecodecs.numcodecs import register_codecs

    register_codecs(verbose=False)  # "imagecodecs_jpegxl" and the rest, under the release's ids


def _open_store(path: Path):
    import zarr.storage

    if path.is_dir():
        return zarr.storage.LocalStore(path, read_only=True)
    if path.is_file() and path.name.endswith(".zip"):
        return zarr.storage.ZipStore(path, mode="r")
    raise ReplayBufferError(f"{path}: not a replay buffer; give a `*.zarr` folder or a `*.zarr.zip` file")


def open_replay_buffer(path: Path) -> ReplayBuffer:
    """Open the replay buffer at `path` and check it against the release's layout (every problem at once)."""
    import zarr
    from numcodecs.errors import UnknownCodecError

    path = Path(path)
    _register_codecs()
    store = _open_store(path)
    try:
        root = zarr.open_group(store, mode="r")
    except Exception as error:
        store.close()
        raise ReplayBufferError(
            f"{path}: no zarr group ({type(error).__name__}: {error}); a release buffer has data/ and meta/"
        ) from error
    arrays, problems = {}, []
    for name in [*EXPECTED, EPISODE_ENDS]:
        try:
            arrays[name] = root[name]
        except KeyError:
            problems.append(f"{name} is missing")
        except UnknownCodecError as error:
            problems.append(
                f"{name} uses an unknown codec ({error}); the release's are numcodecs' (Blosc) and "
                "imagecodecs' (imagecodecs_jpegxl)"
            )
    if not problems:
        problems = _shape_problems(arrays)
    if problems:
        store.close()
        raise ReplayBufferError(f"{path}: " + "; ".join(problems))
    data = root["data"]
    other = sorted(f"data/{n}" for n in data.array_keys() if f"data/{n}" not in EXPECTED)
    ends = np.asarray(arrays.pop(EPISODE_ENDS)[:], np.int64)
    return ReplayBuffer(path, arrays, ends, other, store)


def _shape_problems(arrays: dict) -> list[str]:
    """What is wrong with the arrays' shapes, dtypes and `meta/episode_ends`, as sentences."""
    problems = []
    frames = arrays[RGB].shape[0]
    for name, (trailing, kind, meaning) in EXPECTED.items():
        array = arrays[name]
        shape_ok = len(array.shape) == 1 + len(trailing) and all(
            want is None or got == want for got, want in zip(array.shape[1:], trailing)
        )
        if not shape_ok or np.dtype(array.dtype).kind != kind:
            problems.append(f"{name} is {tuple(array.shape)} {array.dtype}, expected {meaning}")
        elif array.shape[0] != frames:
            problems.append(
                f"{name} has {array.shape[0]} rows, {RGB} has {frames}: expected one row per frame"
            )
    ends = arrays[EPISODE_ENDS]
    if len(ends.shape) != 1 or np.dtype(ends.dtype).kind not in "iu" or ends.shape[0] == 0:
        return problems + [f"{EPISODE_ENDS} is {tuple(ends.shape)} {ends.dtype}, expected (E,) int, E >= 1"]
    values = np.asarray(ends[:], np.int64)
    if values[0] <= 0 or np.any(np.diff(values) <= 0):
        at = 0 if values[0] <= 0 else int(np.flatnonzero(np.diff(values) <= 0)[0]) + 1
        problems.append(
            f"{EPISODE_ENDS} is not strictly increasing from above 0 (entry {at} is {values[at]}"
            + (f", after {values[at - 1]}" if at else "")
            + "): expected each episode's exclusive end row"
        )
    elif values[-1] != frames:
        problems.append(
            f"{EPISODE_ENDS} ends at row {values[-1]}, the arrays have {frames} rows: expected the last "
            f"episode to end at {frames} ("
            + ("past the end)" if values[-1] > frames else "rows in no episode)")
        )
    return problems
