"""Splits by whole demo: disjoint, sized by the fractions, each key's side fixed by (seed, key)."""

import pytest

from touchwild.formats.dataset import split_demos

KEYS = [f"s{i // 3:02d}/demo_{i % 3:02d}" for i in range(300)]


def test_sides_are_disjoint_cover_every_key_and_follow_the_fractions():
    split = split_demos(KEYS, val_fraction=0.1, test_fraction=0.2, seed=42)
    sides = [set(split.train), set(split.val), set(split.test)]
    assert sum(len(s) for s in sides) == len(KEYS) and set().union(*sides) == set(KEYS)
    assert len(split.val) == pytest.approx(30, abs=15) and len(split.test) == pytest.approx(60, abs=20)


def test_a_keys_side_does_not_move_when_other_demos_come_or_go():
    full = split_demos(KEYS, 0.1, 0.2, seed=42)
    fewer = split_demos(KEYS[::2], 0.1, 0.2, seed=42)
    assert set(fewer.test) == set(full.test) & set(KEYS[::2])
    assert set(fewer.val) == set(full.val) & set(KEYS[::2])
    assert split_demos(KEYS, 0.1, 0.2, seed=7).test != full.test


def test_small_sets_still_get_one_demo_per_requested_side():
    split = split_demos(KEYS[:3], val_fraction=0.1, test_fraction=0.1)
    assert len(split.val) == len(split.test) == 1 and len(split.train) == 1
    with pytest.raises(ValueError, match="sum < 1"):
        split_demos(KEYS, 0.6, 0.5)


def test_two_demos_keep_one_for_training():
    split = split_demos(KEYS[:2], val_fraction=0.1, test_fraction=0.5)
    assert len(split.train) == 1 and len(split.test) == 1 and not split.val
