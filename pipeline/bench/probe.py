"""`touchwild bench probe`: does touch tell something the camera does not?

On recorded (image, tactile) pairs from simulated sessions, fit linear (ridge) probes to contact
variables that only the ground truth knows, and score them on held-out demos (R^2):
- targets: grip force (both pads' normal force, N), contact position along the left pad
  (mm, frames in contact only), slip speed (m/s);
- features (``probe_features``): tactile (both pads through the dataset stage's calibration,
  ``formats.preprocess``: a per-taxel baseline fitted on the session's quietest frames, the fixed
  default scale and deadband), the image downsampled to 16x12 pixels, and a random-initialised
  3-layer CNN's pooled features of the image; each with its change since just before (the
  previous pad row, the video frame 50 ms earlier), since slip is a change rather than a state.
Sessions are recorded through the session recorder (the MuJoCo source), or read from ``--raw``.
Pairs follow the dataset's rule: each video frame takes the latest pad row sampled before it.
``--task`` may be repeated; tasks of other modules work as long as their source writes the
state keys named in ``TARGETS`` (or ``--target`` names others).
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import click
import numpy as np
from tqdm import tqdm

from touchwild.formats.pads import PAD_SIDES
from touchwild.formats.preprocess import (
    DEADBAND_COUNTS,
    QUIET_SHARE,
    SCALE_COUNTS,
    PadCalibration,
    fit_baseline,
)
from touchwild.pipeline.bench.probe_features import (
    cnn_features,
    pixel_features,
    probe_score,
    shrink,
    tactile_features,
)

TARGETS = {
    "grip force [N]": "force_total_n",
    "contact z, left pad [mm]": "contact_z_left_mm",
    "slip speed [m/s]": "slip_m_s",
}
DEFAULT_TASKS = ("lift_box", "lift_ball", "squeeze_sponge", "wipe_table", "hand_over", "open_lid")
SKIP_S = 2.0  # the QR lead-in and the expert's first hold
FRAME_STRIDE = 3  # 20 Hz of the 59.94 Hz video


@dataclass
class Pairs:
    tactile: np.ndarray  # (N, 2, 768) float32 calibrated, in [0, 1]: now and the previous pad row
    images: np.ndarray  # (N, 2, 72, 96, 3) uint8 BGR, downsampled: now and 3 frames (50 ms) before
    state: dict[str, np.ndarray]  # name -> (N,) float64
    demo: np.ndarray  # (N,) int64 group for the held-out split

    @staticmethod
    def concat(parts: list[Pairs]) -> Pairs:
        keys = set.intersection(*(set(p.state) for p in parts))
        offsets = np.cumsum([0] + [p.demo.max() + 1 for p in parts[:-1]])
        return Pairs(
            np.concatenate([p.tactile for p in parts]),
            np.concatenate([p.images for p in parts]),
            {k: np.concatenate([p.state[k] for p in parts]) for k in keys},
            np.concatenate([p.demo + o for p, o in zip(parts, offsets)]),
        )


def record(task: str, index: int, demos: int, duration_s: float, seed: int, root: str) -> Path:
    """One session of ``demos`` demos of ``task`` (environments cycle), via the recorder."""
    from touchwild.formats.session import Sensors, SessionMeta
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.source import DemoSpec
    from touchwild.sim.world import ENVIRONMENTS
    from touchwild.sim.world.source import make_source

    envs = [ENVIRONMENTS[(index + d) % len(ENVIRONMENTS)] for d in range(demos)]
    meta = SessionMeta(
        session_id=f"probe-{task}",
        task=task,
        environment=envs[0],
        gripper="tw-sim",
        sensors=Sensors(left=f"pad-L{index}", right=f"pad-R{index}"),
    )
    specs = [DemoSpec(task, env, seed * 1000 + index * 50 + d, duration_s) for d, env in enumerate(envs)]
    return record_session(Path(root), meta, specs, make_source, RecorderConfig(), seed=seed + index)


def session_pairs(session: Path) -> Pairs:
    """Every ``FRAME_STRIDE``-th frame after ``SKIP_S`` of each demo, with its pad rows and state."""
    from touchwild.formats import ground_truth as gt
    from touchwild.formats.session import PAD_FILES, demo_videos, read_session_meta
    from touchwild.formats.tactile_csv import read_tactile_csv
    from touchwild.formats.video import VideoStream

    truth = gt.read_ground_truth(session)
    sensors = read_session_meta(session).sensors
    logs, times = {}, {}
    for side in PAD_SIDES:
        log = read_tactile_csv(session / PAD_FILES[side])
        calibration = session_calibration(getattr(sensors, side), log.values)
        logs[side] = calibration.apply(log.values).reshape(len(log), -1)  # (R, 384) float32 in [0, 1]
        times[side] = truth.pads[side].sample_ns_by_csv_row()
    tactile, images, states, groups = [], [], [], []
    for group, video in enumerate(demo_videos(session)):
        frames = truth.demos[video.stem]
        table = truth.demo_state(video.stem).to_pydict()
        previous = None  # the last sampled frame, FRAME_STRIDE frames back
        for frame in VideoStream(video):
            k = frame.index
            if k % FRAME_STRIDE:
                continue
            small = shrink(frame.image)
            before, previous = previous, small
            if frames.camera_time_s[k] < SKIP_S or frames.qr_in_view[k] or before is None:
                continue
            rows = [np.searchsorted(times[s], frames.host_time_ns[k], side="right") - 1 for s in logs]
            if min(rows) < 1:
                continue
            tactile.append(
                np.stack([np.concatenate([logs[s][r - lag] for s, r in zip(logs, rows)]) for lag in (0, 1)])
            )  # (2, 768)
            images.append(np.stack([small, before]))  # (2, 72, 96, 3)
            states.append(
                {name: float(values[k]) for name, values in table.items() if name not in gt.STATE_KEYS}
            )
            groups.append(group)
    if not tactile:
        raise click.ClickException(f"{session}: no usable frames (demos shorter than {SKIP_S} s?)")
    state = {key: np.array([s[key] for s in states]) for key in states[0]}
    if "force_left_n" in state:
        state["force_total_n"] = state["force_left_n"] + state["force_right_n"]
    return Pairs(np.stack(tactile), np.stack(images), state, np.array(groups))


def session_calibration(sensor_id: str, counts: np.ndarray) -> PadCalibration:
    """(N, 12, 32) counts of one pad over a session -> its `PadCalibration`, fitted as the dataset
    stage fits it by default (`pipeline.dataset.calibration.fit_pad` with default params)."""
    return PadCalibration(sensor_id, fit_baseline(counts, QUIET_SHARE), SCALE_COUNTS, DEADBAND_COUNTS)


def evaluate(pairs: Pairs, targets: dict[str, str], seed: int) -> list[tuple[str, int, dict[str, float]]]:
    """R^2 per target and feature; a quarter of the demos (at least one) are held out."""
    features = {
        "tactile": tactile_features(pairs.tactile),
        "image pixels": pixel_features(pairs.images),
        "image CNN": cnn_features(pairs.images, seed),
    }
    demos = np.unique(pairs.demo)
    held = np.random.default_rng(seed).choice(demos, max(1, len(demos) // 4), replace=False)
    results = []
    for label, key in targets.items():
        if key not in pairs.state:
            raise click.ClickException(
                f"state key {key!r} not in the ground truth; known: {sorted(pairs.state)}"
            )
        y = pairs.state[key]
        rows = _rows_for(key, pairs.state)
        test = np.isin(pairs.demo, held) & rows
        if test.sum() < 3 or (rows & ~test).sum() < 10:
            raise click.ClickException(
                f"too few pairs for {label!r} ({int(test.sum())} held out, "
                f"{int((rows & ~test).sum())} to fit): record more demos (--demos)"
            )
        scores = {
            name: probe_score(x[rows], y[rows], pairs.demo[rows], test[rows]) for name, x in features.items()
        }
        results.append((label, int(rows.sum()), scores))
    return results


def _rows_for(key: str, state: dict[str, np.ndarray]) -> np.ndarray:
    """Contact positions only mean something while that pad is touched; others use every row."""
    flag = state.get("contact_right" if "right" in key else "contact_left")
    if key.startswith("contact_") and flag is not None:
        return flag > 0
    return np.ones(len(state[key]), bool)


@click.command("probe")
@click.option(
    "--task", "tasks", multiple=True, help=f"Task to record (repeat). Default: {', '.join(DEFAULT_TASKS)}."
)
@click.option(
    "--raw",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Use the sessions (with ground_truth/) in this folder instead of recording.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Keep the recorded sessions here (reuse them later with --raw).",
)
@click.option("--demos", default=4, show_default=True, help="Demos per task.")
@click.option("--duration-s", default=8.0, show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option("--workers", default=2, show_default=True)
@click.option("--target", "extra", multiple=True, metavar="LABEL=KEY", help="Another state key to probe.")
def probe(tasks, raw, out, demos, duration_s, seed, workers, extra) -> None:
    """Linear probes from tactile vs image features to ground-truth contact variables."""
    from touchwild.pipeline.bench.probe_tasks import DOWNSTREAM, probe_downstream  # the paper's four tasks

    if tasks and raw is None and set(tasks) <= DOWNSTREAM:
        return probe_downstream(tasks, demos, seed, workers)
    targets = dict(TARGETS) | dict(item.split("=", 1) for item in extra)
    with tempfile.TemporaryDirectory(prefix="touchwild-probe-") as tmp:
        if raw is not None:
            sessions = sorted(p for p in raw.iterdir() if (p / "ground_truth").is_dir())
            if not sessions:
                raise click.ClickException(
                    f"{raw}: no session folders with ground_truth/ (record some with `touchwild sim record`)"
                )
        else:
            tasks = tasks or DEFAULT_TASKS
            click.echo(f"recording {len(tasks)} tasks x {demos} demos x {duration_s:g} s ...")
            root = str(out or tmp)
            Path(root).mkdir(parents=True, exist_ok=True)
            with ProcessPoolExecutor(max_workers=workers) as pool:
                jobs = pool.map(
                    record,
                    tasks,
                    range(len(tasks)),
                    [demos] * len(tasks),
                    [duration_s] * len(tasks),
                    [seed] * len(tasks),
                    [root] * len(tasks),
                )
                sessions = list(tqdm(jobs, total=len(tasks), desc="record", unit="session"))
        pairs = Pairs.concat([session_pairs(s) for s in tqdm(sessions, desc="pairs", unit="session")])
    click.echo(
        f"{len(pairs.demo)} pairs from {len(np.unique(pairs.demo))} demos in {len(sessions)} sessions; "
        f"R^2 on held-out demos (1 = perfect, 0 = the mean)"
    )
    click.echo(f"{'target':28s}{'pairs':>7s}{'tactile':>10s}{'pixels':>10s}{'CNN':>10s}  verdict")
    for label, n, scores in evaluate(pairs, targets, seed):
        image = max(scores["image pixels"], scores["image CNN"])
        verdict = "tactile better" if scores["tactile"] > image + 0.1 else "NOT clearly better"
        click.echo(
            f"{label:28s}{n:7d}{scores['tactile']:10.3f}{scores['image pixels']:10.3f}"
            f"{scores['image CNN']:10.3f}  {verdict}"
        )
