"""Training windows built once and held, not rebuilt at every step.

`HeldWindows` holds windows without their images (~1.5 ms a window to build from the episode's
rows): the `state` oracle's training set, whose steps would otherwise wait on the reader.

With `PolicyTrainConfig.freeze_encoder` the encoder keeps its starting weights, so a frame's
features are the same at every step; `FeatureWindows` computes them for every frame the windows
observe (eval mode, no dropout: what the policy computes when it acts) and gives the windows with
"features" in place of "image" and "tactile". `Policy.condition` takes either form.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from touchwild.models.reader import EpisodeWindowDataset


class HeldWindows(Dataset):
    """`windows`' items `items` without their images or pads, each {"obs": {"pose" (To, 9),
    "gripper_width" (To, 1), and "state" (To, S) where the windows have it}, "action" (Ta, 10), ...},
    built once."""

    def __init__(self, windows: EpisodeWindowDataset, items: Sequence[int]):
        self.windows = [windows.low_dim_window(i) for i in items]
        for window in self.windows:
            del window["obs"]["tactile"]

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, index: int) -> dict:
        return self.windows[index]


class FeatureWindows(Dataset):
    """`windows`' items `items`, each {"obs": {"features" (To, F), "pose" (To, 9), "gripper_width"
    (To, 1)}, "action" (Ta, 10), ...}: the window without its images, the encoder's features of its
    observation steps beside it. `progress` wraps the iterable of frame batches (e.g. tqdm)."""

    def __init__(
        self,
        windows: EpisodeWindowDataset,
        items: Sequence[int],
        encoder: nn.Module,
        batch_size: int = 64,
        progress: Callable[[Iterable], Iterable] = iter,
    ):
        items = list(items)
        frames = [windows.obs_frames(i) for i in items]  # (episode, rows (To,)) per item
        keys = np.array([(e, r) for e, rows in frames for r in rows], np.int64).reshape(-1, 2)  # (N * To, 2)
        distinct, inverse = np.unique(keys, axis=0, return_inverse=True)  # (M, 2), (N * To,)
        self.step_frames = torch.from_numpy(inverse.reshape(len(items), -1))  # (N, To) into features
        self.features = encode_frames(windows, distinct, encoder, batch_size, progress)  # (M, F)
        self.low_dim = HeldWindows(windows, items)

    def __len__(self) -> int:
        return len(self.low_dim)

    def __getitem__(self, index: int) -> dict:
        window = self.low_dim[index]
        obs = {**window["obs"], "features": self.features[self.step_frames[index]]}  # features (To, F)
        return {**window, "obs": obs}


@torch.no_grad()
def encode_frames(
    windows: EpisodeWindowDataset,
    frames: np.ndarray,
    encoder: nn.Module,
    batch_size: int,
    progress: Callable[[Iterable], Iterable] = iter,
) -> torch.Tensor:
    """(episode, row) pairs (M, 2) -> the encoder's features (M, F) float32, on the CPU."""
    if not len(frames):
        raise ValueError("no frames to encode: the windows are empty")
    device = next(encoder.parameters()).device
    was_training = encoder.training
    encoder.eval()
    out = []
    for start in progress(range(0, len(frames), batch_size)):
        chunk = frames[start : start + batch_size]
        pieces = [windows.frames(int(e), chunk[chunk[:, 0] == e, 1]) for e in np.unique(chunk[:, 0])]
        image = torch.cat([p[0] for p in pieces]).to(device)  # (n, 3, S, S), rows in `chunk`'s order
        tactile = torch.cat([p[1] for p in pieces]).to(device)  # (n, 1, 24, 32)
        out.append(encoder(image, tactile).float().cpu())  # (n, F)
    encoder.train(was_training)
    return torch.cat(out)
