"""`touchwild stage <name>`: one command per DVC stage (what each `dvc.yaml` stage runs).

Lazily loaded like the top-level CLI: add a stage with one line in STAGES.
"""

from __future__ import annotations

import click

from touchwild.pipeline.cli import LazyGroup

STAGES: dict[str, str] = {  # qr-decode and align: added by the sync code's owner
    "dataset": "touchwild.pipeline.commands.dataset:dataset",
    "sync-report": "touchwild.pipeline.commands.sync_report:sync_report",
}


@click.group(cls=LazyGroup, lazy=STAGES)
def stage() -> None:
    """Run one pipeline stage (as `dvc repro` does)."""
