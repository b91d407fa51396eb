"""Stream decoding: the shared stream vectors, chunking, host stamps, bad frames."""

import numpy as np
import pytest

from touchwild.capture import protocol as p
from touchwild.capture.decoder import FrameDecoder

EXPECT_KEYS = ("crc_errors", "version_errors", "false_syncs", "skipped_bytes")


@pytest.mark.parametrize("chunk", [1, 7, 496, 100_000])
@pytest.mark.parametrize("index", [0, 1])
def test_stream_vectors_any_chunking(vectors, index, chunk):
    case = vectors["streams"][index]
    raw = bytes.fromhex(case["hex"])
    decoder = FrameDecoder()
    got = []
    for start in range(0, len(raw), chunk):
        got += decoder.feed(raw[start : start + chunk], start)
    want = case["expect"]
    assert [r.frame.seq for r in got] == want["seqs"]
    assert {k: getattr(decoder.stats, k) for k in EXPECT_KEYS} == {k: want[k] for k in EXPECT_KEYS}
    assert decoder.pending_bytes == want["pending_bytes"]
    by_seq = {c["seq"]: c for c in vectors["frames"]}
    for r in got:
        assert np.array_equal(r.frame.values.reshape(-1), by_seq[r.frame.seq]["values"])
        assert r.frame.device_time_us == by_seq[r.frame.seq]["device_time_us"]


@pytest.mark.parametrize("index,kind", [(0, "crc_errors"), (1, "version_errors"), (2, "false_syncs")])
def test_bad_frame_vectors_are_counted(vectors, index, kind):
    case = vectors["bad_frames"][index]
    good = bytes.fromhex(vectors["frames"][0]["hex"])
    decoder = FrameDecoder()
    got = decoder.feed(bytes.fromhex(case["hex"]) + good, 0)
    assert [r.frame.seq for r in got] == [vectors["frames"][0]["seq"]]  # the next good frame survives
    assert getattr(decoder.stats, kind) == 1


def test_frame_is_stamped_when_its_last_byte_arrived():
    a = p.encode_frame(0, 1, 10, np.zeros((12, 32), int))
    b = p.encode_frame(0, 2, 20, np.ones((12, 32), int))
    stray = p.SYNC + b"\x07\x00" + (700).to_bytes(2, "little")  # holds frame a back until 716 bytes are in
    decoder = FrameDecoder()
    first = decoder.feed(stray + a, 100)
    assert first == []
    got = decoder.feed(b[:300], 200) + decoder.feed(b[300:], 300)
    assert [(r.frame.seq, r.host_time_ns) for r in got] == [(1, 100), (2, 300)]
    assert decoder.stats.false_syncs == 1


def test_flush_drops_partial_frame():
    raw = p.encode_frame(0, 1, 10, np.zeros((12, 32), int))
    decoder = FrameDecoder()
    assert decoder.feed(raw[:200], 1) == []
    assert decoder.flush() == 200
    assert [r.frame.seq for r in decoder.feed(raw, 2)] == [1]
