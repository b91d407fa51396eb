"""QR lead-in scan on synthetic videos: both payload formats, odd sizes, stop rule, damaged files."""

from datetime import UTC, datetime

import cv2
import numpy as np
import pytest

from touchwild.formats.video import VideoFormatError, VideoWriter
from touchwild.pipeline.sync.qr_scan import QrScanParams, check_tail, scan_lead_in

T0 = 1_767_225_600 * 10**9 + 123_456_000


def _qr(text: str, size_px: int) -> np.ndarray:
    modules = cv2.QRCodeEncoder.create().encode(text)  # (M, M) uint8, 1 px per module, quiet zone included
    return cv2.resize(modules, (size_px, size_px), interpolation=cv2.INTER_NEAREST)


def _video(path, texts_per_frame, wh=(640, 480), fps=59.94):
    """One frame per entry: the QR of that text (None: an empty scene) centred on a grey frame."""
    width, height = wh
    with VideoWriter(path, fps, wh) as writer:
        for k, text in enumerate(texts_per_frame):
            frame = np.full((height, width, 3), 90 + (k % 5), np.uint8)
            if text is not None:
                code = _qr(text, int(height * 0.7))
                y, x = (height - code.shape[0]) // 2, (width - code.shape[1]) // 2
                frame[y : y + code.shape[0], x : x + code.shape[1]] = code[..., None]
            writer.write(frame)
    return path


def _iso(ns: int) -> str:
    return (
        datetime.fromtimestamp(ns // 10**9, UTC).strftime("%Y-%m-%dT%H:%M:%S.") + f"{ns % 10**9 // 1000:06d}Z"
    )


@pytest.mark.parametrize("wh", [(640, 480), (1366, 766), (962, 540)])
def test_codes_first_and_last_frames_and_stop_once_codes_stop(tmp_path, wh):
    codes = [T0 + i * 33_333_333 for i in range(8)]
    texts = [str(codes[k // 2]) for k in range(16)] + [None] * 60
    scan = scan_lead_in(
        _video(tmp_path / "GX010001.MP4", texts, wh), QrScanParams(stop_after_missing_frames=20)
    )
    assert [s.encoded_ns for s in scan.sightings] == codes
    assert [(s.first_frame, s.last_frame) for s in scan.sightings] == [(2 * i, 2 * i + 1) for i in range(8)]
    assert scan.sightings[3].first_time_s == pytest.approx(6 / 59.94, abs=1e-3)
    assert scan.lead_in_end_frame == 16 and scan.frames_scanned == 36  # stopped, not read to the end
    assert scan.error is None and scan.frame_count == 76 and len(scan.frames) == 16


def test_official_iso_payload_is_read(tmp_path):
    codes = [T0 + i * 33_333_000 for i in range(4)]
    scan = scan_lead_in(_video(tmp_path / "iso.mp4", [_iso(c) for c in codes] + [None] * 5))
    assert [s.encoded_ns for s in scan.sightings] == codes


def test_no_clock_code_and_foreign_codes_are_counted(tmp_path):
    texts = ["https://example.com/not-a-clock"] * 3 + [None] * 20
    scan = scan_lead_in(_video(tmp_path / "none.mp4", texts), QrScanParams(max_lead_in_s=0.2))
    assert scan.sightings == [] and scan.foreign_codes == 3
    assert scan.frames_scanned == 12  # max_lead_in_s * fps, rounded up


def test_damaged_videos(tmp_path, damage):
    path = _video(tmp_path / "a.mp4", [str(T0)] * 4 + [None] * 40)
    assert check_tail(path, 44) == (pytest.approx(43 / 59.94, abs=1e-3), None)
    corrupt = tmp_path / "b.mp4"
    corrupt.write_bytes(path.read_bytes())
    damage.corrupt_video_tail(corrupt, 0.6)
    assert check_tail(corrupt, 44)[1] is not None
    cut = tmp_path / "c.mp4"
    cut.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(VideoFormatError, match="c.mp4"):
        scan_lead_in(cut)


def test_h264_camera_file_is_read(tmp_path):
    """OpenCV here cannot write H.264, so read one shipped with an installed package (GoPro files are
    H.264/HEVC)."""
    from pathlib import Path

    import dagster_webserver

    from touchwild.pipeline.stages.qr_decode import QrDecodeParams, decode_demo

    video = Path(dagster_webserver.__file__).parent / "webapp" / "build" / "Dagster_world.mp4"
    if not video.is_file():
        pytest.skip(f"{video}: no H.264 sample in this dagster-webserver version")
    params = QrDecodeParams(scan=QrScanParams(max_lead_in_s=1.0))
    scan = scan_lead_in(video, params.scan)
    assert scan.error is None and scan.frames_scanned == int(np.ceil(scan.fps)) and scan.frame_count > 100
    last_s, error = check_tail(video, scan.frame_count)
    assert error is None and last_s == pytest.approx((scan.frame_count - 1) / scan.fps, abs=2e-3)
    record = decode_demo(video, 0.0, params)
    assert record["status"] == "quarantined" and "no QR clock code" in record["reason"]


def test_code_that_jumps_out_of_the_search_window_is_found_again(tmp_path):
    """The window around the last code misses a code that moved far; the whole frame finds it one frame
    later."""
    codes = [T0 + i * 33_333_333 for i in range(6)]
    with VideoWriter(tmp_path / "jump.mp4", 59.94, (640, 480)) as writer:
        for k in range(12 + 40):
            frame = np.full((480, 640, 3), 90, np.uint8)
            if k < 12:
                code = _qr(str(codes[k // 2]), 160)
                x = 20 if k < 6 else 460  # jumps across the frame between frames 5 and 6
                frame[160:320, x : x + 160] = code[..., None]
            writer.write(frame)
    scan = scan_lead_in(tmp_path / "jump.mp4", QrScanParams(stop_after_missing_frames=20))
    spans = [(s.first_frame, s.last_frame) for s in scan.sightings]
    assert [s.encoded_ns for s in scan.sightings] == codes
    assert (
        spans[:3] == [(0, 1), (2, 3), (4, 5)]
        and spans[3] in ((6, 7), (7, 7))
        and spans[4:] == [(8, 9), (10, 11)]
    )
