"""Test helpers for the dataset stage: align and qr_decode outputs made from the simulator's truth.

They follow the contract the sync stages write (pairs.parquet columns, clock.json, pads.json,
quarantine.json), so the dataset stage can be tested without depending on how well sync works.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from touchwild.formats.pads import PAD_SHAPE
from touchwild.formats.quarantine import QuarantineEntry, write_quarantine
from touchwild.formats.session import find_sessions
from touchwild.formats.stage_files import PAIRS_SCHEMA


def oracle_sync(raw: Path, qr: Path, align: Path, skip_demos: dict[str, str] | None = None) -> None:
    """Write qr/<session>/ and align/<session>/ from ground_truth: each frame with the latest pad
    sample taken at or before it. `skip_demos` ({demo key "session/demo": reason}) are quarantined."""
    skip_demos = skip_demos or {}
    for session in find_sessions(raw):
        truth = session / "ground_truth"
        frames = pq.read_table(truth / "frames.parquet").to_pandas()
        pads = {side: pq.read_table(truth / f"pad_{side}.parquet").to_pandas() for side in ("left", "right")}
        qr_out, align_out = Path(qr) / session.name, Path(align) / session.name
        qr_out.mkdir(parents=True, exist_ok=True)
        align_out.mkdir(parents=True, exist_ok=True)
        quarantine = []
        for demo_id, rows in frames.groupby("demo_id"):
            key = f"{session.name}/{demo_id}"
            if key in skip_demos:
                video = str(session / f"{demo_id}.MP4")
                quarantine.append(QuarantineEntry(demo_id, "align", video, skip_demos[key]))
                continue
            image_ns = rows["host_time_ns"].to_numpy(np.int64)  # (F,)
            picks = {}
            for side, pad in pads.items():
                sample_ns = pad["sample_ns"].to_numpy(np.int64)
                at = np.clip(np.searchsorted(sample_ns, image_ns, side="right") - 1, 0, len(sample_ns) - 1)
                picks[side] = (
                    pad["csv_row"].to_numpy()[at].astype(np.int32),
                    (image_ns - sample_ns[at]) / 1e6,
                )
            table = pa.table(
                {
                    "frame_index": rows["frame_index"].to_numpy(np.int32),
                    "image_time_ns": image_ns,
                    "tactile_time_ns": image_ns,
                    "left_row": picks["left"][0],
                    "right_row": picks["right"][0],
                    "left_dt_ms": picks["left"][1].astype(np.float32),
                    "right_dt_ms": picks["right"][1].astype(np.float32),
                    "tactile_gap": np.abs(picks["left"][1]) > 100,
                },
                schema=PAIRS_SCHEMA,
            )
            pq.write_table(table, align_out / f"{demo_id}.pairs.parquet")
            (qr_out / f"{demo_id}.clock.json").write_text(
                json.dumps(
                    {
                        "status": "ok",
                        "codes_read": 40,
                        "uncertainty_ms": 0.5,
                        "drift_ppm": 10.0,
                        "residual_p99_ms": 0.8,
                    }
                )
            )
        (align_out / "pads.json").write_text(
            json.dumps(
                {"left": {"drops": 1, "residual_p99_ms": 2.0}, "right": {"drops": 0, "residual_p99_ms": 2.5}}
            )
        )
        write_quarantine(align_out, quarantine)
        write_quarantine(qr_out, [])


HANDMADE_FRAMES = 10


def write_handmade_session(
    raw: Path, qr: Path, align: Path, session_id: str = "hand-00", trajectory: bool = True
) -> Path:
    """A session whose every sample has a closed-form expected value.

    Video: frame i is flat gray 20 * i. Left pad: rows 0-19 read 100 everywhere (no contact),
    row 20 + k reads 100 + 15 + 60 k at taxel (3, 4). Right pad: 200 everywhere, 1023 at (0, 0)
    from row 5 on. Pairs: frame i with left row 20 + i and right row i. Trajectory: frame i at
    x = i, frame 5 lost. With scale 600 and deadband 15, sample i has left (3, 4) = 0.1 i, right
    (0, 0) = 1 (saturated) for i >= 5, and every other taxel 0.
    """
    from touchwild.formats.session import Sensors, SessionMeta, write_session_meta
    from touchwild.formats.tactile_csv import write_tactile_csv
    from touchwild.formats.trajectory import write_trajectory
    from touchwild.formats.video import VideoWriter

    session = Path(raw) / session_id
    session.mkdir(parents=True)
    write_session_meta(
        SessionMeta(
            session_id=session_id,
            task="hand task",
            environment="bench",
            gripper="g",
            sensors=Sensors(left="hand-L", right="hand-R"),
        ),
        session,
    )
    with VideoWriter(session / "demo_00.MP4", 30.0, (64, 48)) as writer:
        for i in range(HANDMADE_FRAMES):
            writer.write(np.full((48, 64, 3), 20 * i, np.uint8))
    n_left, n_right = 20 + HANDMADE_FRAMES, HANDMADE_FRAMES
    left = np.full((n_left, *PAD_SHAPE), 100, np.int64)
    for k in range(HANDMADE_FRAMES):
        left[20 + k, 3, 4] = 100 + 15 + 60 * k
    right = np.full((n_right, *PAD_SHAPE), 200, np.int64)
    right[5:, 0, 0] = 1023
    t0 = 1_800_000_000_000_000_000
    for side, values in (("left", left), ("right", right)):
        n = len(values)
        times = t0 + np.arange(n) * 43_000_000
        write_tactile_csv(session / f"tactile_{side}.csv", times, np.arange(n) * 43_000, np.arange(n), values)
    if trajectory:
        frames = np.arange(HANDMADE_FRAMES)
        write_trajectory(
            session / "trajectory.csv",
            pa.table(
                {
                    "demo_id": ["demo_00"] * HANDMADE_FRAMES,
                    "frame_idx": frames.astype(np.int32),
                    "timestamp": frames / 30.0,
                    "state": np.full(HANDMADE_FRAMES, 2, np.int32),
                    "is_lost": frames == 5,
                    "is_keyframe": np.zeros(HANDMADE_FRAMES, bool),
                    "x": frames.astype(float),
                    "y": np.zeros(HANDMADE_FRAMES),
                    "z": np.zeros(HANDMADE_FRAMES),
                    "q_x": np.zeros(HANDMADE_FRAMES),
                    "q_y": np.zeros(HANDMADE_FRAMES),
                    "q_z": np.zeros(HANDMADE_FRAMES),
                    "q_w": np.ones(HANDMADE_FRAMES),
                    "gripper_width": (0.08 - 0.001 * frames).astype(np.float32),
                }
            ),
        )
    image_ns = t0 + 20 * 43_000_000 + np.arange(HANDMADE_FRAMES) * 33_333_333
    for folder in (Path(qr) / session_id, Path(align) / session_id):
        folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(
        pa.table(
            {
                "frame_index": np.arange(HANDMADE_FRAMES, dtype=np.int32),
                "image_time_ns": image_ns.astype(np.int64),
                "tactile_time_ns": image_ns.astype(np.int64),
                "left_row": (20 + np.arange(HANDMADE_FRAMES)).astype(np.int32),
                "right_row": np.arange(HANDMADE_FRAMES, dtype=np.int32),
                "left_dt_ms": np.zeros(HANDMADE_FRAMES, np.float32),
                "right_dt_ms": np.zeros(HANDMADE_FRAMES, np.float32),
                "tactile_gap": np.arange(HANDMADE_FRAMES) == 7,
            },
            schema=PAIRS_SCHEMA,
        ),
        Path(align) / session_id / "demo_00.pairs.parquet",
    )
    (Path(qr) / session_id / "demo_00.clock.json").write_text(
        json.dumps(
            {
                "status": "ok",
                "codes_read": 12,
                "uncertainty_ms": 0.25,
                "drift_ppm": 3.0,
                "residual_p99_ms": 0.5,
            }
        )
    )
    (Path(align) / session_id / "pads.json").write_text(
        json.dumps(
            {"left": {"drops": 0, "residual_p99_ms": 1.0}, "right": {"drops": 2, "residual_p99_ms": 1.5}}
        )
    )
    for folder in (Path(qr) / session_id, Path(align) / session_id):
        write_quarantine(folder, [])
    return session


def record_mujoco_dataset(root: Path, task: str, prefix: str, seeds: list[int], duration_s: float = 3.0):
    """(raw root, dataset folder) of one `duration_s` demo of `task` a seed, each in its own session
    `<prefix>-<n>` recorded in the MuJoCo world, synced by the oracle and assembled at 32 px."""
    from touchwild.formats.session import Sensors, SessionMeta
    from touchwild.pipeline.dataset.config import DatasetParams
    from touchwild.pipeline.stages.dataset import run_dataset
    from touchwild.sim.recorder import RecorderConfig, record_session
    from touchwild.sim.source import DemoSpec
    from touchwild.sim.world.source import make_source

    raw, qr, align, out = (root / n for n in ("raw", "qr", "align", "out"))
    for n, seed in enumerate(seeds):
        meta = SessionMeta(
            session_id=f"{prefix}-{n}", task=task, environment="lab", gripper="tw-sim",
            sensors=Sensors(left="pad-L0", right="pad-R0"),
        )  # fmt: skip
        config = RecorderConfig(preroll_s=0.2, postroll_s=0.2)
        record_session(raw, meta, [DemoSpec(task, "lab", seed, duration_s)], make_source, config, seed=seed)
    oracle_sync(raw, qr, align)
    dataset = run_dataset(raw, qr, align, out, DatasetParams(image_size_px=32, row_group_rows=32, workers=2))
    return raw, dataset.dataset_dir
