"""pretrain_report stage: every pretraining variant's test scores in one table, and the paper's
"test MSE against the amount of pretraining data" figure with the reconstructions at each size.

Reads `<pretrain>/<variant>/quality.json` for each variant of `pretrain.variants` and links the
figures in `<reports>/<variant>/`; writes
`<out>/variants.csv`, `<out>/data_size.png` and `<out>/README.md` (the table, the figure, and each
size's test reconstructions from `reports/pretrain/<variant>/`).
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import click

from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.pipeline.stages.pretrain import PretrainParams

COLUMNS = (
    "variant",
    "train_demos",
    "mse",
    "mse_fill",
    "mse_vision_only",
    "mse_mean",
    "mse_visible_kept",
    "ood_mse",
    "n",
)


def variant_rows(pretrain: Path, params: PretrainParams) -> list[dict]:
    """One row per variant with its test scores; a variant without quality.json is an error naming it."""
    rows = []
    for name in params.variants:
        path = Path(pretrain) / name / "quality.json"
        if not path.is_file():
            raise click.ClickException(f"{path}: missing; run `dvc repro pretrain@{name}` first")
        quality = json.loads(path.read_text())
        test, ood = quality["test"], quality.get("ood", {})
        rows.append(
            {
                "variant": name,
                "train_demos": quality["train_demos"],
                **{k: test[k] for k in COLUMNS[2:7]},
                "ood_mse": ood.get("mse"),
                "n": test["n"],
            }
        )
    return rows


def size_points(rows: list[dict], params: PretrainParams) -> list[dict]:
    """The rows of variants that change only the amount of data (the data-size curve)."""
    plain = {n for n, v in params.variants.items() if not v.exclude_tasks and v.fusion is None}
    return [{**r, "demos": r["train_demos"]} for r in rows if r["variant"] in plain]


def _table(rows: list[dict]) -> str:
    def cell(value) -> str:
        return "" if value is None else f"{value:.5f}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + " --- |" * len(COLUMNS)]
    best = min(r["mse"] for r in rows)
    for r in rows:
        cells = [cell(r[c]) for c in COLUMNS]
        cells[2] = f"**{cells[2]}**" if r["mse"] == best else cells[2]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(run: StageRun) -> None:
    from touchwild.formats.atomic import atomic_write_text
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.pretrain.figures import mse_vs_demos
    from touchwild.pipeline.tracking import stage_run

    out, figures = Path(run.out), Path(run.inputs["reports"])
    rows = variant_rows(run.inputs["pretrain"], run.params)
    points = size_points(rows, run.params)
    with stage_run("pretrain_report", params={"variants": list(run.params.variants)}) as tracked:
        out.mkdir(parents=True, exist_ok=True)
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(out / "variants.csv", buffer.getvalue())
        figure = mse_vs_demos(
            points, out / "data_size.png", "Test reconstruction MSE against pretraining demos"
        )
        shown = [
            p
            for p in sorted(points, key=lambda p: p["demos"])
            if (figures / p["variant"] / "reconstruction_test.png").is_file()
        ]
        pictures = "\n".join(
            f"- {p['demos']} demos (`{p['variant']}`): "
            f"![]({os.path.relpath(figures / p['variant'] / 'reconstruction_test.png', out)})"
            for p in shown
        )
        atomic_write_text(
            out / "README.md",
            "# Stage-1 pretraining variants\n\nTest split: the same whole demos "
            f"for every variant ({rows[0]['n']} samples). Lower is better; best in bold.\n\n"
            f"{_table(rows)}\n\n![test MSE against pretraining demos](data_size.png)\n\n"
            f"## Test reconstructions at each size\n\n{pictures}\n",
        )
        for path in (figure, out / "variants.csv", out / "README.md"):
            tracked.log_artifact(path)
        tracked.log_metrics({r["variant"]: {"test_mse": r["mse"]} for r in rows})
    best = min(rows, key=lambda r: r["mse"])
    write_metrics(  # every variant's scores: variants.csv
        run.metrics, {"variants": len(rows), "best_variant": best["variant"], "best_test_mse": best["mse"]}
    )
    click.echo(f"pretrain_report: {len(rows)} variants, {len(points)} on the data-size curve -> {out}")


STAGE = Stage(
    name="pretrain_report",
    help="All pretraining variants' test scores, and test MSE against the amount of pretraining data.",
    main=main,
    inputs=("pretrain", "reports"),
    params=PretrainParams,
    section="pretrain",
    code=("touchwild.pipeline.stages.pretrain_report", "touchwild.pipeline.pretrain.figures"),
)
