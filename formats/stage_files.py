"""The files qr_decode and align write per session, named once: the contract their readers use.

qr_decode: `<qr>/<session>/<demo>.clock.json` (the camera -> host clock fit, or why there is none).
align: `<align>/<session>/pads.json` (per-pad clock fits, drops, resets, what reading the CSVs
removed) and `<demo>.pairs.parquet` (one row per sample, :data:`PAIRS_SCHEMA`).
Both also write `quarantine.json` (``touchwild.formats.quarantine``).
"""

from __future__ import annotations

import pyarrow as pa

CLOCK_SUFFIX = ".clock.json"
PADS_FILE = "pads.json"
PAIRS_SUFFIX = ".pairs.parquet"
PAIRS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),  # the video frame, in decode order
        ("image_time_ns", pa.int64()),  # its host time (the QR clock fit)
        ("tactile_time_ns", pa.int64()),  # host time of the pad samples paired with it
        ("left_row", pa.int32()),  # data row of tactile_left.csv
        ("right_row", pa.int32()),
        ("left_dt_ms", pa.float32()),  # image time - that pad sample's time
        ("right_dt_ms", pa.float32()),
        ("tactile_gap", pa.bool_()),  # a pad frame was missing near this sample
    ]
)
