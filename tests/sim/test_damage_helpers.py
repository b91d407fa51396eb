"""The shared damage helpers break sessions the way they claim to."""

import cv2
import pytest
from pyzbar import pyzbar

from touchwild.formats.session import SessionFormatError, read_session_meta
from touchwild.formats.video import VideoFormatError, VideoStream, probe_video


@pytest.fixture
def session(make_sessions, damage, tmp_path):
    return damage.copy(make_sessions(1, demos=1, duration_s=3.0)[0], tmp_path)


def test_truncated_video_cannot_be_read_whole(session, damage):
    video = session / "demo_00.MP4"
    frames = probe_video(video).frame_count
    damage.truncate_video(video, 0.5)
    try:
        stream = VideoStream(video)
        read = sum(1 for _ in stream)
        assert read < frames and (stream.error or read == 0)
    except VideoFormatError as error:
        assert "demo_00.MP4" in str(error)


def test_corrupt_tail_stops_decoding_early(session, damage):
    video = session / "demo_00.MP4"
    frames = probe_video(video).frame_count
    damage.corrupt_video_tail(video, 0.3)
    assert probe_video(video).frame_count == frames  # the index still claims every frame
    stream = VideoStream(video)
    assert sum(1 for _ in stream) < frames and "truncated" in stream.error


def test_removed_yaml_field_is_reported(session, damage):
    damage.remove_yaml_field(session, "sensors")
    with pytest.raises(SessionFormatError, match="sensors"):
        read_session_meta(session)


def test_cut_lead_in_removes_the_codes(session, damage):
    video = session / "demo_00.MP4"
    before = probe_video(video).frame_count
    cut = damage.cut_lead_in(video, seconds=2.2)
    assert probe_video(video).frame_count == before - cut
    assert not any(pyzbar.decode(cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)) for f in VideoStream(video))
