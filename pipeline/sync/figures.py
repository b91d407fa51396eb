"""Per-session sync figure: QR clock fit per demo, and each pad's clock fit (arrival - envelope).

`plot_sync(qr_session_dir, align_session_dir, out_png)` reads only what the stages wrote
(`<demo>.clock.json`, `pads.json`), so any caller (align, the report stage) can draw it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from touchwild.formats.atomic import atomic_path


def plot_sync(qr_session_dir: Path, align_session_dir: Path, out_png: Path) -> Path:
    """Write the figure; returns `out_png`."""
    clocks = [json.loads(p.read_text()) for p in sorted(Path(qr_session_dir).glob("*.clock.json"))]
    clocks = [c for c in clocks if c.get("status") == "ok"]
    pads_path = Path(align_session_dir) / "pads.json"
    pads = json.loads(pads_path.read_text()) if pads_path.is_file() else {}
    fig = Figure(figsize=(12, 4.2))  # no pyplot: no global figure registry, no GUI backend lookup
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    _plot_qr(axes[0], clocks)
    _plot_pads(axes[1], pads)
    fig.suptitle(
        Path(align_session_dir).name
        if not Path(align_session_dir).name.startswith(".")
        else Path(qr_session_dir).name
    )
    fig.subplots_adjust(
        left=0.06, right=0.99, bottom=0.12, top=0.86, wspace=0.18
    )  # fixed margins: tight_layout cost 0.8 s
    with atomic_path(Path(out_png)) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    return Path(out_png)


def _plot_qr(ax, clocks: list[dict]) -> None:
    """Per code: its lit interval (bar) and the fitted times of its first and last sightings (dots),
    relative to the lit start; a good fit keeps every dot inside its bar."""
    for k, clock in enumerate(clocks):
        codes = clock["codes"]
        lit = np.array(codes["lit_ms"], float)
        end = np.array([np.nan if x is None else x for x in codes["lit_end_ms"]], float)
        x = np.arange(len(lit)) + 0.3 * k
        ax.vlines(x, 0, end - lit, color=f"C{k}", alpha=0.25, lw=3)
        ax.plot(
            x,
            np.array(codes["first_ms"]) - lit,
            "v",
            ms=3,
            color=f"C{k}",
            label=f"{clock['demo_id']}: {clock['codes_read']} codes, {clock.get('method', 'interval')}, "
            f"±{clock['uncertainty_ms']:.1f} ms",
        )
        ax.plot(x, np.array(codes["last_ms"]) - lit, "^", ms=3, color=f"C{k}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("QR code (lead-in order)")
    ax.set_ylabel("fitted frame time - code lit (ms)")
    ax.set_title("QR clock fit: sightings inside lit intervals")
    if clocks:
        ax.legend(fontsize=7)


def _plot_pads(ax, pads: dict) -> None:
    """Arrival minus fitted envelope over the session: the floor at 0 is the envelope."""
    for k, side in enumerate(("left", "right")):
        pad = pads.get(side)
        if not pad:
            continue
        host = np.array(pad["figure"]["host_ns"], np.float64)
        lat = np.array(pad["figure"]["latency_ms"], float)
        ax.plot(
            (host - host[0]) / 1e9 if len(host) else host,
            lat,
            ".",
            ms=2,
            color=f"C{k}",
            label=f"{side}: drops {pad['drops']}, resets {pad['resets']}, "
            f"p99 {pad['residual_p99_ms']:.2f} ms",
        )
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("session time (s)")
    ax.set_ylabel("arrival - envelope (ms)")
    ax.set_title("pad clock fit: lower envelope")
    ax.legend(fontsize=7)
