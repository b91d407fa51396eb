"""The paper's tables filled with the evaluation stage's results: each cell the simulated success
rate with its 95 % Wilson interval beside the paper's number, the best of each column in bold (as
the paper bolds its best); as Markdown, HTML and CSV; and which of the paper's orderings hold.

Cells come from `out/evaluate/<evaluation>/summary.json` only: a missing evaluation is an empty
cell ("not run"), never a copied or invented number.
"""

from __future__ import annotations

import csv
import html
import io
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

from touchwild.pipeline.report.paper import COLUMNS, ENCODER_LABELS, PAPER_ORDER, TASK_TITLES, TableSpec


@dataclass(frozen=True)
class Cell:
    rate: dict | None  # {"successes", "n", "rate", "low", "high"}; None: not evaluated
    paper: float | None


@dataclass(frozen=True)
class FilledTable:
    spec: TableSpec
    cells: dict[tuple[str, str, str], Cell]  # (row label, task, column) -> cell

    def best(self, task: str, column: str, paper: bool) -> set[str]:
        """The row labels holding the column's highest value (simulated or the paper's); none
        where that value is 0 (a column of failures has no best)."""
        values = {}
        for row in self.spec.rows:
            cell = self.cells[(row.label, task, column)]
            value = cell.paper if paper else (cell.rate["rate"] if cell.rate else None)
            if value is not None:
                values[row.label] = value
        top = max(values.values(), default=None)
        return {label for label, value in values.items() if value == top} if top else set()


def read_summaries(evaluate_dir: Path) -> dict[str, dict]:
    """Every evaluation's summary.json under `evaluate_dir`, by name."""
    return {
        path.parent.name: json.loads(path.read_text())
        for path in sorted(Path(evaluate_dir).glob("*/summary.json"))
    }


def fill(spec: TableSpec, summaries: dict[str, dict]) -> FilledTable:
    cells = {}
    for row in spec.rows:
        for task in spec.tasks:
            summary = summaries.get(row.evaluations[task])
            paper = row.paper.get(task)
            for i, column in enumerate(COLUMNS[task]):
                rate = summary["columns"].get(column) if summary else None
                cells[(row.label, task, column)] = Cell(rate, paper[i] if paper else None)
    return FilledTable(spec, cells)


def _sim_text(cell: Cell) -> str:
    if cell.rate is None:
        return "not run"
    r = cell.rate
    return f"{r['rate']:.2f} [{r['low']:.2f}, {r['high']:.2f}]"


def _paper_text(cell: Cell) -> str:
    return "—" if cell.paper is None else f"{cell.paper:.2f}"


def markdown(table: FilledTable, caption_extra: str) -> str:
    """One Markdown table per task group: `sim [95 % CI] / paper`, the best of each in bold."""
    spec = table.spec
    out = [f"### {spec.title}\n", f"{spec.caption} {caption_extra}\n"]
    for task in spec.tasks:
        columns = COLUMNS[task]
        out.append(f"\n**{TASK_TITLES[task]}** (simulated [95 % Wilson interval] / paper)\n")
        out.append("| policy | " + " | ".join(columns) + " |")
        out.append("| --- | " + " | ".join("---" for _ in columns) + " |")
        for row in spec.rows:
            parts = []
            for column in columns:
                cell = table.cells[(row.label, task, column)]
                sim = _sim_text(cell)
                sim = f"**{sim}**" if cell.rate and row.label in table.best(task, column, False) else sim
                paper = _paper_text(cell)
                paper = (
                    f"**{paper}**"
                    if cell.paper is not None and row.label in table.best(task, column, True)
                    else paper
                )
                parts.append(f"{sim} / {paper}")
            out.append(f"| {row.label} | " + " | ".join(parts) + " |")
    return "\n".join(out) + "\n"


def html_table(table: FilledTable, caption_extra: str) -> str:
    """The same as `markdown`, as HTML (one <table> per task)."""
    spec = table.spec
    parts = [
        f"<h3>{html.escape(spec.title)}</h3>",
        f"<p>{html.escape(spec.caption + ' ' + caption_extra)}</p>",
    ]
    for task in spec.tasks:
        columns = COLUMNS[task]
        parts.append(f"<table><caption>{html.escape(TASK_TITLES[task])}</caption><tr><th>policy</th>")
        parts += [f"<th>{html.escape(c)}</th>" for c in columns]
        parts.append("</tr>")
        for row in spec.rows:
            parts.append(f"<tr><th>{html.escape(row.label)}</th>")
            for column in columns:
                cell = table.cells[(row.label, task, column)]
                sim = html.escape(_sim_text(cell))
                if cell.rate and row.label in table.best(task, column, False):
                    sim = f"<b>{sim}</b>"
                paper = html.escape(_paper_text(cell))
                if cell.paper is not None and row.label in table.best(task, column, True):
                    paper = f"<b>{paper}</b>"
                parts.append(f'<td>{sim}<br><span class="paper">paper {paper}</span></td>')
            parts.append("</tr>")
        parts.append("</table>")
    return "\n".join(parts)


def csv_text(table: FilledTable) -> str:
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(["policy", "task", "column", "successes", "n", "rate", "low", "high", "paper"])
    for (label, task, column), cell in table.cells.items():
        r = cell.rate or {}
        writer.writerow([label, task, column, r.get("successes"), r.get("n"), r.get("rate"), r.get("low"),
                         r.get("high"), cell.paper])  # fmt: skip
    return text.getvalue()


def orderings(table: FilledTable) -> list[dict]:
    """For each task and column of the comparison table, whether the paper's ordering (with
    pretraining >= without >= without cross-attention >= vision only) holds in simulation for each
    adjacent pair, by point estimate, and whether the intervals separate the pair."""
    labels = [ENCODER_LABELS[e] for e in PAPER_ORDER]
    checks = []
    for task in table.spec.tasks:
        for column in COLUMNS[task]:
            for better, worse in itertools.pairwise(labels):
                a, b = (table.cells[(label, task, column)].rate for label in (better, worse))
                if a is None or b is None:
                    continue
                checks.append(
                    {
                        "task": task,
                        "column": column,
                        "pair": f"{better} >= {worse}",
                        "holds": a["rate"] >= b["rate"],
                        "tie": a["rate"] == b["rate"],
                        "separated": a["low"] > b["high"] or b["low"] > a["high"],
                        "sim": (a["rate"], b["rate"]),
                    }
                )
    return checks
