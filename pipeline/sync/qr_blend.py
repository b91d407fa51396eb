"""How much of each frame's exposure each QR code filled: sub-frame timing from blended codes.

A frame exposed while the screen switched from code c to code c+1 records a blend of the two,
weighted by how long each was lit during the exposure. With the code region rectified to a
square patch, the patch is regressed on binary templates of c and its neighbours (each code's
template: the sign of the mean of its own normalised patches, in which it dominates):

    patch ≈ α + β_prev T_prev + β_own T_own + β_next T_next,   share_k = β_k / Σ β.

Only pixels inside modules (|template mean| > CONFIDENT) enter, so small misregistrations
between frames do not read as blending. A share of the next code w_n puts its lit time at
mid-exposure + x (1/2 - w_n), x the exposure (`display_lattice` uses this). Linear in
intensity: a camera's tone curve biases the shares a little; a rolling shutter averages them
over rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

PATCH_PX = 84
CONFIDENT = 0.5  # |mean normalised patch| above this: a pixel inside a module, not on its edge


@dataclass
class FrameCode:
    """A decoded frame's code and its rectified code patch."""

    index: int
    time_s: float
    encoded_ns: int
    patch: np.ndarray  # (PATCH_PX, PATCH_PX) float32, normalised (zero mean, unit std)


@dataclass(frozen=True)
class FrameShare:
    index: int
    time_s: float
    encoded_ns: int
    prev_ns: int | None  # the code before, when it was read and is the direct predecessor
    next_ns: int | None
    prev_share: float
    next_share: float
    fit_r2: float


def canonical_corners(points: np.ndarray) -> np.ndarray:
    """(4, 2) corners ordered top-left, top-right, bottom-right, bottom-left in the image."""
    p = np.asarray(points, np.float32).reshape(-1, 2)
    centre = p.mean(axis=0)
    order = np.argsort(
        np.arctan2(p[:, 1] - centre[1], p[:, 0] - centre[0])
    )  # clockwise from the left (y down)
    p = p[order]
    start = int(np.argmin(p.sum(axis=1)))
    return np.roll(p, -start, axis=0)


def rectify(gray: np.ndarray, corners: np.ndarray) -> np.ndarray | None:
    """The code region of `gray` (H, W) warped to a normalised (PATCH_PX, PATCH_PX) patch."""
    if len(corners) != 4:
        return None
    square = np.float32([[0, 0], [PATCH_PX, 0], [PATCH_PX, PATCH_PX], [0, PATCH_PX]])
    warp = cv2.getPerspectiveTransform(canonical_corners(corners), square)
    patch = cv2.warpPerspective(gray, warp, (PATCH_PX, PATCH_PX), flags=cv2.INTER_AREA).astype(np.float32)
    std = float(patch.std())
    return (patch - patch.mean()) / std if std > 1e-3 else None


def blend_shares(frames: list[FrameCode], code_period_ms: float) -> list[FrameShare]:
    """Shares of the neighbouring codes in every decoded frame with a usable patch."""
    by_code: dict[int, list[np.ndarray]] = {}
    for f in frames:
        by_code.setdefault(f.encoded_ns, []).append(f.patch)
    codes = sorted(by_code)
    means = {c: np.mean(by_code[c], axis=0).ravel() for c in codes}  # (S*S,)
    templates = {c: np.sign(m) for c, m in means.items()}  # (S*S,) ±1
    confident = {c: np.abs(m) > CONFIDENT for c, m in means.items()}  # (S*S,) away from module edges
    limit = 1.5 * code_period_ms * 1e6
    neighbour = {}
    for i, c in enumerate(codes):
        prev = codes[i - 1] if i > 0 and c - codes[i - 1] < limit else None
        nxt = codes[i + 1] if i + 1 < len(codes) and codes[i + 1] - c < limit else None
        neighbour[c] = (prev, nxt)
    shares = []
    for f in frames:
        prev, nxt = neighbour[f.encoded_ns]
        used = [f.encoded_ns] + [n for n in (prev, nxt) if n is not None]
        mask = np.logical_and.reduce([confident[c] for c in used])  # (S*S,)
        design = np.stack(
            [np.ones(int(mask.sum()))] + [templates[c][mask] for c in used], axis=1
        )  # (M, 2..4)
        y = f.patch.ravel()[mask]
        beta, *_ = np.linalg.lstsq(design, y, rcond=None)
        r2 = 1.0 - float(np.var(y - design @ beta)) / max(float(np.var(y)), 1e-9)
        weights = np.clip(beta[1:], 0.0, None)
        total = float(weights.sum()) or 1.0
        it = iter(weights[1:] / total)
        p_share = float(next(it)) if prev is not None else 0.0
        n_share = float(next(it)) if nxt is not None else 0.0
        shares.append(FrameShare(f.index, f.time_s, f.encoded_ns, prev, nxt, p_share, n_share, r2))
    return shares
