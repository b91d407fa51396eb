"""`touchwild bench probe`: does touch tell something the camera does not?

On recorded (image, tactile) pairs from simulated sessions, fit linear (ridge) probes to contact
variables that only the ground truth knows, and score them on held-out demos (R^2):
- targets: grip force (both pads' normal force, N), contact position along the left pad
  (mm, frames in contact only), slip speed (m/s);
- features: tactile (both pads' counts minus the session baseline, /1023: the dataset's
  calibration), the image downsampled to 16x12 pixels, and a random-initialised 3-layer CNN's
  pooled features of the image; each with its change since just before (the previous pad row,
  the video frame 50 ms earlier), since slip is a change rather than a state.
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

TARGETS = {"grip force [N]": "force_total_n", "contact z, left pad [mm]": "contact_z_left_mm",
           "slip speed [m/s]": "slip_m_s"}
DEFAULT_TASKS = ("lift_box", "lift_ball", "squeeze_sponge", "wipe_table", "hand_over", "open_lid")
SKIP_S = 2.0  # the QR lead-in and the expert's first hold
FRAME_STRIDE = 3  # 20 Hz of the 59.94 Hz video
ALPHAS = 10.0 ** np.arange(-4, 3)
INNER_FOLDS = 4


@dataclass
class Pairs:
    tactile: np.ndarray  # (N, 2, 768) float32 calibrated, in [~0, 1]: now and the previous pad row
    images: np.ndarray  # (N, 2, 72, 96, 3) uint8 BGR, downsampled: now and 3 frames (50 ms) before
    state: dict[str, np.ndarray]  # name -> (N,) float64
    demo: np.ndarray  # (N,) int64 group for the held-out split

    @staticmethod
    def concat(parts: list["Pairs"]) -> "Pairs":
        keys = set.intersection(*(set(p.state) for p in parts))
        offsets = np.cumsum([0] + [p.demo.max() + 1 for p in parts[:-1]])
        return Pairs(np.concatenate([p.tactile for p in parts]), np.concatenate([p.images for p in parts]),
                     {k: np.concatenate([p.state[k] for p in parts]) for k in keys},
                     np.concatenate([p.demo + o for p, o in zip(parts, offsets)]))


def record(task: str, index: int, demos: int, duration_s: float, seed: int, root: str) -> Path:
    """One session of ``demos`` demos of ``task`` (environments cycle), via the recorder."""
    from touchwild.formats.session import SessionMeta, Sensors
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.source import DemoSpec
    from touchwild.sim.world import ENVIRONMENTS
    from touchwild.sim.world.source import make_source

    envs = [ENVIRONMENTS[(index + d) % len(ENVIRONMENTS)] for d in range(demos)]
    meta = SessionMeta(session_id=f"probe-{task}", task=task, environment=envs[0], gripper="tw-sim",
                       sensors=Sensors(left=f"pad-L{index}", right=f"pad-R{index}"))
    specs = [DemoSpec(task, env, seed * 1000 + index * 50 + d, duration_s) for d, env in enumerate(envs)]
    return record_session(Path(root), meta, specs, make_source, RecorderConfig(), seed=seed + index)


def session_pairs(session: Path) -> Pairs:
    """Every ``FRAME_STRIDE``-th frame after ``SKIP_S`` of each demo, with its pad rows and state."""
    from touchwild.formats import ground_truth as gt
    from touchwild.formats.session import demo_videos
    from touchwild.formats.tactile_csv import read_tactile_csv
    from touchwild.formats.video import VideoStream

    truth = gt.read_ground_truth(session)
    logs, times = {}, {}
    for side in ("left", "right"):
        log = read_tactile_csv(session / f"tactile_{side}.csv")
        logs[side] = log.values.reshape(len(log), -1).astype(np.float32)  # (R, 384)
        logs[side] -= np.median(logs[side][:20], axis=0)  # the dataset's per-taxel baseline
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
            tactile.append(np.stack([np.concatenate([logs[s][r - lag] for s, r in zip(logs, rows)])
                                     for lag in (0, 1)]) / 1023.0)  # (2, 768)
            images.append(np.stack([small, before]))  # (2, 72, 96, 3)
            states.append({name: float(values[k]) for name, values in table.items()
                           if name not in gt.STATE_KEYS})
            groups.append(group)
    if not tactile:
        raise click.ClickException(f"{session}: no usable frames (demos shorter than {SKIP_S} s?)")
    state = {key: np.array([s[key] for s in states]) for key in states[0]}
    if "force_left_n" in state:
        state["force_total_n"] = state["force_left_n"] + state["force_right_n"]
    return Pairs(np.stack(tactile), np.stack(images), state, np.array(groups))


def shrink(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(image, (96, 72), interpolation=cv2.INTER_AREA)  # (72, 96, 3)


def with_change(now: np.ndarray, before: np.ndarray) -> np.ndarray:
    """Features of now and their change since just before: slip is a change, not a state."""
    return np.concatenate([now, now - before], axis=1)


def tactile_features(tactile: np.ndarray) -> np.ndarray:
    """(N, 2, 768) -> (N, 1536)."""
    return with_change(tactile[:, 0], tactile[:, 1])


def pixel_features(images: np.ndarray) -> np.ndarray:
    """(N, 2, 72, 96, 3) -> (N, 1152): 16x12 thumbnails, the simplest image feature."""
    small = images.reshape(len(images), 2, 12, 6, 16, 6, 3).mean(axis=(3, 5))  # (N, 2, 12, 16, 3)
    small = small.reshape(len(images), 2, -1) / 255.0
    return with_change(small[:, 0], small[:, 1])


def cnn_features(images: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N, 2, 72, 96, 3) -> (N, 1024): a random-init 3-layer CNN, pooled to 2x4 cells."""
    import torch
    from torch import nn

    torch.manual_seed(seed)
    net = nn.Sequential(nn.Conv2d(3, 16, 5, 2, 2), nn.ReLU(), nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(),
                        nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(), nn.AdaptiveAvgPool2d((2, 4)), nn.Flatten())
    with torch.no_grad():
        x = torch.from_numpy(images.reshape(-1, 72, 96, 3)).permute(0, 3, 1, 2).float() / 255.0
        # x: (2N, 3, 72, 96)
        out = torch.cat([net(chunk) for chunk in x.split(256)]).numpy().reshape(len(images), 2, -1)
    return with_change(out[:, 0], out[:, 1])  # (N, 1024)


def ridge_fits(x: np.ndarray, y: np.ndarray, alphas) -> list[tuple[np.ndarray, float, np.ndarray, float]]:
    """Closed-form ridge for several alphas from one eigendecomposition of the Gram (or, with
    fewer rows than features, the kernel) matrix: [(weights, intercept, mean, scale)].

    Features are centred and divided by one global scale (per-feature scaling would blow up
    taxels that never moved in training); the penalty is ``alpha * n * |w|^2``.
    """
    mean = x.mean(axis=0)
    scale = float(np.sqrt(((x - mean) ** 2).mean())) + 1e-9
    z = (x - mean) / scale  # (n, d)
    yc = y - y.mean()
    if len(z) < z.shape[1]:  # dual form: the (n, n) kernel is the smaller matrix
        eigval, eigvec = np.linalg.eigh(z @ z.T)
        proj = eigvec.T @ yc
        weights = [z.T @ (eigvec @ (proj / (np.maximum(eigval, 0) + a * len(z)))) for a in alphas]
    else:
        eigval, eigvec = np.linalg.eigh(z.T @ z)  # (d,), (d, d)
        proj = eigvec.T @ (z.T @ yc)
        weights = [eigvec @ (proj / (np.maximum(eigval, 0) + a * len(z))) for a in alphas]
    return [(w, float(y.mean()), mean, scale) for w in weights]


def ridge_fit(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, float, np.ndarray, float]:
    return ridge_fits(x, y, [alpha])[0]


def ridge_predict(model, x: np.ndarray) -> np.ndarray:
    weights, intercept, mean, scale = model
    return ((x - mean) / scale) @ weights + intercept


def r2(y: np.ndarray, prediction: np.ndarray) -> float:
    return float(1.0 - np.sum((y - prediction) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12))


def probe_score(x: np.ndarray, y: np.ndarray, groups: np.ndarray, test: np.ndarray) -> float:
    """Held-out R^2; alpha chosen by 4-fold (by demo) R^2 inside the training demos."""
    train = ~test
    scores = np.zeros(len(ALPHAS))
    demos = np.unique(groups[train])
    for fold in np.array_split(demos, min(INNER_FOLDS, len(demos))):
        fit, val = train & ~np.isin(groups, fold), train & np.isin(groups, fold)
        if fit.sum() > 5 and val.sum() > 2:
            scores += [r2(y[val], ridge_predict(m, x[val])) for m in ridge_fits(x[fit], y[fit], ALPHAS)]
    alpha = ALPHAS[int(np.argmax(scores))]
    return r2(y[test], ridge_predict(ridge_fit(x[train], y[train], alpha), x[test]))


def evaluate(pairs: Pairs, targets: dict[str, str], seed: int) -> list[tuple[str, int, dict[str, float]]]:
    """R^2 per target and feature; a quarter of the demos (at least one) are held out."""
    features = {"tactile": tactile_features(pairs.tactile), "image pixels": pixel_features(pairs.images),
                "image CNN": cnn_features(pairs.images, seed)}
    demos = np.unique(pairs.demo)
    held = np.random.default_rng(seed).choice(demos, max(1, len(demos) // 4), replace=False)
    results = []
    for label, key in targets.items():
        if key not in pairs.state:
            raise click.ClickException(f"state key {key!r} not in the ground truth; "
                                       f"known: {sorted(pairs.state)}")
        y = pairs.state[key]
        rows = _rows_for(key, pairs.state)
        test = np.isin(pairs.demo, held) & rows
        if test.sum() < 3 or (rows & ~test).sum() < 10:
            raise click.ClickException(f"too few pairs for {label!r} ({int(test.sum())} held out, "
                                       f"{int((rows & ~test).sum())} to fit): record more demos (--demos)")
        scores = {name: probe_score(x[rows], y[rows], pairs.demo[rows], test[rows])
                  for name, x in features.items()}
        results.append((label, int(rows.sum()), scores))
    return results


def _rows_for(key: str, state: dict[str, np.ndarray]) -> np.ndarray:
    """Contact positions only mean something while that pad is touched; others use every row."""
    flag = state.get("contact_right" if "right" in key else "contact_left")
    if key.startswith("contact_") and flag is not None:
        return flag > 0
    return np.ones(len(state[key]), bool)


@click.command("probe")
@click.option("--task", "tasks", multiple=True,
              help=f"Task to record (repeat). Default: {', '.join(DEFAULT_TASKS)}.")
@click.option("--raw", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Use the sessions (with ground_truth/) in this folder instead of recording.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Keep the recorded sessions here (reuse them later with --raw).")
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
                raise click.ClickException(f"{raw}: no session folders with ground_truth/ "
                                           "(record some with `touchwild sim record`)")
        else:
            tasks = tasks or DEFAULT_TASKS
            click.echo(f"recording {len(tasks)} tasks x {demos} demos x {duration_s:g} s ...")
            root = str(out or tmp)
            Path(root).mkdir(parents=True, exist_ok=True)
            with ProcessPoolExecutor(max_workers=workers) as pool:
                jobs = pool.map(record, tasks, range(len(tasks)), [demos] * len(tasks),
                                [duration_s] * len(tasks), [seed] * len(tasks), [root] * len(tasks))
                sessions = list(tqdm(jobs, total=len(tasks), desc="record", unit="session"))
        pairs = Pairs.concat([session_pairs(s) for s in tqdm(sessions, desc="pairs", unit="session")])
    click.echo(f"{len(pairs.demo)} pairs from {len(np.unique(pairs.demo))} demos in {len(sessions)} sessions; "
               f"R^2 on held-out demos (1 = perfect, 0 = the mean)")
    click.echo(f"{'target':28s}{'pairs':>7s}{'tactile':>10s}{'pixels':>10s}{'CNN':>10s}  verdict")
    for label, n, scores in evaluate(pairs, targets, seed):
        image = max(scores["image pixels"], scores["image CNN"])
        verdict = "tactile better" if scores["tactile"] > image + 0.1 else "NOT clearly better"
        click.echo(f"{label:28s}{n:7d}{scores['tactile']:10.3f}{scores['image pixels']:10.3f}"
                   f"{scores['image CNN']:10.3f}  {verdict}")
