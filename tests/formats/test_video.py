import numpy as np
import pytest

from touchwild.formats.video import VideoFormatError, VideoStream, VideoWriter, probe_video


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
    with pytest.raises(RuntimeError):
        with VideoWriter(path, 30, (64, 48)) as writer:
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
