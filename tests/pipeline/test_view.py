"""`touchwild view --save`: a dataset episode as a Rerun recording, read back with Rerun's own
reader: every stream on the host-clock timeline at the dataset's times; clear errors."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from _dataset_fixtures import oracle_sync
from _rerun_fixtures import instances, read_rrd, times_ns, view

from touchwild.formats.dataset import open_dataset
from touchwild.formats.pads import PAD_COLS, PAD_ROWS, PAD_SIDES, TACTILE_SHAPE
from touchwild.formats.preprocess import colormap
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dvc_run import child_env, reset_signals
from touchwild.pipeline.stages.dataset import run_dataset
from touchwild.pipeline.stages.qr_decode import QrDecodeParams, run_qr_decode

pytest.importorskip("rerun")


@pytest.fixture(scope="module")
def raw_dir(tmp_path_factory, make_sessions):
    raw = tmp_path_factory.mktemp("view") / "raw"
    (session,) = make_sessions(n_sessions=1, demos=2, duration_s=2.0, seed=5)
    raw.mkdir()
    (raw / session.name).symlink_to(session, target_is_directory=True)
    return raw


@pytest.fixture(scope="module")
def dataset_dir(raw_dir):
    qr, align, out = (raw_dir.parent / n for n in ("qr", "align", "out"))
    oracle_sync(raw_dir, qr, align)
    params = DatasetParams(image_size_px=32, row_group_rows=32, workers=1)
    return run_dataset(raw_dir, qr, align, out, params).dataset_dir


def test_a_saved_episode_holds_every_stream_at_the_dataset_s_times(dataset_dir, tmp_path):
    handle = open_dataset(dataset_dir)
    key = handle.keys[1]
    rows = handle.episode(key)
    result = view("--dataset", str(dataset_dir), "--episode", key, "--save", str(tmp_path / "ep.rrd"))
    assert result.exit_code == 0, result.output
    streams = read_rrd(tmp_path / "ep.rrd")

    image_ns = rows["image_time_ns"].to_pylist()
    assert times_ns(streams["/camera"]) == image_ns
    assert instances(streams["/camera"], "EncodedImage:blob")[0] == list(rows["image_jpeg"][0].as_py())

    tactile_ns, first = np.unique(rows["tactile_time_ns"].to_numpy(), return_index=True)
    tactile = np.stack(rows["tactile"].to_numpy(zero_copy_only=False)[first]).reshape(-1, *TACTILE_SHAPE)
    assert len(tactile_ns) > 10  # each pad frame once
    for n, side in enumerate(PAD_SIDES):
        pad = tactile[:, n * PAD_ROWS : (n + 1) * PAD_ROWS]  # (T, 12, 32)
        assert times_ns(streams[f"/tactile/{side}"]) == tactile_ns.tolist()
        buffers = instances(streams[f"/tactile/{side}"], "Image:buffer")
        busiest = int(pad.sum(axis=(1, 2)).argmax())
        pixels = np.array(buffers[busiest], np.float32).reshape(PAD_ROWS, PAD_COLS, 3)
        expected = np.moveaxis(colormap(pad[busiest]), 0, -1) * 255  # (12, 32, 3): the pipeline's colours
        assert len(buffers) == len(tactile_ns) and np.abs(pixels - expected).max() <= 0.5
        assert times_ns(streams[f"/force/{side}"]) == tactile_ns.tolist()
        force = instances(streams[f"/force/{side}"], "Scalars:scalars")
        np.testing.assert_allclose(force, pad.sum(axis=(1, 2)), rtol=1e-5)
    assert times_ns(streams["/force/total"]) == tactile_ns.tolist()
    total = instances(streams["/force/total"], "Scalars:scalars")
    np.testing.assert_allclose(total, tactile.sum(axis=(1, 2)), rtol=1e-5)

    # the pose and width where the trajectory has them (frames without tracking have none)
    tracked = [
        p is not None and w is not None
        for p, w in zip(rows["pose"].to_pylist(), rows["gripper_width"].to_pylist())
    ]
    assert sum(tracked) > len(tracked) // 2
    pose = np.stack(rows["pose"].filter(tracked).to_numpy(zero_copy_only=False))  # (P, 7)
    tracked_ns = [t for t, kept in zip(image_ns, tracked) if kept]
    assert times_ns(streams["/world/gripper"]) == tracked_ns
    translation = instances(streams["/world/gripper"], "Transform3D:translation")
    np.testing.assert_allclose(translation, pose[:, :3], rtol=1e-6)
    quaternion = instances(streams["/world/gripper"], "Transform3D:quaternion")
    np.testing.assert_allclose(quaternion, pose[:, 3:], rtol=1e-6)
    (strip,) = instances(streams["/world/trajectory"], "LineStrips3D:strips")
    np.testing.assert_allclose(strip, pose[:, :3], rtol=1e-6)
    assert times_ns(streams["/gripper_width"]) == tracked_ns
    width = instances(streams["/gripper_width"], "Scalars:scalars")
    np.testing.assert_allclose(width, rows["gripper_width"].filter(tracked).to_numpy(), rtol=1e-6)


def test_the_qr_clock_fit_is_shown_at_each_code_s_time(raw_dir, dataset_dir, tmp_path):
    qr = tmp_path / "qr"
    assert not run_qr_decode(raw_dir, qr, QrDecodeParams(workers=1)).failed  # the real decode and fit
    key = open_dataset(dataset_dir).keys[1]
    clock = json.loads((qr / f"{key}.clock.json").read_text())
    codes = clock["codes"]
    result = view(
        "--dataset", str(dataset_dir), "--episode", key, "--qr", str(qr), "--save", str(tmp_path / "q.rrd")
    )
    assert result.exit_code == 0 and "no QR clock fit" not in result.output, result.output
    streams = read_rrd(tmp_path / "q.rrd")
    assert len(codes["encoded_ns"]) >= 20
    assert times_ns(streams["/qr/first_sighting_ms"]) == codes["encoded_ns"]
    sighting = np.array(codes["first_ms"]) - np.array(codes["lit_ms"])
    np.testing.assert_allclose(instances(streams["/qr/first_sighting_ms"], "Scalars:scalars"), sighting)
    lit = [
        (t, end - start)
        for t, start, end in zip(codes["encoded_ns"], codes["lit_ms"], codes["lit_end_ms"])
        if end
    ]
    assert times_ns(streams["/qr/lit_ms"]) == [t for t, _ in lit]
    np.testing.assert_allclose(instances(streams["/qr/lit_ms"], "Scalars:scalars"), [v for _, v in lit])
    assert "/qr/last_sighting_ms" in streams

    without = view("--dataset", str(dataset_dir), "--episode", key, "--save", str(tmp_path / "n.rrd"))
    assert without.exit_code == 0 and "no QR clock fit shown:" in without.output  # the fixture's has no codes
    assert not any(entity.startswith("/qr") for entity in read_rrd(tmp_path / "n.rrd"))


def test_without_episode_the_first_is_shown(dataset_dir, tmp_path):
    handle = open_dataset(dataset_dir)
    result = view("--dataset", str(dataset_dir.parent), "--save", str(tmp_path / "first.rrd"))
    assert result.exit_code == 0, result.output
    assert f"episode {handle.keys[0]}:" in result.output
    shown = times_ns(read_rrd(tmp_path / "first.rrd")["/camera"])
    assert (
        shown == handle.episode(handle.keys[0], ["frame_index", "image_time_ns"])["image_time_ns"].to_pylist()
    )


def test_a_bad_folder_or_an_unknown_episode_is_one_clear_error(dataset_dir, tmp_path):
    missing = view("--dataset", str(tmp_path / "nowhere"), "--save", str(tmp_path / "x.rrd"))
    assert missing.exit_code == 1 and "Traceback" not in missing.output
    assert f"--dataset {tmp_path / 'nowhere'}" in missing.output and "touchwild ingest" in missing.output
    unknown = view("--dataset", str(dataset_dir), "--episode", "no/such", "--save", str(tmp_path / "y.rrd"))
    assert unknown.exit_code == 1 and "Traceback" not in unknown.output
    assert "--episode no/such: not in" in unknown.output
    assert all(key in unknown.output for key in open_dataset(dataset_dir).keys)  # what it could have been
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "y.rrd").exists()


def test_without_save_the_web_viewer_serves_on_loopback_until_sigterm(dataset_dir, tmp_path):
    ports = []
    for _ in range(2):
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            ports.append(sock.getsockname()[1])
    argv = [str(Path(sys.executable).parent / "touchwild"), "view", "--dataset", str(dataset_dir)]
    argv += ["--web-port", str(ports[0]), "--grpc-port", str(ports[1])]
    log = tmp_path / "view.log"
    with open(log, "wb") as out:
        viewer = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=child_env(),
            start_new_session=True, preexec_fn=reset_signals,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while "Rerun web viewer:" not in log.read_text() and time.monotonic() < deadline:
            assert viewer.poll() is None, log.read_text()
            time.sleep(0.5)
        address = f"http://127.0.0.1:{ports[0]}/?url=rerun%2Bhttp://127.0.0.1:{ports[1]}/relay"
        assert address in log.read_text()
        urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/", timeout=10).close()
    finally:
        viewer.send_signal(signal.SIGTERM)
        assert viewer.wait(timeout=30) == 0, log.read_text()
