"""Stages of a toy DVC project for the Dagster tests, built on the real per-session cache and
dataset contract (schema, episodes, quarantine, hive samples), small enough to run in a second.

    python toy_stages.py decode RAW OUT          per session: <OUT>/<sid>/codes.parquet + metrics
    python toy_stages.py dataset RAW DECODED OUT per session cache, then <OUT>/dataset/ assembled
    python toy_stages.py summary DATASET OUT     one JSON over the whole dataset

A session's `sync.yaml` may set `residual_ms` (its QR residual), `gap_samples` (each demo's samples
near a missing pad frame) and `bad_demos` (quarantined).
"""

import json
import os
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from touchwild.formats.schema import EPISODES_SCHEMA, QUARANTINE_SCHEMA, SAMPLES_SCHEMA
from touchwild.formats.session import find_sessions
from touchwild.pipeline.session_cache import run_sessions, session_files


def _sync(session_dir: Path) -> dict:
    path = session_dir / "sync.yaml"
    return yaml.safe_load(path.read_text()) if path.is_file() else {}


def decode_work(session_dir: Path, tmp: Path) -> dict:
    values = np.frombuffer((session_dir / "session.yaml").read_bytes(), np.uint8).astype(np.int64)  # (B,)
    pq.write_table(pa.table({"byte": values}), tmp / "codes.parquet")
    return {"codes": int(values.size), "residual_ms": float(_sync(session_dir).get("residual_ms", 1.0))}


def dataset_work(session_dir: Path, tmp: Path) -> dict:
    decoded = Path(os.environ["TOY_DECODED"]) / session_dir.name
    codes = pq.read_table(decoded / "codes.parquet")["byte"].to_numpy()  # (B,)
    sync, sid = _sync(session_dir), session_dir.name
    bad = set(sync.get("bad_demos", []))
    rows, episodes, quarantine = [], [], []
    for demo in ("d0", "d1"):
        if demo in bad:
            quarantine.append(
                {
                    "session_id": sid,
                    "demo_id": demo,
                    "stage": "align",
                    "path": str(session_dir),
                    "reason": "no QR code in the lead-in",
                }
            )
            continue
        n = 3
        rows += [
            {
                "session_id": sid,
                "demo_id": demo,
                "task": "cup",
                "environment": "lab",
                "frame_index": i,
                "image_time_ns": int(codes[i]),
                "tactile_time_ns": int(codes[i]) + 1,
                "image_jpeg": b"\xff\xd8",
                "tactile": [0.5] * 768,
                "pose": None,
                "gripper_width": None,
                "tactile_gap": False,
            }
            for i in range(n)
        ]
        episodes.append(
            {
                "session_id": sid,
                "demo_id": demo,
                "task": "cup",
                "environment": "lab",
                "samples": n,
                "video_frames": n,
                "qr_codes": 5,
                "qr_residual_p99_ms": float(sync.get("residual_ms", 1.0)),
                "qr_uncertainty_ms": 0.5,
                "pad_drops_left": 0,
                "pad_drops_right": 0,
                "tactile_gap_samples": int(sync.get("gap_samples", 0)),
                "has_pose": False,
                "flags": [],
            }
        )
    schema = pa.schema([f for f in SAMPLES_SCHEMA if f.name != "task"])
    samples = pa.Table.from_pylist([{k: v for k, v in r.items() if k != "task"} for r in rows], schema=schema)
    pq.write_table(samples, tmp / "samples.parquet")
    pq.write_table(pa.Table.from_pylist(episodes, schema=EPISODES_SCHEMA), tmp / "episodes.parquet")
    pq.write_table(pa.Table.from_pylist(quarantine, schema=QUARANTINE_SCHEMA), tmp / "quarantine.parquet")
    return {"samples": len(rows), "quarantined": len(quarantine)}


def _jobs(raw: Path) -> dict:
    return {d.name: (d, session_files(d)) for d in find_sessions(raw)}


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, sort_keys=True))


def decode(raw: str, out: str) -> None:
    report = run_sessions("decode", _jobs(Path(raw)), Path(out), {"v": 1}, decode_work, workers=2)
    print(f"decode: computed {report.computed}, cached {report.cached}")
    _write_json(
        Path("metrics/decode.json"),
        {"sessions": len(report.metrics), "codes": sum(m["codes"] for m in report.metrics.values())},
    )
    figures = Path("reports/toy")
    figures.mkdir(parents=True, exist_ok=True)
    import cv2

    for sid in report.metrics:
        image = np.full((40, 60, 3), 30 * len(sid) % 255, np.uint8)  # (H, W, 3)
        cv2.imwrite(str(figures / f"{sid}_fit.png"), image)
    if os.environ.get("TOY_MLFLOW") == "1":
        from touchwild.pipeline.tracking import stage_run

        with stage_run("decode", params={"v": 1}, inputs=[Path(raw)]) as run:
            run.log_metrics({"sessions": len(report.metrics)})


def dataset(raw: str, decoded: str, out: str) -> None:
    os.environ["TOY_DECODED"] = str(Path(decoded).resolve())
    cache, target = Path(out) / "dataset_cache", Path(out) / "dataset"
    report = run_sessions("dataset", _jobs(Path(raw)), cache, {"v": 1}, dataset_work, workers=2)
    sessions = sorted(report.metrics)
    samples = target / "samples" / "task=cup"
    samples.mkdir(parents=True, exist_ok=True)
    for old in samples.glob("*.parquet"):
        old.unlink()
    for sid in sessions:
        table = pq.read_table(cache / sid / "samples.parquet")
        if table.num_rows:
            pq.write_table(table, samples / f"{sid}.parquet")
    for name in ("episodes", "quarantine"):
        parts = [pq.read_table(cache / sid / f"{name}.parquet") for sid in sessions]
        pq.write_table(pa.concat_tables(parts), target / f"{name}.parquet")
    _write_json(Path("metrics/dataset.json"), {"samples": sum(m["samples"] for m in report.metrics.values())})


def summary(dataset_dir: str, out: str) -> None:
    episodes = pq.read_table(Path(dataset_dir) / "episodes.parquet")
    _write_json(Path(out), {"episodes": episodes.num_rows})


if __name__ == "__main__":
    {"decode": decode, "dataset": dataset, "summary": summary}[sys.argv[1]](*sys.argv[2:])
