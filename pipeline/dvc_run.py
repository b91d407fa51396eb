"""Run one DVC stage as `dvc repro --single-item <stage>`, streaming its output line by line.

Running the stage through DVC (never its command directly) keeps `dvc.lock`, the DVC cache and the
stage's MLflow run true whichever door started it. DVC holds a repository lock while it runs; when
another DVC process holds it ("Unable to acquire lock"), the run waits and retries with exponential
backoff instead of failing. DVC's closing advice to a terminal user (`git add dvc.lock`, `dvc push`)
is left out of the streamed output. The child starts in its own process group with default signal handlers
(a parent may have inherited ignored SIGINT/SIGTERM), and is stopped with its group if the caller
is interrupted.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

LOCK_MESSAGE = "Unable to acquire lock"
_TAIL_LINES = 40
# DVC's advice after a repro, for a terminal user (each header may be followed by tab-indented commands)
DVC_HINTS = (
    "To track the changes with git, run:",
    "To enable auto staging, run:",
    "Use `dvc push` to send your updates to remote storage.",
)


class StageRunError(RuntimeError):
    """`dvc repro` of a stage failed; the message holds its last lines of output."""


@dataclass(frozen=True)
class RetryPolicy:
    """How long to wait for DVC's repository lock: waits grow by `factor` up to `max_wait_s`."""

    attempts: int = 8
    first_wait_s: float = 2.0
    factor: float = 2.0
    max_wait_s: float = 60.0

    def waits_s(self) -> list[float]:
        return [min(self.first_wait_s * self.factor**i, self.max_wait_s) for i in range(self.attempts - 1)]


@dataclass(frozen=True)
class StageRun:
    stage: str
    started_at_s: float  # Unix time the successful attempt started
    duration_s: float
    attempts: int
    lines: int  # lines of output streamed


def reset_signals() -> None:
    """In a child before exec: default SIGINT/SIGTERM handlers, so the child can be stopped."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def child_env() -> dict[str, str]:
    """The environment for stage commands: this interpreter's scripts (`touchwild`, `dvc`) first."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.setdefault("TQDM_MININTERVAL", "5")  # fewer progress-bar redraws in the run log
    env["PYTHONUNBUFFERED"] = "1"
    return env


def stop_group(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """Stop `proc` and its process group: SIGTERM, then SIGKILL after `grace_s`."""
    if proc.poll() is not None:
        return
    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


def stream_lines(
    argv: list[str], cwd: Path, log: Callable[[str], None], tail: deque | None = None
) -> tuple[int, int]:
    """Run `argv`, passing each output line (a progress bar: its last state; DVC's hints left out)
    to `log`, and to `tail` where given; return (exit code, lines)."""
    proc = subprocess.Popen(
        argv,
        cwd=cwd,
        env=child_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=reset_signals,
    )
    lines, in_hint = 0, False
    try:
        # split on "\n" only (text mode would split a bar's "\r" redraws into lines of their own)
        for raw in io.TextIOWrapper(proc.stdout, errors="replace", newline="\n"):
            line = raw.rstrip("\n").rsplit("\r", 1)[-1].rstrip()  # a progress bar: its last state
            if not line:
                continue
            in_hint = line.startswith(DVC_HINTS) or (in_hint and line.startswith("\t"))
            if not in_hint:
                if tail is not None:
                    tail.append(line)
                log(line)
                lines += 1
        return proc.wait(), lines
    finally:
        stop_group(proc)
        proc.stdout.close()


def repro_stage(
    root: Path,
    stage: str,
    log: Callable[[str], None] = print,
    retry: RetryPolicy = RetryPolicy(),
    sleep: Callable[[float], None] = time.sleep,
) -> StageRun:
    """`dvc repro --single-item <stage>` in the DVC project at `root`; raise StageRunError on failure."""
    argv = [sys.executable, "-m", "dvc", "repro", "--single-item", stage]
    waits = retry.waits_s()
    attempt = 0
    while True:
        attempt += 1
        tail: deque[str] = deque(maxlen=_TAIL_LINES)
        started = time.time()
        log(f"$ dvc repro --single-item {stage}  (attempt {attempt}, in {root})")
        code, lines = stream_lines(argv, Path(root), log, tail)
        if code == 0:
            return StageRun(stage, started, time.time() - started, attempt, lines)
        locked = any(LOCK_MESSAGE in line for line in tail)
        if not locked or attempt > len(waits):
            last = "\n".join(tail)
            hint = (
                "another DVC process kept the repository lock; wait for it or remove a stale .dvc/tmp/lock"
                if locked
                else f"fix the stage and rerun `dvc repro {stage}`"
            )
            raise StageRunError(
                f"dvc repro {stage} in {root} exited with {code} after {attempt} "
                f"attempt(s); {hint}. Last output:\n{last}"
            )
        log(f"DVC repository locked by another process; retrying in {waits[attempt - 1]:.0f} s")
        sleep(waits[attempt - 1])
