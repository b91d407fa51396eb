"""Figures of the paper report: the low-data / low-epoch success figure and the attention maps of
fine-tuned policies."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from touchwild.formats.atomic import atomic_path


def success_points(ax, points: list[tuple[float, dict]], label: str, style: str) -> None:
    """Whole Task success against x with its Wilson interval as error bars; `points`: (x, rate dict)."""
    points = sorted(points, key=lambda p: p[0])
    x = [p[0] for p in points]
    y = [p[1]["rate"] for p in points]
    low = [p[1]["rate"] - p[1]["low"] for p in points]
    high = [p[1]["high"] - p[1]["rate"] for p in points]
    ax.errorbar(x, y, yerr=[low, high], fmt=style, capsize=3, label=label)


def ablation_figure(panels: dict[str, dict[str, list[tuple[float, dict]]]], path: Path, title: str) -> Path:
    """One panel per ablation axis (e.g. "training demos", "epochs"), one line per policy kind."""
    fig = Figure(figsize=(5.0 * len(panels), 3.6))
    FigureCanvasAgg(fig)
    for i, (axis, lines) in enumerate(panels.items()):
        ax = fig.add_subplot(1, len(panels), i + 1)
        drawn = [(label, points) for label, points in lines.items() if points]
        for (label, points), style in zip(drawn, ("o-", "s--", "^:")):
            success_points(ax, points, label, style)
        ax.set(xlabel=axis, ylabel="Whole Task success (95 % Wilson)", ylim=(-0.05, 1.05))
        if drawn:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "not evaluated", ha="center", transform=ax.transAxes)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path
