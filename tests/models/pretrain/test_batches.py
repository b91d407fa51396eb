"""ShuffledBatches: the order is a function of (seed, epoch, batch); ranks get disjoint shares."""

from __future__ import annotations

import numpy as np
import torch
from _pretrain_fixtures import SyntheticPairs

from touchwild.models.pretrain import ShuffledBatches


def test_order_depends_on_seed_and_epoch_only_and_start_skips_batches():
    source = ShuffledBatches(SyntheticPairs(40), batch_size=8, seed=1)
    assert len(source) == 5
    again = ShuffledBatches(SyntheticPairs(40), batch_size=8, seed=1)
    np.testing.assert_array_equal(source.indices(3), again.indices(3))
    assert not np.array_equal(source.indices(0), source.indices(1))
    assert sorted(source.indices(0).ravel()) == list(range(40))
    full, tail = list(source.epoch(2)), list(source.epoch(2, start=3))
    assert len(tail) == 2
    for a, b in zip(full[3:], tail):
        assert torch.equal(a["tactile"], b["tactile"]) and a["image"].shape == (8, 3, 32, 32)


def test_ranks_share_an_epoch_without_overlap():
    pairs = SyntheticPairs(50)
    ranks = [ShuffledBatches(pairs, batch_size=4, seed=0, rank=r, world_size=3) for r in range(3)]
    assert {len(r) for r in ranks} == {4}  # 50 // 3 = 16 items each, 4 batches of 4
    shares = [set(r.indices(1).ravel()) for r in ranks]
    assert not (shares[0] & shares[1]) and not (shares[1] & shares[2]) and not (shares[0] & shares[2])
