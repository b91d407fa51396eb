"""The paper report from evaluation summaries: cells beside the paper's numbers, best in bold,
missing evaluations shown as not run, orderings checked, CSV per table, the index page."""

from __future__ import annotations

import csv
import json

import yaml
from _metrics_checks import assert_headline
from click.testing import CliRunner

from touchwild.pipeline.cli import main
from touchwild.pipeline.evaluate.stats import wilson
from touchwild.pipeline.report.paper import COLUMNS

TUBE = "test_tube_collection"
SUCCESSES = {  # Whole Task-style successes out of 4 per column, per encoder, for the test tube only
    "vision_only": (4, 1, 0, 0),
    "without_cross_attention": (4, 2, 1, 1),
    "without_pretraining": (4, 3, 1, 1),
    "with_pretraining": (4, 3, 3, 2),
}


def _summaries(root):
    for encoder, counts in SUCCESSES.items():
        folder = root / f"{TUBE}-{encoder}"
        folder.mkdir(parents=True)
        columns = {c: wilson(k, 4).as_dict() for c, k in zip(COLUMNS[TUBE], counts)}
        (folder / "summary.json").write_text(json.dumps({"episodes": 4, "columns": columns}))


def test_tables_put_each_cell_beside_the_paper(tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    evaluate = tmp_path / "out" / "evaluate"
    _summaries(evaluate)
    folders = {
        name: tmp_path / name for name in ("policy", "dataset", "sync", "pretraining", "losses", "videos")
    }
    for folder in folders.values():
        folder.mkdir()
    (folders["videos"] / f"{TUBE}-with_pretraining").mkdir()
    (folders["videos"] / f"{TUBE}-with_pretraining" / "success_seed7.mp4").write_bytes(b"\0" * 10)
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"evaluate": {"episodes": 4, "runs": {"x": {"policy": "x"}}}}))
    reports = tmp_path / "reports"
    args = [
        "stage",
        "paper-report",
        "--evaluate",
        str(evaluate),
        "--out",
        str(reports),
        "--params",
        str(params),
        "--metrics",
        str(tmp_path / "paper_report.json"),
    ]
    args += [part for name, folder in folders.items() for part in (f"--{name}", str(folder))]
    result = CliRunner().invoke(main, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert assert_headline(tmp_path / "paper_report.json", "paper_report") == {"evaluations": len(SUCCESSES)}

    readme = (reports / "paper" / "README.md").read_text()
    best = wilson(2, 4)
    assert (
        f"**{best.value:.2f} [{best.low:.2f}, {best.high:.2f}]** / **0.85**" in readme
    )  # Whole Task, w/ pretraining
    assert "not run / 0.45" in readme  # pencil insertion's vision-only Whole Task: evaluated nowhere here
    assert "smoke-sized run" in readme and "4 closed-loop episodes per cell" in readme
    rows = list(csv.DictReader((reports / "paper" / "comparison.csv").open()))
    cell = next(
        r for r in rows if r["policy"] == "Vision-Only" and r["task"] == TUBE and r["column"] == "Reorient"
    )
    assert (int(cell["successes"]), int(cell["n"]), float(cell["paper"])) == (1, 4, 0.25)
    checks = json.loads((reports / "paper" / "comparison_orderings.json").read_text())
    assert len(checks) == 4 * 3 and all(
        c["holds"] for c in checks
    )  # the counts above follow the paper's order
    # Grasp: 4/4 everywhere (3 ties); each other column has one tie among its 3 pairs
    assert "agrees strictly on 6, ties on 6 (equal rates support neither order) and disagrees on 0" in readme
    assert "was not written" in readme  # the figures of stages that did not run are named, not faked
    index = (reports / "index.html").read_text()
    assert 'href="paper/index.html"' in index and "success_seed7.mp4" in index
    assert "<table>" in (reports / "paper" / "index.html").read_text()
    assert "Ours w/ Pretraining" in (reports / "paper" / "preview.md").read_text()


def test_the_low_epoch_panel_takes_each_epoch_from_the_evaluated_weights(tmp_path):
    from touchwild.pipeline.stages.paper_report import _ablation_panels

    policy = tmp_path / f"{TUBE}-with_pretraining"
    policy.mkdir()
    (policy / "run.json").write_text(json.dumps({"train": {"epochs": 4}}))
    final, early = wilson(3, 4).as_dict(), wilson(1, 4).as_dict()
    summaries = {
        f"{TUBE}-with_pretraining": {
            "policy": policy.name,
            "weights": "ema",
            "columns": {"Whole Task": final},
        },
        "early": {"policy": policy.name, "weights": "epoch_2", "columns": {"Whole Task": early}},
        "other": {"policy": f"{TUBE}-vision_only", "weights": "epoch_3", "columns": {"Whole Task": early}},
    }
    panels = _ablation_panels(summaries, tmp_path)
    assert panels["training epochs"]["with pretraining"] == [(4, final), (2, early)]
    assert panels["training epochs"]["without pretraining"] == []
