"""`touchwild bench sim`: how fast the MuJoCo world simulates, renders and records, on one core.

Pinned to one CPU (and the software GL renderer to one thread), it measures, for one demo:
1. physics alone (the baseline): 2 ms steps per second, and its real-time factor;
2. physics + the wrist camera at 59.94 Hz + both pads at 23 Hz, as a recording samples them;
3. one demo of ``--duration-s`` recorded through the session recorder (MP4, CSVs, ground truth).
Prints each as steps/s and as a multiple of real time, by wall clock and by this process's CPU
time (on a shared machine other processes inflate the wall clock, not the CPU time); target:
recording faster than real time, judged on CPU time (one core's worth of work).
"""

from __future__ import annotations

import os
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import click

CAMERA_HZ = 59.94
PAD_HZ = 23.0


def _pin_one_core() -> int:
    """Run on the first allowed CPU, with llvmpipe single-threaded; returns the core id."""
    os.environ["LP_NUM_THREADS"] = "1"  # read when the GL context is made, so before any render
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


class Timer:
    """Wall-clock and process CPU seconds of a block."""

    wall_s = cpu_s = 0.0

    @contextmanager
    def __call__(self):
        wall, cpu = time.perf_counter(), time.process_time()
        yield self
        self.wall_s, self.cpu_s = time.perf_counter() - wall, time.process_time() - cpu


def _physics_only(spec, timer: Timer) -> int:
    from touchwild.sim.world.source import MujocoDemoSource

    source = MujocoDemoSource(spec)
    with timer():
        source.advance(spec.duration_s)
    return source.physics_steps


def _with_sensors(spec, timer: Timer) -> tuple[int, int]:
    """Advance through the camera and pad sample times in order, rendering and reading each."""
    import numpy as np

    from touchwild.sim.world.source import MujocoDemoSource

    source = MujocoDemoSource(spec)
    frames = np.arange(0, spec.duration_s, 1 / CAMERA_HZ)
    pads = np.arange(0, spec.duration_s, 1 / PAD_HZ)
    events = sorted([(t, "frame") for t in frames] + [(t, "pad") for t in pads])
    source.render()  # the GL context is made once per demo, before the clock starts
    with timer():
        for t, kind in events:
            source.advance(t)
            if kind == "frame":
                source.render()
                source.state()
            else:
                source.tactile_counts()
    source.close()
    return source.physics_steps, len(frames)


def _record(spec, out: Path, timer: Timer) -> None:
    from touchwild.formats.session import Sensors, SessionMeta
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.world.source import make_source

    meta = SessionMeta(
        session_id="bench-sim",
        task=spec.task,
        environment=spec.environment,
        gripper="tw-sim",
        sensors=Sensors(left=spec.sensor_ids[0], right=spec.sensor_ids[1]),
    )
    config = RecorderConfig(preroll_s=0.0, postroll_s=0.0)
    with timer():
        record_session(out, meta, [spec], make_source, config, seed=spec.seed)


def _line(label: str, duration_s: float, timer: Timer, steps: int | None = None) -> str:
    rate = f"{steps / timer.cpu_s:9.0f} steps/s" if steps else " " * 17
    return (
        f"  {label:32s}{rate}   real-time factor {duration_s / timer.wall_s:6.1f}x wall, "
        f"{duration_s / timer.cpu_s:6.1f}x CPU"
    )


@click.command("sim")
@click.option("--task", default="lift_box", show_default=True)
@click.option("--environment", default="kitchen", show_default=True)
@click.option("--duration-s", default=10.0, show_default=True, type=float)
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--skip-record", is_flag=True, help="Only the world, without the session recorder.")
def sim(task: str, environment: str, duration_s: float, seed: int, skip_record: bool) -> None:
    """Simulated steps per second with rendering, per core, and the time to record one demo."""
    core = _pin_one_core()
    from touchwild.sim.source import DemoSpec

    spec = DemoSpec(task, environment, seed, duration_s)
    click.echo(
        f"bench sim: {task} in {environment}, {duration_s:g} s demo, one core (cpu {core}, "
        f"load average {os.getloadavg()[0]:.1f})"
    )
    physics, sensed, recorded = Timer(), Timer(), Timer()
    steps = _physics_only(spec, physics)
    click.echo(_line("physics only (baseline)", duration_s, physics, steps))
    steps, frames = _with_sensors(spec, sensed)
    click.echo(
        _line("+ camera 59.94 Hz, pads 23 Hz", duration_s, sensed, steps)
        + f"   ({1e3 * sensed.cpu_s / frames:.1f} ms CPU per frame)"
    )
    click.echo(f"  sensing costs {sensed.cpu_s / physics.cpu_s:.1f}x the physics alone (CPU)")
    if skip_record:
        return
    with tempfile.TemporaryDirectory(prefix="touchwild-bench-sim-") as tmp:
        _record(spec, Path(tmp), recorded)
    click.echo(
        _line("record one demo (recorder)", duration_s, recorded)
        + f"   ({recorded.wall_s:.2f} s wall, {recorded.cpu_s:.2f} s CPU)"
    )
    ratio = duration_s / recorded.cpu_s
    verdict = "PASS" if ratio > 1.0 else "FAIL"
    click.echo(
        f"target: recording faster than real time on one core: {verdict} ({ratio:.2f}x on CPU time, "
        f"{duration_s / recorded.wall_s:.2f}x on wall time)"
    )
