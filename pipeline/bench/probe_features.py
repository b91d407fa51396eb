"""The probes' features and fit, shared by `bench probe` (recorded sessions, `probe.py`) and its
downstream-task form (closed-loop episodes, `probe_tasks.py`).

- features: tactile (a calibrated frame and its change since the previous one), a 16x12 thumbnail
  of the image and a random-initialised 3-layer CNN's pooled features of it, each with its change
  since just before (slip is a change rather than a state);
- fit: closed-form ridge for several alphas from one eigendecomposition, alpha chosen by inner
  folds over demos, R^2 on held-out demos.
"""

from __future__ import annotations

import numpy as np

ALPHAS = 10.0 ** np.arange(-4, 3)
INNER_FOLDS = 4


def shrink(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) frame -> (72, 96, 3), area-averaged: what the image features start from."""
    import cv2

    return cv2.resize(image, (96, 72), interpolation=cv2.INTER_AREA)  # (72, 96, 3)


def with_change(now: np.ndarray, before: np.ndarray) -> np.ndarray:
    """Features of now and their change since just before: slip is a change, not a state."""
    return np.concatenate([now, now - before], axis=1)


def tactile_features(tactile: np.ndarray) -> np.ndarray:
    """(N, 2, 768) -> (N, 1536)."""
    return with_change(tactile[:, 0], tactile[:, 1])


def pixel_features(images: np.ndarray) -> np.ndarray:
    """(N, 2, 72, 96, 3) -> (N, 1152): 16x12 thumbnails, the simplest image feature."""
    small = images.reshape(len(images), 2, 12, 6, 16, 6, 3).mean(axis=(3, 5))  # (N, 2, 12, 16, 3)
    small = small.reshape(len(images), 2, -1) / 255.0
    return with_change(small[:, 0], small[:, 1])


def cnn_features(images: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N, 2, 72, 96, 3) -> (N, 1024): a random-init 3-layer CNN, pooled to 2x4 cells."""
    import torch
    from torch import nn

    torch.manual_seed(seed)
    net = nn.Sequential(
        nn.Conv2d(3, 16, 5, 2, 2),
        nn.ReLU(),
        nn.Conv2d(16, 32, 3, 2, 1),
        nn.ReLU(),
        nn.Conv2d(32, 64, 3, 2, 1),
        nn.ReLU(),
        nn.AdaptiveAvgPool2d((2, 4)),
        nn.Flatten(),
    )
    with torch.no_grad():
        x = torch.from_numpy(images.reshape(-1, 72, 96, 3)).permute(0, 3, 1, 2).float() / 255.0
        # x: (2N, 3, 72, 96)
        out = torch.cat([net(chunk) for chunk in x.split(256)]).numpy().reshape(len(images), 2, -1)
    return with_change(out[:, 0], out[:, 1])  # (N, 1024)


def ridge_fits(x: np.ndarray, y: np.ndarray, alphas) -> list[tuple[np.ndarray, float, np.ndarray, float]]:
    """Closed-form ridge for several alphas from one eigendecomposition of the Gram (or, with
    fewer rows than features, the kernel) matrix: [(weights, intercept, mean, scale)].

    Features are centred and divided by one global scale (per-feature scaling would blow up
    taxels that never moved in training); the penalty is ``alpha * n * |w|^2``.
    """
    mean = x.mean(axis=0)
    scale = float(np.sqrt(((x - mean) ** 2).mean())) + 1e-9
    z = (x - mean) / scale  # (n, d)
    yc = y - y.mean()
    if len(z) < z.shape[1]:  # dual form: the (n, n) kernel is the smaller matrix
        eigval, eigvec = np.linalg.eigh(z @ z.T)
        proj = eigvec.T @ yc
        weights = [z.T @ (eigvec @ (proj / (np.maximum(eigval, 0) + a * len(z)))) for a in alphas]
    else:
        eigval, eigvec = np.linalg.eigh(z.T @ z)  # (d,), (d, d)
        proj = eigvec.T @ (z.T @ yc)
        weights = [eigvec @ (proj / (np.maximum(eigval, 0) + a * len(z))) for a in alphas]
    return [(w, float(y.mean()), mean, scale) for w in weights]


def ridge_fit(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, float, np.ndarray, float]:
    return ridge_fits(x, y, [alpha])[0]


def ridge_predict(model, x: np.ndarray) -> np.ndarray:
    weights, intercept, mean, scale = model
    return ((x - mean) / scale) @ weights + intercept


def r2(y: np.ndarray, prediction: np.ndarray) -> float:
    return float(1.0 - np.sum((y - prediction) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12))


def probe_score(x: np.ndarray, y: np.ndarray, groups: np.ndarray, test: np.ndarray) -> float:
    """Held-out R^2; alpha chosen by 4-fold (by demo) R^2 inside the training demos."""
    train = ~test
    scores = np.zeros(len(ALPHAS))
    demos = np.unique(groups[train])
    for fold in np.array_split(demos, min(INNER_FOLDS, len(demos))):
        fit, val = train & ~np.isin(groups, fold), train & np.isin(groups, fold)
        if fit.sum() > 5 and val.sum() > 2:
            scores += [r2(y[val], ridge_predict(m, x[val])) for m in ridge_fits(x[fit], y[fit], ALPHAS)]
    alpha = ALPHAS[int(np.argmax(scores))]
    return r2(y[test], ridge_predict(ridge_fit(x[train], y[train], alpha), x[test]))
