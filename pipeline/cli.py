"""The `touchwild` command line: one lazily loaded click command per module.

Each entry maps a command name to ``module:attribute``; the module is imported only
when its command runs, so `touchwild --help` stays fast (torch, mujoco and dagster
are not imported by it). To add a command, add one line to COMMANDS or BENCHMARKS.
"""

from __future__ import annotations

import importlib

import click

COMMANDS: dict[str, str] = {
    "ingest": "touchwild.pipeline.commands.ingest:ingest",
    "stage": "touchwild.pipeline.commands.stage:stage",
    "capture": "touchwild.pipeline.commands.capture:capture",
    "sim": "touchwild.pipeline.commands.sim:sim",
    "ui": "touchwild.pipeline.commands.ui:ui",
    "params": "touchwild.pipeline.commands.params:params",
    "metrics": "touchwild.pipeline.commands.metrics:metrics",
    "import": "touchwild.pipeline.commands.interop:import_",
    "export": "touchwild.pipeline.commands.interop:export",
    "view": "touchwild.pipeline.commands.view:view",
    "deploy": "touchwild.pipeline.commands.deploy:deploy",
}

BENCHMARKS: dict[str, str] = {
    "sync": "touchwild.pipeline.bench.sync:sync",
    "replay": "touchwild.pipeline.bench.replay:replay_command",
    "fit": "touchwild.pipeline.bench.fit:fit",
    "ingest": "touchwild.pipeline.bench.ingest:ingest",
    "capture": "touchwild.pipeline.bench.capture:capture",
    "sim": "touchwild.pipeline.bench.sim:sim",
    "probe": "touchwild.pipeline.bench.probe:probe",
    "pretrain": "touchwild.pipeline.bench.pretrain:pretrain",
    "policy": "touchwild.pipeline.bench.policy:policy",
    "repro": "touchwild.pipeline.bench.repro:repro",
    "deploy": "touchwild.pipeline.bench.deploy:deploy",
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def __init__(self, *args, lazy: dict[str, str], **kwargs):
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self.lazy))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.lazy:
            module_name, attribute = self.lazy[name].split(":")
            return getattr(importlib.import_module(module_name), attribute)
        return super().get_command(ctx, name)


@click.group(cls=LazyGroup, lazy=COMMANDS)
def main() -> None:
    """touchwild: visuo-tactile gripper recorder and cached learning pipeline."""


@main.group(cls=LazyGroup, lazy=BENCHMARKS)
def bench() -> None:
    """Benchmarks that print their figures against a baseline measured in the same run."""


if __name__ == "__main__":
    main()
