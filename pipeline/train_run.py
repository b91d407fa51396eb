"""What the training stages (pretrain, policy) share: the device, torchrun's process group, and the
rule that an output folder's checkpoints are resumed only by the run that wrote them."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import click

from touchwild.formats.atomic import atomic_write_text

RUN_RECORD = "run.json"  # the identity (settings and data hash) of the run that owns the folder


def resolve_device(name: str) -> str:
    """ "auto" -> "cuda" where there is a GPU, else "cpu"; anything else as given."""
    import torch

    return ("cuda" if torch.cuda.is_available() else "cpu") if name == "auto" else name


def join_distributed(device: str) -> tuple[int, int]:
    """(rank, world size); joins the process group when started by torchrun."""
    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    return (dist.get_rank(), world) if world > 1 else (0, 1)


def resume_only_the_same_run(out: Path, identity: dict, code: tuple[str, ...]) -> None:
    """Keep `out`'s checkpoints for a resume only when they were written with these settings, data
    and source of the `code` modules (`run.json`); otherwise start afresh, saying why. (DVC re-runs
    a stage whose code changed: its finished checkpoints must not stand in for the new code's.)"""
    from touchwild.pipeline.session_cache import source_fingerprint

    identity = {**identity, "code": source_fingerprint(*code)}
    record = out / RUN_RECORD
    same = record.is_file() and json.loads(record.read_text()) == json.loads(json.dumps(identity))
    if not same and out.exists():
        click.echo(f"{out}: written with other settings, data or code; starting afresh")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record, json.dumps(identity, indent=1) + "\n")


class StepProgress:
    """A training loop's metrics logger (`models.training.MetricsLogger`) that forwards every call to
    `logger` and draws the run's steps as a progress bar, the last loss beside it, until the `with`
    block ends. Only rank 0 logs, so only its bar draws."""

    def __init__(self, logger, total_steps: int, desc: str, enabled: bool = True):
        from tqdm import tqdm

        self.logger = logger
        self.bar = tqdm(total=total_steps, desc=desc, unit="step", disable=not enabled)

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        self.logger.log_metrics(metrics, step)
        if "loss" in metrics:
            self.bar.set_postfix(loss=f"{metrics['loss']:.4f}", refresh=False)
        self.bar.update(step - self.bar.n)

    def __enter__(self) -> StepProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.bar.close()
