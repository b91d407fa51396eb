"""`touchwild bench sync`: clock recovery against simulator ground truth, beside the simple method.

Generates sessions with the simulator (one set per display case: 144 Hz and 60 Hz with the
original release's timer page, and 60 Hz with touchwild's own vsync page, `capture/qr_clock.html`),
runs the qr_decode and align stage functions on them, and compares with `ground_truth/`:
- frame time: each video frame's fitted host time (interval bounds, refined by the refresh lattice
  where identified, else by the switch times of blended frames where the refresh wait is constant)
  vs its true mid-exposure time; the simple
  method is the original release's: the first decoded code + the constant display latency,
  then container time (its extra one-frame lag is not reproduced);
- tactile time: each pad frame's fitted sampling time vs the true one; the simple method takes
  the host arrival time.
Prints a table and the pass/fail of each target (the issue's targets, on the timer page; the
vsync page's 60 Hz p99 is shown against the same limit).
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import click
import numpy as np

CAMERA_FPS = 59.94
CASES = [(144.0, "timer"), (60.0, "timer"), (60.0, "vsync")]  # (display Hz, QR page)
TARGETS = [  # (display case or None for all, quantity, statistic, limit ms)
    ((144.0, "timer"), "frame", "median", 1.5),
    ((144.0, "timer"), "frame", "p99", 5.0),
    ((60.0, "timer"), "frame", "p99", 500.0 / CAMERA_FPS),
    (None, "tactile", "median", 1.0),
    ((60.0, "vsync"), "frame", "p99", 500.0 / CAMERA_FPS),
]


@dataclass
class Errors:
    """Absolute errors (ms) of one method for one display case."""

    frame: list[np.ndarray]
    tactile: list[np.ndarray]
    methods: dict[str, int] = field(default_factory=dict)  # demos per clock method (ours only)

    def stats(self, what: str) -> tuple[float, float, int]:
        values = np.abs(np.concatenate(getattr(self, what))) if getattr(self, what) else np.zeros(0)
        if not len(values):
            return float("nan"), float("nan"), 0
        return float(np.median(values)), float(np.percentile(values, 99)), len(values)


def generate(
    root: Path,
    refresh_hz: float,
    page: str,
    sessions: int,
    demos: int,
    duration_s: float,
    seed: int,
    workers: int,
) -> Path:
    """Simulated sessions for one display case under `root` (kept and reused while unchanged)."""
    from touchwild.sim.batch import SimParams, run_job, stale_sessions
    from touchwild.sim.clocks import ClockConfig, DisplayConfig

    params = SimParams(
        tasks=["cube_pick"],
        environments=["lab"],
        sessions_per_combination=sessions,
        demos_per_session=demos,
        demo_duration_s=duration_s,
        display_refresh_hz=[refresh_hz],
        pad_reset_every=2,
        seed=seed,
        workers=workers,
        clocks=ClockConfig(display=DisplayConfig(page=page)),
    )
    todo, _ = stale_sessions(params, root)
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo) or 1))) as pool:
        list(pool.map(run_job, [params] * len(todo), todo, [root] * len(todo)))
    return root


def evaluate(raw: Path, qr: Path, align: Path, align_params) -> tuple[Errors, Errors, list[str]]:
    """(ours, simple, quarantined demos) from the stage outputs and ground truth."""
    import json

    import pyarrow.parquet as pq

    from touchwild.formats.ground_truth import read_ground_truth
    from touchwild.formats.session import PAD_FILES, find_sessions
    from touchwild.formats.tactile_csv import read_tactile_csv
    from touchwild.pipeline.sync.pad_clock import fit_pad_clock

    ours, simple, quarantined = Errors([], []), Errors([], []), []
    for session in find_sessions(raw):
        truth = read_ground_truth(session)
        for clock_path in sorted((qr / session.name).glob("*.clock.json")):
            clock = json.loads(clock_path.read_text())
            demo = truth.demos[clock["demo_id"]]
            pairs_path = align / session.name / f"{clock['demo_id']}.pairs.parquet"
            if clock["status"] != "ok" or not pairs_path.is_file():
                quarantined.append(f"{session.name}/{clock['demo_id']}: {clock.get('reason')}")
                continue
            pairs = pq.read_table(pairs_path, columns=["frame_index", "image_time_ns"]).to_pydict()
            index = np.asarray(pairs["frame_index"])
            ours.methods[clock["method"]] = ours.methods.get(clock["method"], 0) + 1
            ours.frame.append((np.asarray(pairs["image_time_ns"]) - demo.host_time_ns[index]) / 1e6)
            first = min(clock["sightings"], key=lambda s: s["encoded_ns"])
            base = first["encoded_ns"] + clock["display_latency_ms"] * 1e6 - first["first_time_s"] * 1e9
            simple.frame.append((base + demo.camera_time_s * 1e9 - demo.host_time_ns) / 1e6)
        for side, name in PAD_FILES.items():
            log = read_tactile_csv(session / name)
            true_ns = truth.pads[side].sample_ns_by_csv_row()  # generated logs have no removed rows
            fit = fit_pad_clock(log, side, align_params.pad_clock)
            ours.tactile.append((fit.sample_time_ns - true_ns) / 1e6)
            simple.tactile.append((log.host_time_ns - true_ns) / 1e6)
    return ours, simple, quarantined


def run_case(
    root: Path,
    refresh_hz: float,
    page: str,
    sessions: int,
    demos: int,
    duration_s: float,
    seed: int,
    workers: int,
    qr_params,
    align_params,
):
    from touchwild.pipeline.stages.align import run_align
    from touchwild.pipeline.stages.qr_decode import run_qr_decode

    case = root / f"display_{refresh_hz:g}hz_{page}"
    raw = generate(case / "raw", refresh_hz, page, sessions, demos, duration_s, seed, workers)
    run_qr_decode(raw, case / "qr", qr_params.model_copy(update={"workers": workers}))
    run_align(raw, case / "qr", case / "align", align_params.model_copy(update={"workers": workers}))
    return evaluate(raw, case / "qr", case / "align", align_params)


@click.command("sync")
@click.option("--sessions", default=4, show_default=True, help="sessions per display case")
@click.option("--demos", default=3, show_default=True, help="demos per session")
@click.option("--duration-s", default=8.0, show_default=True, help="length of each demo")
@click.option("--seed", default=1, show_default=True)
@click.option("--workers", default=2, show_default=True)
@click.option(
    "--params",
    "params_file",
    type=click.Path(path_type=Path, dir_okay=False),
    default="params.yaml",
    show_default=True,
    help="qr_decode/align sections are read from it when it exists",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="keep sessions and outputs here (reused by the next run); default: a temp folder",
)
def sync(
    sessions: int, demos: int, duration_s: float, seed: int, workers: int, params_file: Path, out: Path | None
) -> None:
    """Frame and tactile time errors vs ground truth: this pipeline beside the simple method."""
    from touchwild.formats.params import load_section
    from touchwild.pipeline.stages.align import AlignParams
    from touchwild.pipeline.stages.qr_decode import QrDecodeParams

    params_path = params_file if params_file and Path(params_file).is_file() else None
    qr_params = load_section(QrDecodeParams, params_path, "qr_decode")
    align_params = load_section(AlignParams, params_path, "align")
    with tempfile.TemporaryDirectory(prefix="bench-sync-") as tmp:
        root = Path(out) if out else Path(tmp)
        results = {
            (hz, page): run_case(
                root, hz, page, sessions, demos, duration_s, seed + int(hz), workers, qr_params, align_params
            )
            for hz, page in CASES
        }
    click.echo(
        f"\nbench sync: {sessions} sessions x {demos} demos x {duration_s:g} s per display case, "
        f"camera {CAMERA_FPS} fps"
    )
    click.echo(f"{'display':>14} {'quantity':>8} {'method':>22} {'median ms':>10} {'p99 ms':>8} {'n':>7}")
    for (hz, page), (ours, simple, quarantined) in results.items():
        for what in ("frame", "tactile"):
            for label, errors in (("ours", ours), ("simple", simple)):
                name = {
                    "frame": {"ours": "QR fit (ours)", "simple": "first code + latency"},
                    "tactile": {"ours": "pad clock envelope", "simple": "host arrival"},
                }[what][label]
                med, p99, n = errors.stats(what)
                click.echo(f"{f'{hz:g}Hz {page}':>14} {what:>8} {name:>22} {med:>10.3f} {p99:>8.3f} {n:>7}")
        click.echo(
            f"  {hz:g} Hz {page} page clock methods (demos): "
            + ", ".join(f"{m} {n}" for m, n in sorted(ours.methods.items()))
        )
        for line in quarantined:
            click.echo(f"  quarantined {line}")
    click.echo("\ntargets:")
    failed = 0
    for case, what, stat, limit in TARGETS:
        cases = [case] if case is not None else list(results)
        values = np.abs(np.concatenate([x for c in cases for x in getattr(results[c][0], what)]))
        value = float(np.median(values) if stat == "median" else np.percentile(values, 99))
        ok = value <= limit
        failed += not ok
        where = f"{case[0]:g} Hz {case[1]} page" if case is not None else "all displays"
        click.echo(
            f"  {'PASS' if ok else 'FAIL'}  {where:>17} {what} time {stat} {value:.3f} ms <= {limit:.3f} ms"
        )
    click.echo(f"{len(TARGETS) - failed}/{len(TARGETS)} targets met")
