"""Pair video frames and pad frames on the host clock.

Rate `video`: one pair per video frame; rate `tactile`: one pair per left-pad frame inside the
video (with the nearest video frame). Each pad contributes the frame NEAREST in host time to
the sample time (not the latest at-or-before: that makes pairs late by half a pad period on
average). `dt` = pad frame time - sample time. A pair is a gap when either pad's nearest frame
is more than `gap_pad_periods` pad periods away (a run of drops, or outside the pad log).
The pair's `tactile_time_ns` is the mean of its two pad frames' times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from touchwild.formats.params import Params


class PairingParams(Params):
    rate: Literal["video", "tactile"] = "video"  # "video": every video frame; "tactile": every left-pad frame
    gap_pad_periods: float = Field(1.0, gt=0)


@dataclass
class Pairs:
    frame_index: np.ndarray  # (P,) int32
    image_time_ns: np.ndarray  # (P,) int64
    tactile_time_ns: np.ndarray  # (P,) int64
    left_row: np.ndarray  # (P,) int32 row of the left TactileLog
    right_row: np.ndarray  # (P,) int32
    left_dt_ms: np.ndarray  # (P,) float32
    right_dt_ms: np.ndarray  # (P,) float32
    tactile_gap: np.ndarray  # (P,) bool

    def __len__(self) -> int:
        return len(self.frame_index)


def nearest(times_ns: np.ndarray, query_ns: np.ndarray) -> np.ndarray:
    """(Q,) index into `times_ns` (N,) of the element nearest each query; ties go to the earlier."""
    order = np.argsort(times_ns, kind="stable")
    sorted_t = times_ns[order]
    right = np.clip(np.searchsorted(sorted_t, query_ns, side="left"), 0, len(sorted_t) - 1)  # first >= q
    left = np.clip(right - 1, 0, len(sorted_t) - 1)
    pick_left = np.abs(query_ns - sorted_t[left]) <= np.abs(sorted_t[right] - query_ns)
    return order[np.where(pick_left, left, right)]


def pad_period_ns(times_ns: np.ndarray) -> float:
    """Median spacing of a pad's frames (ns); drops and resets do not move a median."""
    d = np.diff(np.sort(times_ns))
    d = d[d > 0]
    return float(np.median(d)) if len(d) else float("inf")


def pair_frames(
    image_time_ns: np.ndarray,
    left_time_ns: np.ndarray,
    right_time_ns: np.ndarray,
    params: PairingParams = PairingParams(),
) -> Pairs:
    """Pairs for one demo. `image_time_ns` (F,) per video frame; pad times (NL,), (NR,) per log row."""
    if len(left_time_ns) == 0 or len(right_time_ns) == 0 or len(image_time_ns) == 0:
        raise ValueError("pairing needs video frames and frames from both pads")
    frames = np.arange(len(image_time_ns), dtype=np.int64)
    if params.rate == "video":
        sample_ns = image_time_ns
    else:
        inside = (left_time_ns >= image_time_ns[0]) & (left_time_ns <= image_time_ns[-1])
        sample_ns = np.sort(left_time_ns[inside])
        frames = nearest(image_time_ns, sample_ns)
    left = nearest(left_time_ns, sample_ns)
    right = nearest(right_time_ns, sample_ns)
    left_dt = left_time_ns[left] - sample_ns  # (P,) ns
    right_dt = right_time_ns[right] - sample_ns
    gap = (np.abs(left_dt) > params.gap_pad_periods * pad_period_ns(left_time_ns)) | (
        np.abs(right_dt) > params.gap_pad_periods * pad_period_ns(right_time_ns)
    )
    tactile_ns = (
        left_time_ns[left] // 2
        + right_time_ns[right] // 2
        + (left_time_ns[left] % 2 + right_time_ns[right] % 2) // 2
    )
    return Pairs(
        frame_index=frames.astype(np.int32),
        image_time_ns=image_time_ns[frames].astype(np.int64),
        tactile_time_ns=tactile_ns.astype(np.int64),
        left_row=left.astype(np.int32),
        right_row=right.astype(np.int32),
        left_dt_ms=(left_dt / 1e6).astype(np.float32),
        right_dt_ms=(right_dt / 1e6).astype(np.float32),
        tactile_gap=gap,
    )
