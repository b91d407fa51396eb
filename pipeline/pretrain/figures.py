"""Stage-1 figures, as the paper's qualitative figure shows them.

- `reconstruction_grid`: per sample a row of RGB, the masked tactile input, the reconstruction and
  the ground truth (tactile through the dataset's fixed colormap, masked patches grey);
- `attention_grid`: each image with the ViT's last-layer CLS-to-patch attention (mean over heads)
  laid over it;
- `mse_vs_demos`: test MSE against the number of pretraining demos, with the baselines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from touchwild.formats.atomic import atomic_path
from touchwild.formats.preprocess import colormap
from touchwild.models.mae import MAE
from touchwild.models.masking import random_masking
from touchwild.models.pretrain.quality import pixel_mask
from touchwild.models.tower import Tower

GREY = np.float32(0.5)


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def _rgb(image: torch.Tensor) -> np.ndarray:
    """(3, H, W) uint8, or float in [0, 1] -> (H, W, 3) as imshow takes either."""
    picture = image.permute(1, 2, 0).cpu()  # (H, W, 3)
    return (picture if image.dtype == torch.uint8 else picture.clamp(0, 1)).numpy()


def _tactile_rgb(tactile: np.ndarray, masked: np.ndarray | None = None) -> np.ndarray:
    """(24, 32) in [0, 1] -> (24, 32, 3) colormapped, grey where `masked`."""
    rgb = np.moveaxis(colormap(np.clip(tactile, 0, 1)), 0, -1)  # (24, 32, 3)
    if masked is not None:
        rgb[masked] = GREY
    return rgb


@torch.no_grad()
def reconstruction_grid(mae: MAE, batch: dict, path: Path, title: str, seed: int = 0, rows: int = 6) -> Path:
    """Draw up to `rows` samples of `batch` (image, masked input, reconstruction, truth) to `path`."""
    mae.eval()
    image, tactile = batch["image"][:rows], batch["tactile"][:rows]  # (R, 3, H, W), (R, 1, 24, 32)
    config = mae.config
    mask = random_masking(
        len(image),
        torch.Generator().manual_seed(seed),
        config.encoder.num_tactile_patches,
        config.mask_ratio_range,
        unmasked_share=0.0,
    )  # (R, L)
    reconstruction = mae(image, tactile, mask).reconstruction  # (R, 1, 24, 32)
    hidden = pixel_mask(mask, config.encoder.tactile_patch_px)[:, 0].numpy()  # (R, 24, 32)
    fig = Figure(figsize=(9, 1.9 * len(image)))
    FigureCanvasAgg(fig)
    panels = ("RGB", "masked tactile input", "reconstruction", "ground truth")
    for r in range(len(image)):
        truth, recon = tactile[r, 0].numpy(), reconstruction[r, 0].numpy()
        mse = float(((truth - recon) ** 2).mean())
        pictures = (_rgb(image[r]), _tactile_rgb(truth, hidden[r]), _tactile_rgb(recon), _tactile_rgb(truth))
        for c, picture in enumerate(pictures):
            ax = fig.add_subplot(len(image), 4, 4 * r + c + 1)
            ax.imshow(picture, interpolation="nearest")
            ax.set_xticks([]), ax.set_yticks([])
            if r == 0:
                ax.set_title(panels[c], fontsize=9)
            if c == 2:
                ax.set_xlabel(f"MSE {mse:.4f}", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


@torch.no_grad()
def attention_grid(towers: dict[str, Tower], images: torch.Tensor, path: Path, title: str,
                   columns: int = 6) -> Path | None:  # fmt: skip
    """The last ViT block's CLS attention on each patch (mean over heads) over each of `images`
    (B, 3, H, W): one row per named vision tower (e.g. one model, or policies with and without
    pretraining on the same frames). A tower without an attention map (`Tower.attention_map`
    None: the cnn kind) gets no row; with none left, no figure is drawn and None returned."""
    images = images[:columns]
    attention = {
        label: a for label, tower in towers.items() if (a := tower.attention_map(images)) is not None
    }
    if not attention:
        return None
    fig = Figure(figsize=(2.2 * len(images), 2.4 * len(attention) + 0.3))
    FigureCanvasAgg(fig)
    for row, (label, heads) in enumerate(attention.items()):
        weights = heads.mean(dim=1)  # (B, N)
        side = int(round(weights.shape[1] ** 0.5))
        maps = weights.reshape(-1, 1, side, side)  # (B, 1, gh, gw)
        maps = torch.nn.functional.interpolate(
            maps, size=images.shape[-2:], mode="bilinear", align_corners=False
        )
        for i in range(len(images)):
            ax = fig.add_subplot(len(attention), len(images), row * len(images) + i + 1)
            ax.imshow(_rgb(images[i]))
            heat = maps[i, 0].numpy()
            ax.imshow((heat - heat.min()) / max(float(np.ptp(heat)), 1e-12), cmap="inferno", alpha=0.5)
            ax.set_xticks([]), ax.set_yticks([])
            if i == 0 and len(attention) > 1:
                ax.set_ylabel(label, fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def mse_vs_demos(points: list[dict], path: Path, title: str) -> Path:
    """Test MSE against training demos: `points` of {"demos", "mse", "mse_mean", "mse_visible_kept"}."""
    points = sorted(points, key=lambda p: p["demos"])
    demos = [p["demos"] for p in points]
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(demos, [p["mse"] for p in points], "o-", label="visuo-tactile MAE (EMA)")
    ax.plot(demos, [p["mse_vision_only"] for p in points], "s--", label="MAE, every tactile patch masked")
    ax.plot(demos, [p["mse_mean"] for p in points], ":", color="grey", label="per-taxel training mean")
    ax.plot(
        demos, [p["mse_visible_kept"] for p in points], "-.", color="black", label="visible kept, rest mean"
    )
    ax.set_xlabel("pretraining demos")
    ax.set_ylabel("test reconstruction MSE")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
