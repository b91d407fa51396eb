"""`ground_truth/` beside a simulated session: the true times and states the pipeline must recover.

The pipeline never reads it; tests and benchmarks do. Layout (all Parquet, all times host clock,
Unix epoch ns, int64):

  truth.yaml        format version, session id, the clock parameters that were drawn
  frames.parquet    one row per video frame: demo_id, frame_index, camera_time_s (container
                    time), host_time_ns (mid-exposure), exposure_start_ns, exposure_end_ns,
                    qr_in_view (the whole code is inside the frame), qr_payload / qr_weight (the
                    code lit longest during the exposure and its share of it, whenever any part
                    of the code is in the frame; "" and 0 when none), qr_second_payload /
                    qr_second_weight (the other code of a blend; "" and 0 when none)
  codes.parquet     one row per QR code drawn: code_index, payload, drawn_ns (= the time it
                    encodes), lit_ns (first lit on the screen), unlit_ns (replaced)
  pad_<side>.parquet  one row per pad sample, dropped ones included: csv_row (data row index in
                    tactile_<side>.csv, -1 when dropped), seq, device_time_us, boot (0, then +1 per
                    pad reset), sample_ns (true sampling time), arrival_ns (= host_time_ns in the
                    CSV), true_counts (noise-free (12, 32) counts, row-major)
  state.parquet     per video frame: demo_id, frame_index, host_time_ns, then the source's named
                    float task-state columns (null where a demo's source lacks one)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import yaml

from touchwild.formats.atomic import atomic_path, atomic_write_text
from touchwild.formats.pads import PAD_SHAPE, PAD_TAXELS
from touchwild.formats.session import GROUND_TRUTH_DIR

GROUND_TRUTH_VERSION = 1
TRUTH_FILE = "truth.yaml"

FRAMES_SCHEMA = pa.schema(
    [
        ("demo_id", pa.string()),
        ("frame_index", pa.int32()),
        ("camera_time_s", pa.float64()),
        ("host_time_ns", pa.int64()),
        ("exposure_start_ns", pa.int64()),
        ("exposure_end_ns", pa.int64()),
        ("qr_in_view", pa.bool_()),
        ("qr_payload", pa.string()),
        ("qr_weight", pa.float32()),
        ("qr_second_payload", pa.string()),
        ("qr_second_weight", pa.float32()),
    ]
)
CODES_SCHEMA = pa.schema(
    [
        ("code_index", pa.int32()),
        ("payload", pa.string()),
        ("drawn_ns", pa.int64()),
        ("lit_ns", pa.int64()),
        ("unlit_ns", pa.int64()),
    ]
)
PAD_SCHEMA = pa.schema(
    [
        ("csv_row", pa.int64()),
        ("seq", pa.int64()),
        ("device_time_us", pa.int64()),
        ("boot", pa.int32()),
        ("sample_ns", pa.int64()),
        ("arrival_ns", pa.int64()),
        ("true_counts", pa.list_(pa.uint16(), PAD_TAXELS)),
    ]
)
STATE_KEYS = ["demo_id", "frame_index", "host_time_ns"]


class GroundTruthError(ValueError):
    """A ground_truth/ folder that is missing or does not match this format."""


@dataclass(frozen=True)
class DemoFrames:
    """The true timing of one video's frames, indexed by frame index."""

    demo_id: str
    camera_time_s: np.ndarray  # (F,) float64 container time
    host_time_ns: np.ndarray  # (F,) int64 mid-exposure
    exposure_start_ns: np.ndarray  # (F,) int64
    exposure_end_ns: np.ndarray  # (F,) int64
    qr_in_view: np.ndarray  # (F,) bool
    qr_payload: np.ndarray  # (F,) object str, "" when no code
    qr_weight: np.ndarray  # (F,) float32 share of the exposure
    qr_second_payload: np.ndarray  # (F,) object str
    qr_second_weight: np.ndarray  # (F,) float32


@dataclass(frozen=True)
class PadTruth:
    """Every sample one pad took, dropped or not, in sampling order."""

    side: str
    csv_row: np.ndarray  # (N,) int64, -1 when the host never got it
    seq: np.ndarray  # (N,) int64
    device_time_us: np.ndarray  # (N,) int64
    boot: np.ndarray  # (N,) int32
    sample_ns: np.ndarray  # (N,) int64 true sampling time
    arrival_ns: np.ndarray  # (N,) int64
    true_counts: np.ndarray  # (N, 12, 32) uint16 noise-free

    @property
    def received(self) -> np.ndarray:
        """(N,) bool: the rows that are in the CSV."""
        return self.csv_row >= 0

    def sample_ns_by_csv_row(self) -> np.ndarray:
        """(R,) int64: the true sampling time of each CSV data row, in file order."""
        rows = self.csv_row[self.received]
        out = np.empty(len(rows), np.int64)
        out[rows] = self.sample_ns[self.received]
        return out


@dataclass(frozen=True)
class GroundTruth:
    session_id: str
    meta: dict  # truth.yaml: version and the drawn clock parameters
    demos: dict[str, DemoFrames]
    codes: pa.Table  # CODES_SCHEMA
    pads: dict[str, PadTruth]  # "left", "right"
    state: pa.Table  # STATE_KEYS + float columns

    def demo_state(self, demo_id: str) -> pa.Table:
        return self.state.filter(pc.equal(self.state.column("demo_id"), demo_id))

    def task_start_s(self, demo_id: str) -> float:
        """Video time at which the demo's task starts (after its QR lead-in and settle): the
        source's time 0."""
        for demo in self.meta.get("demos", []):
            if demo.get("demo_id") == demo_id:
                return float(demo.get("task_start_s", 0.0))
        raise GroundTruthError(f"{self.session_id}: truth.yaml lists no demo {demo_id!r}")


def ground_truth_dir(session_dir: Path) -> Path:
    return Path(session_dir) / GROUND_TRUTH_DIR


def _write_table(path: Path, table: pa.Table) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def write_truth_meta(gt_dir: Path, meta: dict) -> None:
    atomic_write_text(
        Path(gt_dir) / TRUTH_FILE, yaml.safe_dump({"version": GROUND_TRUTH_VERSION, **meta}, sort_keys=False)
    )


def write_frames(gt_dir: Path, columns: dict[str, list | np.ndarray]) -> None:
    _write_table(Path(gt_dir) / "frames.parquet", pa.table(columns, schema=FRAMES_SCHEMA))


def write_codes(gt_dir: Path, columns: dict[str, list | np.ndarray]) -> None:
    _write_table(Path(gt_dir) / "codes.parquet", pa.table(columns, schema=CODES_SCHEMA))


def write_pad(gt_dir: Path, side: str, columns: dict[str, list | np.ndarray]) -> None:
    """`columns` per PAD_SCHEMA; `true_counts` may be an (N, 12, 32) integer array."""
    counts = np.asarray(columns["true_counts"], np.uint16).reshape(-1, PAD_TAXELS)  # (N, 384)
    flat = pa.FixedSizeListArray.from_arrays(pa.array(counts.reshape(-1), pa.uint16()), PAD_TAXELS)
    arrays = [flat if f.name == "true_counts" else pa.array(columns[f.name], f.type) for f in PAD_SCHEMA]
    _write_table(Path(gt_dir) / f"pad_{side}.parquet", pa.Table.from_arrays(arrays, schema=PAD_SCHEMA))


def write_state(gt_dir: Path, rows: list[dict[str, float | int | str]]) -> None:
    """One dict per video frame: STATE_KEYS plus the source's float state."""
    names = sorted({k for row in rows for k in row} - set(STATE_KEYS))
    fields = [
        FRAMES_SCHEMA.field("demo_id"),
        FRAMES_SCHEMA.field("frame_index"),
        FRAMES_SCHEMA.field("host_time_ns"),
    ]
    schema = pa.schema(fields + [pa.field(n, pa.float64()) for n in names])
    table = pa.table({n: [row.get(n) for row in rows] for n in schema.names}, schema=schema)
    _write_table(Path(gt_dir) / "state.parquet", table)


def _read_table(path: Path, schema: pa.Schema | None) -> pa.Table:
    if not path.is_file():
        raise GroundTruthError(f"{path}: missing; regenerate the session with `touchwild sim record`")
    table = pq.read_table(path)
    if schema is not None and not table.schema.equals(schema):
        raise GroundTruthError(f"{path}: schema {table.schema} is not {schema}; regenerate the session")
    return table


def read_state(session_dir: Path) -> pa.Table:
    """`ground_truth/state.parquet` of a session alone (STATE_KEYS + float columns), without the
    frames, codes and pad tables `read_ground_truth` also decodes."""
    return _read_table(ground_truth_dir(session_dir) / "state.parquet", None)


def session_truths(raw: Path) -> dict[str, tuple[Path, dict]]:
    """Session id -> (session folder, its truth.yaml) for every session under `raw` with a ground
    truth (the simulated ones), in path order."""
    found = {}
    for truth in sorted(Path(raw).rglob(f"{GROUND_TRUTH_DIR}/{TRUTH_FILE}")):
        meta = yaml.safe_load(truth.read_text()) or {}
        found[str(meta.get("session_id", truth.parent.parent.name))] = (truth.parent.parent, meta)
    return found


def read_ground_truth(session_dir: Path) -> GroundTruth:
    gt_dir = ground_truth_dir(session_dir)
    meta_path = gt_dir / TRUTH_FILE
    if not meta_path.is_file():
        raise GroundTruthError(f"{meta_path}: missing; only simulated sessions have ground truth")
    meta = yaml.safe_load(meta_path.read_text())
    if meta.get("version") != GROUND_TRUTH_VERSION:
        raise GroundTruthError(
            f"{meta_path}: version {meta.get('version')}, expected {GROUND_TRUTH_VERSION}; regenerate"
        )
    frames = _read_table(gt_dir / "frames.parquet", FRAMES_SCHEMA)
    demos = {}
    for demo_id in sorted(set(frames.column("demo_id").to_pylist())):
        rows = frames.filter(pc.equal(frames.column("demo_id"), demo_id)).sort_by("frame_index")
        col = {name: rows.column(name).to_numpy(zero_copy_only=False) for name in rows.column_names}
        del col["demo_id"], col["frame_index"]
        demos[demo_id] = DemoFrames(demo_id, **col)
    pads = {}
    for side in ("left", "right"):
        table = _read_table(gt_dir / f"pad_{side}.parquet", PAD_SCHEMA)
        col = {n: table.column(n).to_numpy() for n in PAD_SCHEMA.names if n != "true_counts"}
        counts = table.column("true_counts").combine_chunks().flatten().to_numpy().reshape(-1, *PAD_SHAPE)
        pads[side] = PadTruth(side, true_counts=counts, **col)
    codes = _read_table(gt_dir / "codes.parquet", CODES_SCHEMA)
    state = read_state(session_dir)
    return GroundTruth(str(meta.get("session_id", "")), meta, demos, codes, pads, state)
