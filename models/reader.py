"""The training readers of the processed dataset (DESIGN.md, "Training reads the dataset two ways").

Both stand on the dataset handle of the ground floor (`touchwild.formats.dataset.open_dataset`:
schema-checked open, episode selection by task or key, a seeded split by episode).

- :class:`PairSamples`: (image, tactile) pairs for stage 1, by index, decoded on access (in the
  DataLoader's workers); `models.pretrain.ShuffledBatches` draws them in a seeded order across
  every row group, resumable at any batch.
- :class:`EpisodeWindowDataset`: windows inside one episode for stage 2, `obs_horizon` rows up
  to an anchor and `action_horizon` rows from it, edge rows repeated at episode ends (as
  diffusion_policy's SequenceSampler pads), with masks saying which rows are padding. The
  observation is the policy's (`touchwild.formats.observation.policy_observation`, the converter
  the closed-loop env uses too).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch
from torch.utils.data import Dataset

from touchwild.formats.actions import POSE_DIM
from touchwild.formats.dataset import DatasetHandle
from touchwild.formats.observation import image_obs, policy_observation, tactile_obs
from touchwild.formats.pads import TACTILE_SHAPE, TACTILE_TAXELS
from touchwild.formats.preprocess import decode_jpeg

__all__ = ["EpisodeWindowDataset", "PairSamples", "WindowSpec", "window_rows"]


def _image_tensor(jpeg: bytes) -> torch.Tensor:
    """JPEG bytes -> (3, H, W) float32 in [0, 1]."""
    return torch.from_numpy(image_obs(decode_jpeg(jpeg)))  # numpy: far cheaper than torch for one image


def _tactile_array(column: pa.FixedSizeListArray | pa.ChunkedArray) -> np.ndarray:
    """A tactile column (N rows of 768) -> (N, 1, 24, 32) float32."""
    flat = pc.list_flatten(column).to_numpy(zero_copy_only=False)  # (N * 768,)
    return tactile_obs(flat.reshape(-1, TACTILE_TAXELS))


class PairSamples(Dataset):
    """(image (3, S, S) float32 in [0, 1], tactile (1, 24, 32) float32) pairs for stage 1, by index.

    Holds the episodes' `image_jpeg` and `tactile` columns as read (JPEG still encoded, ~15 KB a
    sample at 224 px) and decodes an item when asked, so DataLoader workers do the decoding and
    any order (`models.pretrain.ShuffledBatches`: a seeded permutation across every row of every
    row group) costs the same. `keys` selects episodes; `None` takes them all.
    """

    def __init__(self, dataset: DatasetHandle, keys: Sequence[str] | None = None):
        tables = [pq.read_table(path, columns=["image_jpeg", "tactile"]) for path in dataset.files(keys)]
        self.jpegs = pa.chunked_array([t.column("image_jpeg") for t in tables], pa.binary()).combine_chunks()
        tactile = [_tactile_array(t.column("tactile")) for t in tables]  # (N_i, 1, 24, 32) each
        self.tactile = np.concatenate(tactile) if tactile else np.zeros((0, 1, *TACTILE_SHAPE), np.float32)

    def __len__(self) -> int:
        return len(self.jpegs)

    def content_hash(self) -> str:
        """sha256 of every pair held, in order (what a training run saw), from memory, not disk."""
        digest = hashlib.sha256(self.tactile.tobytes())
        for buffer in self.jpegs.buffers():
            if buffer is not None:
                digest.update(buffer)
        return digest.hexdigest()

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {
            "image": _image_tensor(self.jpegs[index].as_py()),
            "tactile": torch.from_numpy(self.tactile[index]),
        }


@dataclass(frozen=True)
class WindowSpec:
    """Rows t-obs_horizon+1..t are observations, t..t+action_horizon-1 actions, for each anchor t."""

    obs_horizon: int = 2
    action_horizon: int = 16


def window_rows(
    length: int, anchor: int, spec: WindowSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(obs rows (To,), obs is_pad (To,), action rows (Ta,), action is_pad (Ta,)) in an episode of
    `length`.

    Rows outside the episode repeat its first or last row and are marked as padding.
    """
    obs = np.arange(anchor - spec.obs_horizon + 1, anchor + 1)
    act = np.arange(anchor, anchor + spec.action_horizon)
    return np.clip(obs, 0, length - 1), obs < 0, np.clip(act, 0, length - 1), act >= length


@dataclass
class _Episode:
    jpeg: pa.ChunkedArray | None  # (L,) JPEG bytes, None without images
    tactile: np.ndarray  # (L, 1, 24, 32) float32
    pose: np.ndarray  # (L, 7) float32, lost rows filled from the nearest valid one
    pose_valid: np.ndarray  # (L,) bool
    gripper_width: np.ndarray  # (L, 1) float32


def _fill_nearest(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Rows where `valid` is False take the nearest earlier valid row (or the first valid one)."""
    index = np.where(valid, np.arange(len(valid)), -1)
    index = np.maximum.accumulate(index)
    index[index < 0] = np.flatnonzero(valid)[0]
    return values[index]


class EpisodeWindowDataset(Dataset):
    """Windows inside one episode for stage 2 (one per anchor row); episodes are loaded once.

    Item: {"obs": the policy's observation (`formats.observation`: "image" (To, 3, 224, 224),
    "tactile" (To, 1, 24, 32), "pose" (To, 9) in the anchor row's frame, "gripper_width" (To, 1)),
    "action": {"pose" (Ta, 7) absolute, its first row the anchor's, "gripper_width" (Ta, 1)},
    "obs_is_pad" (To,), "action_is_pad" (Ta,), "pose_valid" (Ta,)}. Episodes without any pose
    are left out (counted in `skipped`).
    """

    def __init__(
        self,
        dataset: DatasetHandle,
        keys: Sequence[str] | None = None,
        spec: WindowSpec = WindowSpec(),
        with_images: bool = True,
    ):
        self.spec, self.with_images = spec, with_images
        self.episodes: list[_Episode] = []
        self.skipped: list[str] = []
        columns = ["frame_index", "tactile", "pose", "gripper_width"]
        columns += ["image_jpeg"] if with_images else []
        for key in keys if keys is not None else dataset.keys:
            table = dataset.episode(key, columns)
            valid = pc.is_valid(table.column("pose")).to_numpy(zero_copy_only=False)
            if not valid.any():
                self.skipped.append(key)
                continue
            no_pose = pa.scalar([0.0] * POSE_DIM, table.schema.field("pose").type)
            pose = pc.list_flatten(pc.fill_null(table.column("pose"), no_pose))
            pose = pose.to_numpy(zero_copy_only=False).astype(np.float32).reshape(-1, POSE_DIM)  # (L, 7)
            width = pc.fill_null(table.column("gripper_width"), 0.0).to_numpy(zero_copy_only=False)
            width = width.astype(np.float32)[:, None]  # (L, 1)
            self.episodes.append(
                _Episode(
                    table.column("image_jpeg") if with_images else None,
                    _tactile_array(table.column("tactile")),
                    _fill_nearest(pose, valid),
                    valid,
                    _fill_nearest(width, valid),
                )
            )
        self.index = [(e, t) for e, episode in enumerate(self.episodes) for t in range(len(episode.tactile))]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, item: int) -> dict:
        e, anchor = self.index[item]
        episode = self.episodes[e]
        obs_rows, obs_pad, act_rows, act_pad = window_rows(len(episode.tactile), anchor, self.spec)
        images = None
        if episode.jpeg is not None:
            images = np.stack([decode_jpeg(episode.jpeg[int(r)].as_py()) for r in obs_rows])  # (To, H, W, 3)
        obs = policy_observation(
            episode.tactile[obs_rows], episode.pose[obs_rows], episode.gripper_width[obs_rows, 0], images
        )
        return {
            "obs": {key: torch.from_numpy(value) for key, value in obs.items()},
            "action": {
                "pose": torch.from_numpy(episode.pose[act_rows]),
                "gripper_width": torch.from_numpy(episode.gripper_width[act_rows]),
            },
            "obs_is_pad": torch.from_numpy(obs_pad),
            "action_is_pad": torch.from_numpy(act_pad),
            "pose_valid": torch.from_numpy(episode.pose_valid[act_rows]),
        }
