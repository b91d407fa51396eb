"""The pad wire protocol (firmware/PROTOCOL.md): frame layout, 10-bit packing, CRC.

Mirrors ``firmware/touchwild_pad/twproto.h`` byte for byte; both are checked against
``firmware/test_vectors.json``.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

import numpy as np

from touchwild.formats.pads import ADC_MAX, PAD_SHAPE, PAD_TAXELS

SYNC = b"\xa5\x5a"
VERSION = 1
PAYLOAD_LEN = PAD_TAXELS * 10 // 8  # 480 bytes: 384 10-bit values, row-major
MAX_PAYLOAD_LEN = 1024  # a larger length field marks a false sync
HEADER = struct.Struct("<2sBBHII")  # sync, version, pad_id, payload_len, seq, device_time_us
HEADER_LEN = HEADER.size  # 14
CRC_LEN = 2
FRAME_LEN = HEADER_LEN + PAYLOAD_LEN + CRC_LEN  # 496
WIRE_BITS_PER_BYTE = 10  # UART 8N1: start + 8 data + stop


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout).

    ``binascii.crc_hqx`` is the same non-reflected 0x1021 CRC with a caller-given init.
    """
    return binascii.crc_hqx(data, crc)


def pack_values(values: np.ndarray) -> bytes:
    """Pack 384 ints in 0..1023 (any shape, row-major) into 480 bytes, LSB-first bit stream."""
    v = np.asarray(values, dtype=np.int64).reshape(-1)
    if v.size != PAD_TAXELS or v.min() < 0 or v.max() > ADC_MAX:
        raise ValueError(f"pad values must be {PAD_TAXELS} ints in 0..{ADC_MAX}, got size {v.size}")
    g = v.reshape(-1, 4)  # (96, 4): four 10-bit values fill five bytes
    out = np.empty((g.shape[0], 5), dtype=np.int64)
    out[:, 0] = g[:, 0] & 0xFF
    out[:, 1] = (g[:, 0] >> 8) | ((g[:, 1] & 0x3F) << 2)
    out[:, 2] = (g[:, 1] >> 6) | ((g[:, 2] & 0x0F) << 4)
    out[:, 3] = (g[:, 2] >> 4) | ((g[:, 3] & 0x03) << 6)
    out[:, 4] = g[:, 3] >> 2
    return out.astype(np.uint8).tobytes()


def unpack_values(payload: bytes | memoryview) -> np.ndarray:
    """Inverse of pack_values: 480 bytes to a (12, 32) uint16 array."""
    b = np.frombuffer(payload, dtype=np.uint8, count=PAYLOAD_LEN).astype(np.uint16).reshape(-1, 5)
    v = np.empty((b.shape[0], 4), dtype=np.uint16)  # (96, 4)
    v[:, 0] = b[:, 0] | ((b[:, 1] & 0x03) << 8)
    v[:, 1] = (b[:, 1] >> 2) | ((b[:, 2] & 0x0F) << 6)
    v[:, 2] = (b[:, 2] >> 4) | ((b[:, 3] & 0x3F) << 4)
    v[:, 3] = (b[:, 3] >> 6) | (b[:, 4] << 2)
    return v.reshape(PAD_SHAPE)


@dataclass(frozen=True)
class Frame:
    """One decoded pad frame; ``values`` is (12, 32) uint16 raw ADC counts."""

    pad_id: int
    seq: int
    device_time_us: int  # the pad's 32-bit microsecond clock, as sent
    values: np.ndarray


def encode_frame(
    pad_id: int, seq: int, device_time_us: int, values: np.ndarray, version: int = VERSION
) -> bytes:
    """Encode one frame as the firmware does (``version`` other than 1 only for tests)."""
    payload = pack_values(values)
    head = HEADER.pack(SYNC, version, pad_id, len(payload), seq & 0xFFFFFFFF, device_time_us & 0xFFFFFFFF)
    crc = crc16(head[2:] + payload)
    return head + payload + struct.pack("<H", crc)


def max_frame_rate_hz(baud: int, frame_len: int = FRAME_LEN) -> float:
    """Highest frame rate a UART link at ``baud`` (8N1) carries for one pad."""
    return baud / (WIRE_BITS_PER_BYTE * frame_len)
