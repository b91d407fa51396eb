"""paper_report stage: every paper table and figure, regenerated in simulation, and the index page.

Reads the evaluation summaries (`out/evaluate/<name>/summary.json`), the policies (attention maps
after fine-tuning, on validation frames of the dataset) and the figures of the earlier report
stages; writes `<out>/paper/` (README.md, a self-contained index.html with the tables and PNG
figures, one CSV per table, preview.md: the main table for Dagster) and `<out>/index.html`, the
front page (`pipeline.report.index_page`).
Each cell is the simulated success rate with its 95 % Wilson interval beside the paper's number;
missing evaluations are "not run". The text says where the orderings agree with the paper's.
"""

from __future__ import annotations

import base64
import html
import json
import shutil
from datetime import UTC, datetime
from pathlib import Path

import click

from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.pipeline.stages.evaluate import EvaluateParams

STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
    "table{border-collapse:collapse;margin:1em 0}"
    "td,th{border:1px solid #ccc;padding:4px 8px;text-align:center}"
    "caption{font-weight:bold;text-align:left}.paper{color:#777;font-size:85%}img{max-width:100%}"
)
TUBE = "test_tube_collection"


class Section:
    """One part of the report, as Markdown and as HTML."""

    def __init__(self, title: str):
        self.title, self.md, self.html = title, [f"## {title}\n"], [f"<h2>{html.escape(title)}</h2>"]

    def text(self, text: str) -> None:
        self.md.append(text + "\n")
        self.html.append(f"<p>{html.escape(text)}</p>")

    def figure(self, path: Path, folder: Path, alt: str) -> None:
        """Copy `path` into `folder` (beside the page) and show it; a missing figure is named."""
        if not path.is_file():
            self.text(f"({alt}: {path} was not written; run the stage that draws it)")
            return
        if path.parent != folder:
            shutil.copyfile(path, folder / path.name)
        data = base64.b64encode(path.read_bytes()).decode()
        self.md.append(f"![{alt}]({path.name})\n")
        self.html.append(f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">')


def _caption(summaries: dict, params_file: Path | None, commit: str, smoke: bool) -> str:
    episodes = sorted({s["episodes"] for s in summaries.values()})
    size = "smoke-sized run on CPU, tiny models: not the paper's setting" if smoke else "the profile's sizes"
    return (
        f"Profile `{params_file}` ({size}); commit {commit}; {'/'.join(map(str, episodes)) or 'no'} "
        "closed-loop episodes per cell in the simulated tasks (the paper: 20 real-robot trials)."
    )


def _ordering_text(checks: list[dict]) -> list[str]:
    strict = sum(c["holds"] and not c["tie"] for c in checks)
    ties = sum(c["tie"] for c in checks)
    lines = [
        f"The paper's ordering (with pretraining >= without >= without cross-attention >= vision only), "
        f"over {len(checks)} adjacent pairs (task x column, point estimates): the simulation agrees "
        f"strictly on {strict}, ties on {ties} (equal rates support neither order) and disagrees on "
        f"{len(checks) - strict - ties}; {sum(c['separated'] for c in checks)} pairs are separated by "
        "their 95 % intervals."
    ]
    broken = [c for c in checks if not c["holds"]]
    for c in broken[:12]:
        lines.append(
            f"Disagrees: {c['task']} {c['column']}: {c['pair']} is {c['sim'][0]:.2f} vs {c['sim'][1]:.2f} "
            f"({'separated' if c['separated'] else 'within the intervals'})."
        )
    if len(broken) > 12:
        lines.append(f"... and {len(broken) - 12} more pairs (comparison_orderings.json).")
    return lines


def _ablation_panels(summaries: dict, policies: Path) -> dict:
    """Whole Task of the test-tube policies at fewer demos and at kept epochs, with and without
    pretraining: {axis: {line label: [(x, rate dict)]}}."""
    panels = {"training demos": {}, "training epochs": {}}
    for kind in ("with_pretraining", "without_pretraining"):
        final = summaries.get(f"{TUBE}-{kind}")
        data = _json(policies / f"{TUBE}-{kind}" / "data.json")
        full_demos = len(data.get("train", [])) if data else None
        demos = [(full_demos, final["columns"]["Whole Task"])] if final and full_demos else []
        for name, summary in summaries.items():
            if name.startswith(f"{TUBE}-{kind}-demos_"):
                demos.append((int(name.rsplit("_", 1)[1]), summary["columns"]["Whole Task"]))
        epochs = []
        run = _json(policies / f"{TUBE}-{kind}" / "run.json")
        if final and run:
            epochs.append((run["train"]["epochs"], final["columns"]["Whole Task"]))
        for summary in summaries.values():  # the evaluations of this policy's kept epochs
            if summary.get("policy") == f"{TUBE}-{kind}" and summary["weights"].startswith("epoch_"):
                epochs.append(
                    (int(summary["weights"].removeprefix("epoch_")), summary["columns"]["Whole Task"])
                )
        label = kind.replace("_", " ")
        panels["training demos"][label], panels["training epochs"][label] = demos, epochs
    return panels


def _json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _attention(policies: Path, dataset: Path, out: Path) -> Path | None:
    """ViT attention of the test-tube policies with and without pretraining on the same validation frames."""
    import torch

    from touchwild.formats.dataset import open_dataset
    from touchwild.models.policy import Policy
    from touchwild.models.reader import PairSamples
    from touchwild.pipeline.pretrain.figures import attention_grid

    files = {
        k: policies / f"{TUBE}-{k}" / "policy_ema.safetensors"
        for k in ("with_pretraining", "without_pretraining")
    }
    data = _json(policies / f"{TUBE}-with_pretraining" / "data.json")
    if not all(f.is_file() for f in files.values()) or not data:
        return None
    keys = data["val"] or data["train"]
    pairs = PairSamples(open_dataset(dataset), keys[:1])
    picks = [pairs[i]["image"] for i in range(0, len(pairs), max(1, len(pairs) // 6))][:6]
    towers = {}
    for kind, path in files.items():
        encoder = Policy.load(path).obs_encoder
        towers[kind.replace("_", " ")] = encoder.encoder.vision
    title = "Last-layer CLS attention after fine-tuning (test tube, validation frames)"
    return attention_grid(towers, torch.stack(picks), out / "attention_after_finetuning.png", title)


def main(run: StageRun) -> None:
    from touchwild.formats.atomic import atomic_write_text
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.report.figures import ablation_figure
    from touchwild.pipeline.report.index_page import RunFacts, front_page
    from touchwild.pipeline.report.paper import TABLES
    from touchwild.pipeline.report.tables import (
        csv_text,
        fill,
        html_table,
        markdown,
        orderings,
        read_summaries,
    )
    from touchwild.pipeline.tracking import git_commit, repo_root, stage_run

    root, inputs = Path(run.out), {k: Path(v) for k, v in run.inputs.items()}
    paper = root / "paper"
    paper.mkdir(parents=True, exist_ok=True)
    summaries = read_summaries(inputs["evaluate"])
    if not summaries:
        raise click.ClickException(
            f"{inputs['evaluate']}: no evaluation summary; run `dvc repro evaluate` first"
        )
    commit = git_commit(repo_root())
    smoke = min(s["episodes"] for s in summaries.values()) < 20  # an evaluation may give its own
    caption = _caption(summaries, run.params_file, commit, smoke)
    sections = []
    tables = {}
    for number, build in enumerate(TABLES, start=1):
        table = fill(build(), summaries)
        tables[table.spec.key] = table
        section = Section(f"{number}. {table.spec.title}")
        section.md.append(markdown(table, caption))
        section.html.append(html_table(table, caption))
        atomic_write_text(paper / f"{table.spec.key}.csv", csv_text(table))
        if table.spec.key == "comparison":
            checks = orderings(table)
            atomic_write_text(paper / "comparison_orderings.json", json.dumps(checks, indent=1) + "\n")
            for line in _ordering_text(checks):
                section.text(line)
        sections.append(section)
    ablation = ablation_figure(
        _ablation_panels(summaries, inputs["policy"]),
        paper / "low_data_low_epoch.png",
        "Test tube, with vs without pretraining",
    )
    attention = (
        _attention(inputs["policy"], inputs["dataset"], paper) or paper / "attention_after_finetuning.png"
    )
    figures = [
        ("4. Low-data and low-epoch regimes (test tube)", ablation, "low data and low epoch"),
        ("5. Pretraining data size", inputs["pretraining"] / "data_size.png", "test MSE vs demos"),
        ("6. Downstream training loss", inputs["losses"] / "loss_curves.png", "training loss"),
        ("7. Attention maps after fine-tuning", attention, "attention after fine-tuning"),
    ]
    for title, path, alt in figures:
        section = Section(title)
        section.figure(path, paper, alt)
        sections.append(section)
    videos = Section("Rollout videos")
    for video in sorted(inputs["videos"].rglob("*.mp4")):
        rel = f"../{inputs['videos'].name}/{video.relative_to(inputs['videos']).as_posix()}"
        videos.md.append(f"- [{video.parent.name}: {video.stem}]({rel})")
        videos.html.append(
            f'<p><a href="{html.escape(rel)}">{html.escape(video.parent.name)}: {video.stem}</a></p>'
        )
    sections.append(videos)

    head = "# The paper's tables and figures, in simulation\n\n" + caption + "\n\n"
    atomic_write_text(paper / "README.md", head + "\n".join("\n".join(s.md) for s in sections))
    atomic_write_text(paper / "preview.md", markdown(tables["comparison"], caption))
    body = "\n".join("\n".join(s.html) for s in sections)
    atomic_write_text(
        paper / "index.html", _page("touchwild: the paper's tables in simulation", caption, body)
    )
    facts = RunFacts(str(run.params_file), commit, datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), smoke)
    headline = html_table(tables["comparison"], "")
    atomic_write_text(root / "index.html", front_page(root, inputs, summaries, facts, headline))
    with stage_run("paper_report", params={"evaluations": sorted(summaries)}) as tracked:
        for path in (paper / "index.html", paper / "README.md", root / "index.html"):
            tracked.log_artifact(path)
    write_metrics(run.metrics, {"evaluations": len(summaries)})  # their rates: out/metrics/evaluate/
    click.echo(f"paper_report: {len(summaries)} evaluations -> {paper / 'index.html'}, {root / 'index.html'}")


def _page(title: str, caption: str, body: str) -> str:
    return (
        f'<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1><p>{html.escape(caption)}</p>"
        f"{body}</body></html>\n"
    )


STAGE = Stage(
    name="paper_report",
    help="The paper's tables and figures from the evaluations, and reports/index.html.",
    main=main,
    inputs=("evaluate", "policy", "dataset", "sync", "pretraining", "losses", "videos"),
    params=EvaluateParams,
    section="evaluate",
    code=(
        "touchwild.pipeline.stages.paper_report",
        "touchwild.pipeline.stages.sync_report",  # the front page names its figures
        "touchwild.pipeline.report",
    ),
    outputs=("paper", "index.html"),
)
