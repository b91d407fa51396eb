"""Round trip of the ground_truth/ folder contract."""

import numpy as np
import pytest

from touchwild.formats import ground_truth as gt


def _write_small(session_dir):
    gt_dir = gt.ground_truth_dir(session_dir)
    gt.write_truth_meta(gt_dir, {"session_id": "s1", "camera": {"drift_ppm": 12.5}})
    times = np.array([10, 27, 44], np.int64)
    gt.write_frames(
        gt_dir,
        {
            "demo_id": ["d0"] * 3,
            "frame_index": [2, 0, 1],
            "camera_time_s": [2 / 59.94, 0.0, 1 / 59.94],
            "host_time_ns": times[[2, 0, 1]],
            "exposure_start_ns": times[[2, 0, 1]] - 4,
            "exposure_end_ns": times[[2, 0, 1]] + 4,
            "qr_in_view": [False, True, True],
            "qr_payload": ["", "123", "124"],
            "qr_weight": [0.0, 1.0, 0.6],
            "qr_second_payload": ["", "", "123"],
            "qr_second_weight": [0.0, 0.0, 0.4],
        },
    )
    gt.write_codes(
        gt_dir,
        {
            "code_index": [0, 1],
            "payload": ["123", "124"],
            "drawn_ns": [123, 124],
            "lit_ns": [130, 131],
            "unlit_ns": [131, 140],
        },
    )
    counts = np.arange(3 * 12 * 32, dtype=np.uint16).reshape(3, 12, 32)
    for side in ("left", "right"):
        gt.write_pad(
            gt_dir,
            side,
            {
                "csv_row": [0, -1, 1],
                "seq": [0, 1, 2],
                "device_time_us": [5, 48, 91],
                "boot": [0, 0, 0],
                "sample_ns": [100, 200, 300],
                "arrival_ns": [103, 210, 305],
                "true_counts": counts,
            },
        )
    gt.write_state(
        gt_dir,
        [
            {"demo_id": "d0", "frame_index": 0, "host_time_ns": 10, "force_n": 0.5},
            {"demo_id": "d0", "frame_index": 1, "host_time_ns": 27, "width_m": 0.08},
        ],
    )
    return counts


def test_round_trip(tmp_path):
    counts = _write_small(tmp_path)
    truth = gt.read_ground_truth(tmp_path)
    assert truth.session_id == "s1" and truth.meta["camera"]["drift_ppm"] == 12.5
    demo = truth.demos["d0"]
    assert demo.host_time_ns.tolist() == [10, 27, 44]  # sorted by frame index
    assert demo.qr_payload.tolist() == ["123", "124", ""]
    pad = truth.pads["left"]
    np.testing.assert_array_equal(pad.true_counts, counts)
    assert pad.received.tolist() == [True, False, True]
    assert pad.sample_ns_by_csv_row().tolist() == [100, 300]
    state = truth.demo_state("d0")
    assert state.column("force_n").to_pylist() == [0.5, None]
    assert truth.codes.num_rows == 2


def test_missing_folder_names_the_file(tmp_path):
    with pytest.raises(gt.GroundTruthError, match="truth.yaml"):
        gt.read_ground_truth(tmp_path)
