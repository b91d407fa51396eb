"""The dataset stage against closed-form expectations (hand-made session) and simulated sessions."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
from _dataset_fixtures import HANDMADE_FRAMES, oracle_sync, write_handmade_session

from touchwild.formats.dataset import open_dataset
from touchwild.formats.pads import TACTILE_SHAPE
from touchwild.formats.preprocess import PadCalibration, decode_jpeg
from touchwild.formats.schema import SAMPLES_SCHEMA, check_schema
from touchwild.pipeline.dataset.config import CalibrationParams, DatasetParams
from touchwild.pipeline.stages.dataset import run_dataset

PARAMS = DatasetParams(
    calibration=CalibrationParams(scale_counts=600.0, deadband_counts=15.0), row_group_rows=4, workers=2
)


@pytest.fixture
def handmade(tmp_path):
    raw, qr, align, out = (tmp_path / n for n in ("raw", "qr", "align", "out"))
    write_handmade_session(raw, qr, align)
    return raw, qr, align, out


def _samples(dataset_dir):
    handle = open_dataset(dataset_dir)
    (path,) = handle.files()
    return handle, pq.read_table(path).sort_by("frame_index")


def test_samples_have_closed_form_tactile_images_and_poses(handmade):
    result = run_dataset(*handmade, PARAMS)
    handle, table = _samples(result.dataset_dir)
    assert table.num_rows == HANDMADE_FRAMES
    check_schema(table, SAMPLES_SCHEMA, "samples")
    tactile = np.asarray(table.column("tactile").combine_chunks().flatten()).reshape(-1, *TACTILE_SHAPE)
    for i in range(HANDMADE_FRAMES):
        expected = np.zeros(TACTILE_SHAPE, np.float32)
        expected[3, 4] = 0.1 * i  # left pad, absolute scale: (60 i) / 600
        expected[12, 0] = 1.0 if i >= 5 else 0.0  # right pad in rows 12-23, saturated at 1
        np.testing.assert_allclose(tactile[i], expected, atol=1e-6)
        image = decode_jpeg(table.column("image_jpeg")[i].as_py())
        assert (
            image.shape == (224, 224, 3) and round(image.mean() / 20) == i
        )  # the right frame (levels 20 apart)
    poses = table.column("pose").to_pylist()
    assert poses[5] is None and table.column("gripper_width")[5].as_py() is None  # SLAM lost that frame
    assert [p[0] for i, p in enumerate(poses) if i != 5] == [
        float(i) for i in range(HANDMADE_FRAMES) if i != 5
    ]
    assert table.column("tactile_gap").to_pylist() == [i == 7 for i in range(HANDMADE_FRAMES)]
    assert pq.ParquetFile(handle.files()[0]).metadata.num_row_groups == 3  # 4 + 4 + 2 rows


def test_episode_row_and_calibration_files(handmade):
    result = run_dataset(*handmade, PARAMS)
    handle = open_dataset(result.dataset_dir)
    (episode,) = handle.episodes.to_pylist()
    assert episode["samples"] == HANDMADE_FRAMES and episode["pair_rows"] == HANDMADE_FRAMES
    assert (
        episode["qr_codes"] == 12 and episode["qr_uncertainty_ms"] == 0.25 and episode["pad_drops_right"] == 2
    )
    assert episode["tactile_gap_samples"] == 1 and episode["samples_without_pose"] == 1
    assert set(episode["flags"]) == {"tactile_gap", "pad_drops", "pose_partial"}
    assert episode["file"] == "samples/task=hand%20task/hand-00__demo_00.parquet"
    doc = json.loads((result.dataset_dir / "calibration" / "hand-L.json").read_text())
    calibration = PadCalibration.from_dict(doc)  # loadable for live observations
    assert calibration.scale_counts == 600.0 and np.all(calibration.baseline == 100.0)
    assert doc["scale_source"] == "params" and list(doc["sessions"]) == ["hand-00"]
    card = (result.dataset_dir / "README.md").read_text()
    assert "demos: 1 = 1 in the dataset + 0 quarantined" in card and "| hand task | 1 | 10 |" in card


def test_lead_in_frames_are_left_out_and_counted(handmade):
    raw, qr, align, out = handmade
    clock_path = qr / "hand-00" / "demo_00.clock.json"
    clock = json.loads(clock_path.read_text())
    clock.update(lead_in_end_frame=3, fps=30.0)  # codes seen up to frame 2; margin 0.1 s = 3 frames
    clock_path.write_text(json.dumps(clock))
    result = run_dataset(raw, qr, align, out, PARAMS.model_copy(update={"lead_in_margin_s": 0.1}))
    handle, table = _samples(result.dataset_dir)
    assert table.column("frame_index").to_pylist() == [6, 7, 8, 9]
    (episode,) = handle.episodes.to_pylist()
    assert (episode["samples"], episode["rows_in_lead_in"], episode["pair_rows"]) == (4, 6, HANDMADE_FRAMES)
    assert "6 in the QR lead-in" in (result.dataset_dir / "README.md").read_text()
    kept = run_dataset(raw, qr, align, out, PARAMS.model_copy(update={"skip_lead_in": False}))
    assert open_dataset(kept.dataset_dir).episodes.column("samples").to_pylist() == [HANDMADE_FRAMES]


def test_sensor_calibration_file_sets_the_scale(handmade):
    raw = handmade[0]
    (raw / "calibration").mkdir()
    (raw / "calibration" / "hand-L.json").write_text(
        json.dumps({"scale_counts": 300.0, "deadband_counts": 15.0})
    )
    result = run_dataset(*handmade, PARAMS)
    _, table = _samples(result.dataset_dir)
    tactile = np.asarray(table.column("tactile").combine_chunks().flatten()).reshape(-1, *TACTILE_SHAPE)
    np.testing.assert_allclose(tactile[:, 3, 4], np.minimum(0.2 * np.arange(HANDMADE_FRAMES), 1.0), atol=1e-6)
    doc = json.loads((result.dataset_dir / "calibration" / "hand-L.json").read_text())
    assert doc["scale_counts"] == 300.0 and doc["scale_source"].endswith("hand-L.json")


def test_session_without_trajectory_has_null_poses(tmp_path):
    raw, qr, align, out = (tmp_path / n for n in ("raw", "qr", "align", "out"))
    write_handmade_session(raw, qr, align, trajectory=False)
    result = run_dataset(raw, qr, align, out, PARAMS)
    handle, table = _samples(result.dataset_dir)
    assert table.column("pose").null_count == HANDMADE_FRAMES
    assert handle.episodes.column("has_pose").to_pylist() == [False]


def test_unreadable_trajectory_keeps_the_demo_without_poses_and_says_why(handmade):
    raw = handmade[0]
    (raw / "hand-00" / "trajectory.csv").write_text("demo_id,frame_idx\nnot,a number\n")
    result = run_dataset(*handmade, PARAMS)
    handle, table = _samples(result.dataset_dir)
    assert table.num_rows == HANDMADE_FRAMES and table.column("pose").null_count == HANDMADE_FRAMES
    assert "trajectory_unreadable" in handle.episodes.column("flags").to_pylist()[0]
    card = (result.dataset_dir / "README.md").read_text()
    assert "trajectory_unreadable: 1" in card and "trajectory.csv" in card


def test_nan_and_malformed_trajectory_rows_cost_only_their_frames_poses(handmade):
    raw = handmade[0]
    path = raw / "hand-00" / "trajectory.csv"
    lines = path.read_text().split("\n")
    x = lines[0].replace('"', "").split(",").index("x")
    for row, value in ((3, "nan"), (7, "abc")):
        fields = lines[row + 1].split(",")
        fields[x] = value
        lines[row + 1] = ",".join(fields)
    path.write_text("\n".join(lines))
    result = run_dataset(*handmade, PARAMS)
    handle, table = _samples(result.dataset_dir)
    poses = table.column("pose").to_pylist()
    assert [i for i, p in enumerate(poses) if p is None] == [3, 5, 7]  # 5: SLAM lost it
    assert all(np.isfinite(p).all() for p in poses if p is not None)
    (episode,) = handle.episodes.to_pylist()
    assert episode["has_pose"] and episode["samples_without_pose"] == 3
    assert episode["trajectory_rows_dropped"] == 2 and "trajectory_rows_dropped" in episode["flags"]
    assert "2 malformed rows" in (result.dataset_dir / "README.md").read_text()


def test_pair_rows_without_a_frame_quarantine_a_truncated_demo(handmade):
    raw, qr, align, out = handmade
    pairs_path = align / "hand-00" / "demo_00.pairs.parquet"
    pairs = pq.read_table(pairs_path).to_pydict()
    pairs["frame_index"] = [i + 5 for i in pairs["frame_index"]]  # align says frames 5..14; the video has 10
    pq.write_table(
        pq.read_table(pairs_path).from_pydict(pairs, schema=pq.read_schema(pairs_path)), pairs_path
    )
    result = run_dataset(raw, qr, align, out, PARAMS)
    handle = open_dataset(result.dataset_dir)
    assert handle.episodes.num_rows == 0
    (entry,) = handle.quarantine.to_pylist()
    assert entry["stage"] == "dataset" and "video ended after 10 frames" in entry["reason"]
    assert (
        result.summary.demos == 1
        and result.summary.demos_quarantined == 1
        and result.summary.demos_unaccounted == 0
    )


def test_cache_recomputes_only_changed_sessions_and_tables_follow_the_raw_root(tmp_path, make_sessions):
    raw, qr, align, out = (tmp_path / n for n in ("raw", "qr", "align", "out"))
    sessions = make_sessions(n_sessions=2, demos=1, duration_s=2.0)
    shutil.copytree(sessions[0], raw / sessions[0].name)
    oracle_sync(raw, qr, align)
    first = run_dataset(raw, qr, align, out, PARAMS)
    assert first.report.computed == [sessions[0].name]
    shutil.copytree(sessions[1], raw / sessions[1].name)
    oracle_sync(raw, qr, align)
    second = run_dataset(raw, qr, align, out, PARAMS)
    assert second.report.computed == [sessions[1].name] and second.report.cached == [sessions[0].name]
    assert sorted(open_dataset(out).episodes.column("session_id").to_pylist()) == sorted(
        s.name for s in sessions
    )
    shutil.rmtree(raw / sessions[0].name)
    third = run_dataset(raw, qr, align, out, PARAMS)
    assert third.report.removed == [sessions[0].name] and not third.report.computed
    assert open_dataset(out).episodes.column("session_id").to_pylist() == [sessions[1].name]
    assert len(list((out / "dataset" / "samples").rglob("*.parquet"))) == 1


def test_every_demo_is_an_episode_or_quarantined_with_a_reason(tmp_path, make_sessions, damage):
    raw, qr, align, out = (tmp_path / n for n in ("raw", "qr", "align", "out"))
    good, other = (damage.copy(s, raw) for s in make_sessions(n_sessions=2, demos=3, duration_s=2.0, seed=3))
    oracle_sync(raw, qr, align, skip_demos={f"{good.name}/demo_01": "no QR clock code in the lead-in"})
    damage.truncate_video(good / "demo_02.MP4", keep_fraction=0.4)
    (align / other.name / "demo_00.pairs.parquet").unlink()  # align lost a demo without saying why
    (other / "session.yaml").write_text(
        "task: [unclosed"
    )  # and the other session's metadata broke after align
    result = run_dataset(raw, qr, align, out, PARAMS)
    handle = open_dataset(result.dataset_dir)
    reasons = {
        (q["session_id"], q["demo_id"], q["stage"]): q["reason"] for q in handle.quarantine.to_pylist()
    }
    assert "no QR clock code" in reasons[(good.name, "demo_01", "align")]
    assert (
        "cannot be decoded" in reasons[(good.name, "demo_02", "dataset")]
    )  # a cut MP4 loses its index (moov) atom
    assert "session.yaml" in reasons[(other.name, "", "dataset")]
    assert handle.episodes.column("demo_id").to_pylist() == ["demo_00"]
    s = result.summary
    assert (s.demos, s.episodes, s.demos_quarantined, s.demos_unaccounted) == (6, 1, 5, 0)
    card = (result.dataset_dir / "README.md").read_text()
    assert "demos: 6 = 1 in the dataset + 5 quarantined" in card and "no QR clock code" in card
