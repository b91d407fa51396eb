"""A recorded-then-ingested frame equals the env's live observation of the same state.

Tolerances: the recorded image went through the MP4 (H.264) before the dataset's crop, resize
and JPEG; the live one skips the MP4, so the two differ by its compression (mean absolute
difference < 5 grey levels; measured 3.5, where 1 s of motion changes more than 10). The recorded pads
carry the recorder's ADC noise (1.5 counts, i.e. 0.0025 of the 600-count scale) where the live
reading is taken noise-free here: max difference 0.02, mean 0.004. The task opens with the
fingers free (fluid transfer), so the dataset's quiet-frame baseline is the unloaded pad's.
"""

import numpy as np
import pyarrow.parquet as pq
import pytest

from touchwild.formats import ground_truth as gt
from touchwild.formats.preprocess import PadCalibration, decode_jpeg
from touchwild.formats.session import Sensors, SessionMeta
from touchwild.sim.env import EnvConfig, Observer
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.source import DemoSpec
from touchwild.sim.world.source import MujocoDemoSource, make_source

IMAGE_TOL = 5.0  # mean absolute difference, grey levels (see the module docstring)


@pytest.mark.slow
def test_ingested_frame_equals_the_live_observation(tmp_path, monkeypatch):
    import json

    from touchwild.pipeline.commands.ingest import run_ingest

    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    raw, out = tmp_path / "raw", tmp_path / "out"
    meta = SessionMeta(
        session_id="eq-fluid",
        task="fluid_transfer",
        environment="office",
        gripper="tw-sim",
        sensors=Sensors(left="pad-L3", right="pad-R3"),
    )
    spec = DemoSpec("fluid_transfer", "office", 4, 6.0)
    session = record_session(
        raw, meta, [spec], make_source, RecorderConfig(preroll_s=0.5, postroll_s=0.5), seed=4
    )
    run_ingest(raw, out, None, figures=False)

    files = [p for p in (out / "dataset").rglob("*.parquet") if "image_jpeg" in pq.read_schema(p).names]
    rows = [row for f in files for row in pq.ParquetFile(f).read().to_pylist()]
    pairs = pq.read_table(out / "align" / session.name / "demo_00.pairs.parquet").to_pydict()
    truth = gt.read_ground_truth(session)
    frames = truth.demos["demo_00"]
    start_ns = int(frames.host_time_ns[0])
    calibrations = tuple(
        PadCalibration.from_dict(json.loads((out / "dataset" / "calibration" / f"{sid}.json").read_text()))
        for sid in ("pad-L3", "pad-R3")
    )
    observer = Observer(EnvConfig(), calibrations)

    task_start_ns = start_ns + int(truth.task_start_s("demo_00") * 1e9)  # the source's time 0
    picks = [int(np.searchsorted(frames.host_time_ns, task_start_ns + s * 1e9)) for s in (1.8, 2.5, 3.2)]
    assert not frames.qr_in_view[picks].any(), "the chosen frames still show the QR lead-in"
    by_frame = {r["frame_index"]: r for r in rows}
    pair_at = {f: i for i, f in enumerate(pairs["frame_index"])}
    events = []  # (true time s, kind, frame)
    for k in picks:
        events.append(((int(frames.host_time_ns[k]) - task_start_ns) / 1e9, "image", k))
        for side in ("left", "right"):
            row = pairs[f"{side}_row"][pair_at[k]]
            events.append(
                ((int(truth.pads[side].sample_ns_by_csv_row()[row]) - task_start_ns) / 1e9, side, k)
            )
    live = MujocoDemoSource(DemoSpec("fluid_transfer", "office", 4, 6.0, ("pad-L3", "pad-R3")))
    images, pads = {}, {}
    for t, kind, k in sorted(events):
        live.advance(max(t, 0.0))
        if kind == "image":
            images[k] = observer.image(live.render()).astype(float)
        else:
            pads[(k, kind)] = live.tactile_counts()[0 if kind == "left" else 1]
    for k in picks:
        recorded = decode_jpeg(by_frame[k]["image_jpeg"]).astype(float)
        assert np.abs(recorded - images[k]).mean() < IMAGE_TOL
        tactile = observer.tactile(np.stack([pads[(k, "left")], pads[(k, "right")]]))  # (24, 32)
        stored = np.asarray(by_frame[k]["tactile"], np.float32).reshape(24, 32)
        assert stored.max() > 0.05  # the bulb is held: the comparison is not of two blanks
        assert np.abs(stored - tactile).max() < 0.02 and np.abs(stored - tactile).mean() < 0.004
    far = decode_jpeg(by_frame[picks[0] + 60]["image_jpeg"]).astype(float)  # 1 s later
    assert np.abs(far - images[picks[0]]).mean() > 2 * IMAGE_TOL  # the image check can fail
