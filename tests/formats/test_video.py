import cv2
import numpy as np
import pytest

from touchwild.formats.video import VideoFormatError, VideoStream, VideoWriter, last_frame_time, probe_video


def _write(path, n, fps=59.94):
    with VideoWriter(path, fps, (64, 48)) as writer:
        for k in range(n):
            writer.write(np.full((48, 64, 3), 4 * k, np.uint8))


def test_round_trip_timestamps_follow_the_frame_rate(tmp_path):
    path = tmp_path / "GX01.MP4"
    _write(path, 30)
    assert probe_video(path).frame_count == 30
    frames = list(VideoStream(path))
    assert [f.index for f in frames] == list(range(30))
    times = np.array([f.time_s for f in frames])
    np.testing.assert_allclose(times, np.arange(30) / 59.94, atol=1e-3)
    assert abs(int(frames[10].image.mean()) - 40) <= 3


def test_stop_bounds_reading(tmp_path):
    path = tmp_path / "a.mp4"
    _write(path, 20)
    stream = VideoStream(path, stop=5)
    assert len(list(stream)) == 5 and stream.error is None


def test_failed_write_leaves_no_file(tmp_path):
    path = tmp_path / "b.mp4"
    with pytest.raises(RuntimeError), VideoWriter(path, 30, (64, 48)) as writer:
        writer.write(np.zeros((48, 64, 3), np.uint8))
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_unreadable_file_names_itself(tmp_path):
    path = tmp_path / "bad.MP4"
    path.write_bytes(b"not a video at all")
    with pytest.raises(VideoFormatError, match="bad.MP4"):
        list(VideoStream(path))


def test_start_skips_frames_but_keeps_their_indices_and_times(tmp_path):
    path = tmp_path / "c.mp4"
    _write(path, 20)
    stream = VideoStream(path, start=12)
    frames = list(stream)
    assert [f.index for f in frames] == list(range(12, 20)) and stream.frames_read == 20
    assert frames[0].time_s == pytest.approx(12 / 59.94, abs=1e-3)
    assert abs(int(frames[0].image.mean()) - 48) <= 3


def _gradient_video(path, n=6, size_wh=(96, 64)):
    width, height = size_wh
    xx, yy = np.meshgrid(np.linspace(0, 255, width), np.linspace(0, 255, height))
    with VideoWriter(path, 59.94, size_wh) as writer:
        for k in range(n):
            writer.write(np.dstack([xx, yy, np.full_like(xx, 20 * k)]).astype(np.uint8))  # (H, W, 3) BGR


def test_pixel_layouts_hold_the_same_picture(tmp_path):
    path = tmp_path / "g.mp4"
    _gradient_video(path)
    bgr, luma, i420 = (next(iter(VideoStream(path, pixels=p))).image for p in ("bgr", "luma", "i420"))
    assert bgr.shape == (64, 96, 3) and luma.shape == (64, 96) and i420.shape == (96, 96)
    np.testing.assert_array_equal(i420[:64], luma)
    back = cv2.cvtColor(i420, cv2.COLOR_YUV2BGR_I420)  # (64, 96, 3)
    assert np.abs(back.astype(int) - bgr).mean() < 3
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(float)
    assert (
        np.corrcoef(gray.ravel(), luma.ravel().astype(float))[0, 1] > 0.99
    )  # video-range luma: same picture


def test_odd_sized_video_gives_even_planes(tmp_path):
    path = tmp_path / "odd.mp4"
    _gradient_video(path, size_wh=(95, 63))
    frame = next(iter(VideoStream(path, pixels="i420")))
    assert frame.image.shape == (62 * 3 // 2, 94)


def test_unknown_pixel_layout_is_refused(tmp_path):
    with pytest.raises(ValueError, match="pixels"):
        VideoStream(tmp_path / "x.mp4", pixels="rgba")


def test_last_frame_time_and_a_damaged_end(tmp_path, damage):
    path = tmp_path / "t.mp4"
    _write(path, 40)
    assert last_frame_time(path) == pytest.approx(39 / 59.94, abs=1e-3)
    damage.corrupt_video_tail(path, 0.5)
    with pytest.raises(VideoFormatError, match="t.mp4.*(damaged|truncated)"):
        last_frame_time(path)


@pytest.mark.parametrize(
    "make, what",
    [
        (lambda p: cv2.imwrite(str(p.with_suffix(".png")), np.zeros((8, 8, 3), np.uint8)), "a PNG image"),
        (lambda p: cv2.imwrite(str(p.with_suffix(".jpg")), np.zeros((8, 8, 3), np.uint8)), "a JPEG image"),
        (lambda p: p.with_suffix(".png").write_bytes(b""), "empty"),
        (lambda p: p.with_suffix(".png").write_text("some notes\n"), "text"),
    ],
)
def test_a_file_renamed_mp4_is_not_a_video_rather_than_truncated(tmp_path, make, what):
    path = tmp_path / "demo_00.MP4"
    make(path)
    path.with_suffix(".png" if what != "a JPEG image" else ".jpg").rename(path)
    with pytest.raises(VideoFormatError) as error:
        probe_video(path)
    assert (
        "not a video" in str(error.value) and what in str(error.value) and "demo_00.MP4" in str(error.value)
    )
    assert "truncated" not in str(error.value)
    from touchwild.pipeline.stages.qr_decode import QrDecodeParams, decode_demo

    record = decode_demo(path, 0.0, QrDecodeParams())
    assert record["status"] == "quarantined" and "not a video" in record["reason"]
    assert "truncated" not in record["reason"]
