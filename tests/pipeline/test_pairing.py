"""Pairing on the host clock: nearest pad frame, no off-by-one, gaps, tactile rate."""

import numpy as np
import pytest

from touchwild.pipeline.sync.pairing import PairingParams, nearest, pair_frames

MS = 1_000_000


def test_nearest_picks_the_closer_neighbour_and_ties_go_earlier():
    t = np.array([0, 10, 20, 30]) * MS
    q = np.array([-5, 0, 4, 5, 6, 29, 31, 100]) * MS
    assert nearest(t, q).tolist() == [0, 0, 0, 0, 1, 3, 3, 3]


def test_frame_at_a_pad_time_pairs_with_that_frame_not_the_one_before():
    pad = np.arange(0, 1000, 43) * MS  # (24,)
    image = pad[3:10].copy()  # video frames exactly at pad frames 3..9
    pairs = pair_frames(image, pad, pad + 1)
    assert pairs.left_row.tolist() == list(range(3, 10))
    assert pairs.right_row.tolist() == list(range(3, 10))
    assert np.all(pairs.left_dt_ms == 0) and np.allclose(pairs.right_dt_ms, 1e-6)
    assert pairs.frame_index.tolist() == list(range(7)) and not pairs.tactile_gap.any()
    assert pairs.tactile_time_ns.tolist() == image.tolist()  # mean of t and t + 1 ns, floored


def test_gap_flag_after_a_run_of_drops_and_outside_the_log():
    pad = np.arange(0, 2000, 40) * MS
    pad = np.delete(pad, [20, 21, 22])  # 800, 840, 880 ms dropped: 760 and 920 remain
    image = np.array([100, 840, 1990, 2500]) * MS
    pairs = pair_frames(image, pad, np.arange(0, 2600, 40) * MS, PairingParams(gap_pad_periods=1.0))
    assert pairs.tactile_gap.tolist() == [False, True, False, True]
    assert pairs.left_dt_ms[1] == pytest.approx(-80.0)  # a tie: the earlier frame


def test_tactile_rate_one_row_per_left_frame_inside_the_video():
    image = (np.arange(0, 1000, 1000 / 60) * MS).astype(np.int64)  # 60 fps
    left = (np.arange(-200, 1300, 1000 / 23) * MS).astype(np.int64)
    right = left + 5 * MS
    pairs = pair_frames(image, left, right, PairingParams(rate="tactile"))
    inside = left[(left >= image[0]) & (left <= image[-1])]
    assert len(pairs) == len(inside)
    assert np.all(np.abs(pairs.image_time_ns - inside) <= (1000 / 120 + 0.01) * MS)
    assert np.all(pairs.left_dt_ms == 0) and np.allclose(pairs.right_dt_ms, 5.0)


def test_rate_must_be_known():
    with pytest.raises(ValueError, match="'video' or 'tactile'"):
        PairingParams(rate="sometimes")


def test_pads_on_different_clocks_each_pair_on_their_own_times():
    """Left and right pads 17 ms apart and at slightly different rates: each pad's row is the one
    nearest on its own times, and tactile_time_ns is the mean of the two (a pairing that took
    it from the left pad alone is 8.5 ms off here)."""
    image = (np.arange(0, 2000, 1000 / 60) * MS).astype(np.int64)  # (120,) 60 fps
    left = (np.arange(-100, 2100, 1000 / 23) * MS).astype(np.int64)
    right = (17 * MS + np.arange(-100, 2100, 1000 / 22.9) * MS).astype(np.int64)
    pairs = pair_frames(image, left, right)
    want_left = np.argmin(
        np.abs(left[None, :] - image[:, None]), axis=1
    )  # (120,) first minimum: ties earlier
    want_right = np.argmin(np.abs(right[None, :] - image[:, None]), axis=1)
    assert pairs.left_row.tolist() == want_left.tolist() and pairs.right_row.tolist() == want_right.tolist()
    np.testing.assert_array_equal(pairs.tactile_time_ns, (left[want_left] + right[want_right]) // 2)
    assert np.abs(pairs.tactile_time_ns - left[want_left]).max() > 5 * MS
    np.testing.assert_allclose(pairs.right_dt_ms, (right[want_right] - image) / 1e6, atol=1e-3)
