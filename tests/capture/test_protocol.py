"""The Python protocol code against the shared vectors and closed-form answers."""

import numpy as np
import pytest

from touchwild.capture import protocol as p


def test_crc_check_value(vectors):
    assert p.crc16(vectors["crc"]["check_ascii"].encode()) == vectors["crc"]["check"] == 0x29B1


def test_sizes_and_bandwidth_arithmetic():
    assert (p.PAYLOAD_LEN, p.FRAME_LEN) == (480, 496)
    assert p.max_frame_rate_hz(2_000_000) == pytest.approx(2_000_000 / 10 / 496)  # 403.2 Hz


def test_packing_closed_form():
    values = np.zeros(384, int)
    values[0], values[1], values[383] = 1023, 1, 1023
    packed = p.pack_values(values)
    assert packed[:3] == b"\xff\x07\x00" and packed[-2:] == b"\xc0\xff"


@pytest.mark.parametrize("index", range(6))
def test_frames_byte_for_byte(vectors, index):
    case = vectors["frames"][index]
    values = np.array(case["values"]).reshape(12, 32)
    raw = p.encode_frame(case["pad_id"], case["seq"], case["device_time_us"], values)
    assert raw.hex() == case["hex"]
    assert int.from_bytes(raw[-2:], "little") == case["crc"]
    assert np.array_equal(p.unpack_values(raw[p.HEADER_LEN : -2]), values)


def test_pack_rejects_out_of_range():
    with pytest.raises(ValueError, match="0..1023"):
        p.pack_values(np.full(384, 1024))
