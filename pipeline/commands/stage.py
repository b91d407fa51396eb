"""`touchwild stage <name>`: one subcommand per pipeline stage, each defined in its own module."""

from __future__ import annotations

import click

from touchwild.pipeline.cli import LazyGroup

STAGES: dict[str, str] = {
    "qr-decode": "touchwild.pipeline.commands.qr_decode:qr_decode",
    "align": "touchwild.pipeline.commands.align:align",
    "dataset": "touchwild.pipeline.commands.dataset:dataset",
    "sync-report": "touchwild.pipeline.commands.sync_report:sync_report",
}


@click.group(cls=LazyGroup, lazy=STAGES)
def stage() -> None:
    """Run one pipeline stage (what each dvc.yaml stage calls)."""
