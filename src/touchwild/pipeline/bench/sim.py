"""`touchwild bench sim`: how fast the MuJoCo world simulates, renders and records, on one core.

Pinned to one CPU (and the software GL renderer to one thread), it measures, for one demo:
1. physics alone (the baseline): 2 ms steps per second, and its real-time factor;
2. physics + the wrist camera at 59.94 Hz + both pads at 23 Hz, as a recording samples them;
3. one demo of ``--duration-s`` recorded through the session recorder (MP4, CSVs, ground truth).
Prints each as steps/s and as a multiple of real time; target: recording faster than real time.
"""

from __future__ import annotations

import os
import tempfile
import time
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


def _physics_only(spec) -> tuple[float, int]:
    from touchwild.sim.world.source import MujocoDemoSource

    source = MujocoDemoSource(spec)
    start = time.perf_counter()
    source.advance(spec.duration_s)
    return time.perf_counter() - start, source.physics_steps


def _with_sensors(spec) -> tuple[float, int, int]:
    """Advance through the camera and pad sample times in order, rendering and reading each."""
    import numpy as np

    from touchwild.sim.world.source import MujocoDemoSource

    source = MujocoDemoSource(spec)
    frames = np.arange(0, spec.duration_s, 1 / CAMERA_HZ)
    pads = np.arange(0, spec.duration_s, 1 / PAD_HZ)
    events = sorted([(t, "frame") for t in frames] + [(t, "pad") for t in pads])
    source.render()  # the GL context is made once per demo: count it too
    start = time.perf_counter()
    for t, kind in events:
        source.advance(t)
        if kind == "frame":
            source.render()
            source.state()
        else:
            source.tactile_counts()
    elapsed = time.perf_counter() - start
    source.close()
    return elapsed, source.physics_steps, len(frames)


def _record(spec, out: Path) -> float:
    from touchwild.formats.session import SessionMeta, Sensors
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.world.source import make_source

    meta = SessionMeta(session_id="bench-sim", task=spec.task, environment=spec.environment,
                       gripper="tw-sim", sensors=Sensors(left=spec.sensor_ids[0], right=spec.sensor_ids[1]))
    config = RecorderConfig(preroll_s=0.0, postroll_s=0.0)
    start = time.perf_counter()
    record_session(out, meta, [spec], make_source, config, seed=spec.seed)
    return time.perf_counter() - start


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
    click.echo(f"bench sim: {task} in {environment}, {duration_s:g} s demo, one core (cpu {core})")
    physics_s, steps = _physics_only(spec)
    click.echo(f"  physics only (baseline)     {steps / physics_s:10.0f} steps/s   "
               f"{duration_s / physics_s:6.1f}x real time")
    sensed_s, steps, frames = _with_sensors(spec)
    click.echo(f"  + camera 59.94 Hz, pads 23 Hz {steps / sensed_s:8.0f} steps/s   "
               f"{duration_s / sensed_s:6.1f}x real time   ({1e3 * sensed_s / frames:.1f} ms per frame)")
    click.echo(f"  rendering costs {sensed_s / physics_s:.1f}x the physics alone")
    if skip_record:
        return
    with tempfile.TemporaryDirectory(prefix="touchwild-bench-sim-") as tmp:
        record_s = _record(spec, Path(tmp))
    ratio = duration_s / record_s
    click.echo(f"  record one demo (recorder) {record_s:8.2f} s         {ratio:6.1f}x real time")
    verdict = "PASS" if ratio > 1.0 else "FAIL"
    click.echo(f"target: recording faster than real time on one core: {verdict} ({ratio:.2f}x)")
