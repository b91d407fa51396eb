"""`reports/index.html`, the front page: what ran and its headline numbers, then the recordings,
pretraining, policies, evaluations (each rollout video inline) and the paper's tables.

Built from the paper_report stage's inputs only (`inputs`: evaluate, policy, dataset, sync,
pretraining, losses, videos); every link and image is relative to the page's folder, and a figure
an earlier stage did not write is named, never replaced.
"""

from __future__ import annotations

import html
import os
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from touchwild.formats.dataset import EPISODES_TABLE, QUARANTINE_TABLE
from touchwild.pipeline.stages.sync_report import CONTACT_SHEET, SYNC_FIGURE

STYLE = (
    "body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;line-height:1.4}"
    "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 6px}"
    ".wide{overflow-x:auto}.paper{color:#777;font-size:85%}.cards{display:flex;flex-wrap:wrap;gap:1em}"
    "figure{margin:0;max-width:100%}figcaption{font-size:90%}img,video{max-width:100%;height:auto}"
    "td{vertical-align:top}nav a{margin-right:1em}"
    ".recording img{max-width:460px;max-height:320px;width:auto}"  # thumbnails; each links to its figure
)
VIDEO_NAME = re.compile(r"^(?P<label>success|failure)_seed(?P<seed>\d+)$")  # evaluate's video names
SECTIONS = ("recordings", "pretraining", "policies", "evaluations", "tables")


@dataclass(frozen=True)
class RunFacts:
    """What ran, for the page's first lines."""

    params_file: str
    commit: str
    date: str  # the page's build time, UTC
    smoke: bool  # fewer episodes per cell than the paper's 20


def front_page(root: Path, inputs: dict[str, Path], summaries: dict, facts: RunFacts, table: str) -> str:
    """The page's HTML; `summaries`: each evaluation's summary.json by name, `table`: the main
    table's HTML (each cell with its 95 % interval)."""
    root = Path(root)
    body = [
        _what_ran(inputs, summaries, facts),
        "<nav>" + "".join(f'<a href="#{s}">{s}</a>' for s in SECTIONS) + "</nav>",
        "<h2>Headline numbers</h2>",
        _dataset_lines(root, inputs["dataset"]),
        f'<div class="wide">{table}</div>',
        _recordings(root, inputs["sync"]),
        _summary_section(root, "pretraining", "Pretraining", inputs["pretraining"], "data_size.png"),
        _summary_section(root, "policies", "Policies", inputs["losses"], "loss_curves.png"),
        _evaluations(root, inputs["evaluate"], inputs["videos"], summaries),
        '<h2 id="tables">The paper\'s tables</h2><p>'
        + _link(root, root / "paper" / "index.html", "The paper's tables and figures, in simulation")
        + " ("
        + _link(root, root / "paper" / "README.md", "Markdown")
        + ")</p>",
    ]
    return (
        '<!doctype html><html><head><meta charset="utf-8"><title>touchwild reports</title>'
        f"<style>{STYLE}</style></head><body><h1>touchwild reports</h1>{''.join(body)}</body></html>\n"
    )


def _what_ran(inputs: dict[str, Path], summaries: dict, facts: RunFacts) -> str:
    episodes = sorted({s["episodes"] for s in summaries.values()})
    towers = sorted({_tower(p) for p in Path(inputs["policy"]).glob("*/policy_ema.safetensors")})
    size = (
        "Smoke-sized: fewer closed-loop episodes per cell than the paper's 20 real-robot trials"
        if facts.smoke
        else "Not smoke-sized: 20 or more episodes per cell (the paper: 20 real-robot trials)"
    )
    if towers:
        size += "; the policies' vision towers: " + ", ".join(towers)
        size += " (the paper's: ViT-B-16 at 224 px)"
    lines = [
        f"Ran: params {facts.params_file}, commit {facts.commit}, "
        f"{'/'.join(map(str, episodes)) or 'no'} episodes per cell in the simulated tasks, "
        f"evaluations: {len(summaries)}; page built {facts.date}.",
        size + ".",
    ]
    return "".join(f"<p>{html.escape(line)}</p>" for line in lines)


def _tower(policy_file: Path) -> str:
    """A policy's vision tower in words, from its file's header."""
    from touchwild.models.policy.config import read_policy_config

    vision = read_policy_config(policy_file).vision_tactile.vision
    if vision.kind == "cnn":
        return f"CNN at {vision.image_size_px} px"
    if vision.dims is not None:
        return f"ViT {vision.dims.layers} layers x {vision.dims.width} at {vision.image_size_px} px"
    return f"{vision.model_name} at {vision.image_size_px} px"


def _dataset_lines(root: Path, dataset: Path) -> str:
    """The dataset's episode counts by task, its quarantine and the QR clock's sync error."""
    import pyarrow.parquet as pq

    episodes_file, quarantine_file = Path(dataset) / EPISODES_TABLE, Path(dataset) / QUARANTINE_TABLE
    if not episodes_file.is_file():
        return f"<p>{html.escape(f'Dataset: {episodes_file} was not written; run `dvc repro dataset`')}</p>"
    episodes = pq.read_table(episodes_file).to_pylist()
    tasks: dict[str, int] = {}
    for row in episodes:
        tasks[row["task"]] = tasks.get(row["task"], 0) + 1
    kinds: dict[str, int] = {}
    if quarantine_file.is_file():
        for row in pq.read_table(quarantine_file, columns=["kind"]).to_pylist():
            kinds[row["kind"]] = kinds.get(row["kind"], 0) + 1
    counts = ", ".join(f"{task} {n}" for task, n in sorted(tasks.items()))
    held = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items())) or "none"
    lines = [f"Dataset: {len(episodes)} episodes ({counts}); quarantined entries: {held}."]
    uncertainty = sorted(r["qr_uncertainty_ms"] for r in episodes if r["qr_uncertainty_ms"] is not None)
    residual = sorted(r["qr_residual_p99_ms"] for r in episodes if r["qr_residual_p99_ms"] is not None)
    if uncertainty:
        lines.append(
            f"Sync error: QR clock uncertainty median {_median(uncertainty):.2f} ms "
            f"(worst {uncertainty[-1]:.2f} ms), QR fit residual p99 median {_median(residual):.2f} ms, "
            f"over {len(uncertainty)} episodes."
        )
    card = Path(dataset) / "README.md"
    text = "".join(f"<p>{html.escape(line)}</p>" for line in lines)
    return text + (f"<p>{_link(root, card, 'The dataset card')}</p>" if card.is_file() else "")


def _median(values: list[float]) -> float:
    middle = len(values) // 2
    return values[middle] if len(values) % 2 else (values[middle - 1] + values[middle]) / 2


def _recordings(root: Path, sync: Path) -> str:
    """One row per session: its sync figure and its contact sheet, each labelled."""
    rows = []
    for session in sorted(p for p in Path(sync).glob("*") if p.is_dir()):
        cells = [
            _figure(root, session / SYNC_FIGURE, "sync: QR clock fit and both pads' clock fits"),
            _figure(root, session / CONTACT_SHEET, "contact sheet: frames beside their tactile images"),
        ]
        cells_html = "".join(f"<td>{cell}</td>" for cell in cells)
        rows.append(f'<tr class="recording"><th>{html.escape(session.name)}</th>{cells_html}</tr>')
    head = '<h2 id="recordings">Recordings</h2>'
    if not rows:
        return head + f"<p>{html.escape(f'{sync}: no session figures; run `dvc repro sync_report`')}</p>"
    return head + '<div class="wide"><table>' + "".join(rows) + "</table></div>"


def _summary_section(root: Path, anchor: str, title: str, folder: Path, figure: str) -> str:
    links = [_link(root, p, p.name) for p in sorted(Path(folder).glob("*")) if p.suffix in (".md", ".csv")]
    return (
        f'<h2 id="{anchor}">{html.escape(title)}</h2>'
        + _figure(root, Path(folder) / figure, f"{title.lower()}: {figure}")
        + (f"<p>{' · '.join(links)}</p>" if links else "")
    )


def _evaluations(root: Path, evaluate: Path, videos: Path, summaries: dict) -> str:
    """Per evaluation: its Whole Task rate and end reasons, and each rollout video with its seed,
    end reason and stage marks (from `<evaluate>/<name>/episodes.parquet` where written)."""
    names = sorted(set(summaries) | {p.parent.name for p in Path(videos).glob("*/*.mp4")})
    parts = ['<h2 id="evaluations">Evaluations</h2>']
    for name in names:
        summary = summaries.get(name, {})
        parts.append(f"<h3>{html.escape(name)}</h3>")
        if summary:
            parts.append(f"<p>{html.escape(_rate_line(summary))}</p>")
        rows = _episode_rows(Path(evaluate) / name / "episodes.parquet")
        cards = [_video(root, video, rows, summary) for video in sorted((Path(videos) / name).glob("*.mp4"))]
        parts.append(f'<div class="cards">{"".join(cards)}</div>' if cards else "<p>no rollout video</p>")
    return "".join(parts)


def _rate_line(summary: dict) -> str:
    whole = summary["columns"].get("Whole Task")
    rate = (
        f"Whole Task {whole['successes']}/{whole['n']} [{whole['low']:.2f}, {whole['high']:.2f}]"
        if whole
        else ""
    )
    reasons = ", ".join(f"{k} {v}" for k, v in sorted(summary.get("end_reasons", {}).items()))
    task = summary.get("task", "")
    return "; ".join(part for part in (task, rate, f"end reasons: {reasons}" if reasons else "") if part)


def _episode_rows(path: Path) -> dict[int, dict]:
    import pyarrow.parquet as pq

    return {row["seed"]: row for row in pq.read_table(path).to_pylist()} if path.is_file() else {}


def _video(root: Path, video: Path, rows: dict[int, dict], summary: dict) -> str:
    match = VIDEO_NAME.match(video.stem)
    if not match:
        caption = video.stem
    else:
        seed = int(match["seed"])
        caption = f"{match['label']}, seed {seed}"
        row = rows.get(seed)
        if row:
            columns = list(summary.get("columns", {})) or [k for k, v in row.items() if isinstance(v, bool)]
            marks = ", ".join(f"{c} {'yes' if row[c] else 'no'}" for c in columns if c in row)
            caption += f": ended {row['end_reason']} at {row['duration_s']:.1f} s; {marks}"
    src = html.escape(_rel(root, video))
    return (
        f'<figure><video controls preload="auto" width="504" src="{src}"></video>'
        f"<figcaption>{html.escape(caption)} ({_link(root, video, 'file')})</figcaption></figure>"
    )


def _figure(root: Path, path: Path, label: str) -> str:
    """A thumbnail linking to the full figure, with its label; a missing one is named."""
    if not path.is_file():
        return f"<p>{html.escape(f'{label}: {path} was not written')}</p>"
    src = html.escape(_rel(root, path))
    return (
        f'<figure><a href="{src}"><img alt="{html.escape(label)}" src="{src}"></a>'
        f"<figcaption>{html.escape(label)}</figcaption></figure>"
    )


def _link(root: Path, path: Path, label: str) -> str:
    return f'<a href="{html.escape(_rel(root, path))}">{html.escape(label)}</a>'


def _rel(root: Path, path: Path) -> str:
    """`path` as a URL relative to the page's folder `root` (links kept: DVC may link outputs)."""
    return quote(Path(os.path.relpath(path, root)).as_posix())
