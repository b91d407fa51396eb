"""policy_report stage: every policy run in one table and the paper's downstream training-loss figure.

Reads `<curves>/<run>.json` (each policy run's metrics) and `<curves>/<run>_loss.csv` (its loss
per logged step) for every run of `policy.runs`; writes `<out>/runs.csv`, `<out>/loss_curves.png`
(one panel per task, training loss against epoch for each encoder, with and without pretraining
drawn bold as the paper's figure) and `<out>/README.md`.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import click

from touchwild.pipeline.policy.params import PolicyParams
from touchwild.pipeline.stage_record import Stage, StageRun

COLUMNS = ("run", "task", "encoder", "pretrain", "train_demos", "steps", "loss", "val_loss")
EMPHASIS = ("with_pretraining", "without_pretraining")  # the paper's figure compares these two


def run_rows(curves: Path, params: PolicyParams) -> tuple[list[dict], dict[str, list[dict]]]:
    """(one row per run, each run's loss rows); a run without its files is an error naming it."""
    rows, losses = [], {}
    for name, spec in params.runs.items():
        metrics, curve = Path(curves) / f"{name}.json", Path(curves) / f"{name}_loss.csv"
        for path in (metrics, curve):
            if not path.is_file():
                raise click.ClickException(f"{path}: missing; run `dvc repro policy@{name}` first")
        values = json.loads(metrics.read_text())
        rows.append(
            {
                **{k: values.get(k) for k in COLUMNS},
                "run": name,
                "task": spec.task,
                "encoder": spec.encoder,
                "pretrain": spec.pretrain,
            }
        )
        losses[name] = [
            {"epoch": float(r["epoch"]), "loss": float(r["loss"])}
            for r in csv.DictReader(curve.open())
            if r.get("loss") and r.get("epoch")
        ]
    return rows, losses


def loss_figure(rows: list[dict], losses: dict[str, list[dict]], path: Path) -> Path:
    """Training loss against epoch, one panel per task, one line per run (moving average of 5 logs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from touchwild.formats.atomic import atomic_write_bytes

    tasks = sorted({r["task"] for r in rows})
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for row in (r for r in rows if r["task"] == task):
            points = losses[row["run"]]
            if not points:
                continue
            epoch = np.array([p["epoch"] for p in points])
            loss = np.array([p["loss"] for p in points])
            smooth = np.convolve(loss, np.ones(5) / 5, mode="valid") if len(loss) >= 5 else loss
            bold = row["encoder"] in EMPHASIS
            style = {"lw": 2.2, "alpha": 1.0} if bold else {"lw": 1.0, "alpha": 0.6}
            ax.plot(epoch[len(epoch) - len(smooth) :], smooth, label=row["encoder"], **style)
        ax.set(title=task.replace("_", " "), xlabel="epoch", ylabel="training loss (denoising MSE)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.suptitle("Downstream policy training loss (with vs without pretraining in bold)")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def _markdown(rows: list[dict]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |\n| " + " | ".join("---" for _ in COLUMNS) + " |\n"
    cell = lambda v: f"{v:.4f}" if isinstance(v, float) else ("" if v is None else str(v))
    body = "".join("| " + " | ".join(cell(r[c]) for c in COLUMNS) + " |\n" for r in rows)
    return (
        "# Stage-2 policies\n\n"
        "Each run of `policy.runs` (params.yaml): its task, encoder, the pretraining variant it stands "
        "on, and its final training and validation loss (denoising MSE; the EMA policy on the "
        "validation demos). Loss is not success: the evaluation stage scores the policies closed-loop.\n\n"
        + head
        + body
        + "\n![training loss](loss_curves.png)\n"
    )


def main(run: StageRun) -> None:
    from touchwild.formats.atomic import atomic_write_text
    from touchwild.pipeline.commands.metrics_file import write_metrics

    params: PolicyParams = run.params
    rows, losses = run_rows(run.inputs["curves"], params)
    out = Path(run.out)
    out.mkdir(parents=True, exist_ok=True)
    table = io.StringIO()
    writer = csv.DictWriter(table, COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(out / "runs.csv", table.getvalue())
    loss_figure(rows, losses, out / "loss_curves.png")
    atomic_write_text(out / "README.md", _markdown(rows))
    write_metrics(run.metrics, {"runs": len(rows)})
    click.echo(f"policy_report: {len(rows)} runs -> {out}")


STAGE = Stage(
    name="policy_report",
    help="Every policy run's losses in one table and the downstream training-loss figure.",
    main=main,
    inputs=("curves",),
    params=PolicyParams,
    section="policy",
    code=("touchwild.pipeline.stages.policy_report",),
)
