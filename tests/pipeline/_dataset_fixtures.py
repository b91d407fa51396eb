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

from touchwild.formats.session import find_sessions

PAIRS_SCHEMA = pa.schema([
    ("frame_index", pa.int32()), ("image_time_ns", pa.int64()), ("tactile_time_ns", pa.int64()),
    ("left_row", pa.int32()), ("right_row", pa.int32()), ("left_dt_ms", pa.float32()),
    ("right_dt_ms", pa.float32()), ("tactile_gap", pa.bool_()),
])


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
                quarantine.append({"demo_id": demo_id, "stage": "align", "path": str(session / f"{demo_id}.MP4"), "reason": skip_demos[key]})
                continue
            image_ns = rows["host_time_ns"].to_numpy(np.int64)  # (F,)
            picks = {}
            for side, pad in pads.items():
                sample_ns = pad["sample_ns"].to_numpy(np.int64)
                at = np.clip(np.searchsorted(sample_ns, image_ns, side="right") - 1, 0, len(sample_ns) - 1)
                picks[side] = (pad["csv_row"].to_numpy()[at].astype(np.int32), (image_ns - sample_ns[at]) / 1e6)
            table = pa.table({
                "frame_index": rows["frame_index"].to_numpy(np.int32), "image_time_ns": image_ns,
                "tactile_time_ns": image_ns, "left_row": picks["left"][0], "right_row": picks["right"][0],
                "left_dt_ms": picks["left"][1].astype(np.float32), "right_dt_ms": picks["right"][1].astype(np.float32),
                "tactile_gap": np.abs(picks["left"][1]) > 100,
            }, schema=PAIRS_SCHEMA)
            pq.write_table(table, align_out / f"{demo_id}.pairs.parquet")
            (qr_out / f"{demo_id}.clock.json").write_text(json.dumps({"status": "ok", "codes_read": 40, "uncertainty_ms": 0.5, "drift_ppm": 10.0, "residual_p99_ms": 0.8}))
        (align_out / "pads.json").write_text(json.dumps({"left": {"drops": 1, "residual_p99_ms": 2.0}, "right": {"drops": 0, "residual_p99_ms": 2.5}}))
        (align_out / "quarantine.json").write_text(json.dumps(quarantine))
        (qr_out / "quarantine.json").write_text("[]")
