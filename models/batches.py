"""Where training batches come from: a source whose batch order is a function of (epoch, batch).

`train_mae` asks a `BatchSource` for epoch e from batch j on, so a resumed run sees the batches the
interrupted run would have seen. `ShuffledBatches` is one for any map-style dataset of
{"image", "tactile"} items; the DDP split is its job (the caller's concern), not the loop's.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Protocol

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

Batch = Mapping[str, torch.Tensor]  # "image" (B, 3, H, W) uint8 or [0, 1] float, "tactile" (B, 1, 24, 32)


class BatchSource(Protocol):
    def __len__(self) -> int:
        """Batches per epoch (on this rank)."""

    def epoch(self, epoch: int, start: int = 0) -> Iterable[Batch]:
        """The batches of `epoch` from batch `start` on; the same for the same arguments."""


class ShuffledBatches:
    """Seeded batches of a map-style dataset: epoch e permutes the items with rng([seed, e]), rank r
    of `world_size` takes every world_size-th item from r, the last partial batch is dropped."""

    def __init__(
        self,
        dataset: Dataset,
        batch_size: int,
        seed: int = 42,
        num_workers: int = 0,
        rank: int = 0,
        world_size: int = 1,
        pin_memory: bool = False,
    ):
        self.dataset, self.batch_size, self.seed = dataset, batch_size, seed
        self.num_workers, self.pin_memory = num_workers, pin_memory
        self.rank, self.world_size = rank, world_size
        size = len(dataset)
        if size // world_size < batch_size:
            raise ValueError(
                f"the training set has {size} samples, fewer than one batch of {batch_size} on "
                f"each of {world_size} rank(s); add data or lower the batch size"
            )

    def __len__(self) -> int:
        return len(self.dataset) // self.world_size // self.batch_size

    def indices(self, epoch: int) -> np.ndarray:
        """This rank's items of `epoch`, batch by batch: (len(self), batch_size) int64."""
        order = np.random.default_rng([self.seed, epoch]).permutation(len(self.dataset))
        mine = order[self.rank :: self.world_size][: len(self) * self.batch_size]
        return mine.reshape(len(self), self.batch_size)  # (batches, B)

    def epoch(self, epoch: int, start: int = 0) -> Iterable[Batch]:
        batches = self.indices(epoch)[start:].tolist()
        return DataLoader(
            self.dataset, batch_sampler=batches, num_workers=self.num_workers, pin_memory=self.pin_memory
        )
