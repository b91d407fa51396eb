"""Regenerate firmware/test_vectors.json (run from the repository root).

The file is the shared reference: the C++ host tests (firmware/host_tests) and the Python
tests (tests/capture) must both reproduce every frame byte for byte. Regenerate only on a
deliberate protocol change, and bump the protocol version then.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from touchwild.capture import protocol as p  # noqa: E402
from touchwild.formats.pads import PAD_SHAPE, PAD_TAXELS  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "test_vectors.json"


def _frame_case(name: str, pad_id: int, seq: int, t_us: int, values: np.ndarray) -> dict:
    raw = p.encode_frame(pad_id, seq, t_us, values)
    return {"name": name, "pad_id": pad_id, "seq": seq, "device_time_us": t_us,
            "values": values.reshape(-1).tolist(), "crc": int.from_bytes(raw[-2:], "little"),
            "hex": raw.hex()}


def main() -> None:
    rng = np.random.default_rng(20260613)
    ramp = (np.arange(PAD_TAXELS) * 8 % 1024).reshape(PAD_SHAPE)
    frames = [
        _frame_case("zeros", 0, 0, 0, np.zeros(PAD_SHAPE, int)),
        _frame_case("full_scale", 1, 1, 1_000_000, np.full(PAD_SHAPE, 1023)),
        _frame_case("ramp", 0, 42, 43_478, ramp),
        _frame_case("max_seq_and_time", 1, 0xFFFFFFFF, 0xFFFFFFFF, 1023 - ramp),
        _frame_case("random", 0, 123456, 2_147_483_648, rng.integers(0, 1024, PAD_SHAPE)),
        _frame_case("alternating_bits", 1, 7, 0x5A5AA5A5,
                    np.tile([0x155, 0x2AA], PAD_TAXELS // 2).reshape(PAD_SHAPE)),
    ]
    good = bytes.fromhex(frames[2]["hex"])
    bad_crc = bytearray(good)
    bad_crc[100] ^= 0x10
    bad_len = bytearray(good)
    bad_len[4:6] = (p.MAX_PAYLOAD_LEN + 1).to_bytes(2, "little")
    v2 = p.encode_frame(0, 42, 43_478, ramp, version=2)
    bad = [
        {"name": "flipped_payload_bit", "hex": bytes(bad_crc).hex(), "expect": "crc"},
        {"name": "version_2", "hex": v2.hex(), "expect": "version"},
        {"name": "length_over_max", "hex": bytes(bad_len).hex(), "expect": "length"},
    ]
    noise = bytes(rng.integers(0, 256, 37, dtype=np.uint8)) + b"\xa5"  # ends on half a sync
    assert p.SYNC not in noise
    f = [bytes.fromhex(c["hex"]) for c in frames]
    streams = [
        {"name": "back_to_back", "hex": (f[0] + f[1] + f[2]).hex(),
         "expect": {"seqs": [0, 1, 42], "crc_errors": 0, "version_errors": 0, "false_syncs": 0,
                    "skipped_bytes": 0, "pending_bytes": 0}},
        {"name": "noise_bad_crc_version_partial",
         "hex": (noise + f[0] + bytes(bad_crc) + f[1] + v2 + b"\xa5\x5a" + f[3] + f[4][:200]).hex(),
         "expect": {"seqs": [0, 1, 0xFFFFFFFF], "crc_errors": 1, "version_errors": 1, "false_syncs": 1,
                    "skipped_bytes": len(noise) + len(bad_crc) + 2, "pending_bytes": 200}},
    ]
    doc = {"protocol_version": p.VERSION, "frame_len": p.FRAME_LEN, "payload_len": p.PAYLOAD_LEN,
           "crc": {"name": "CRC-16/CCITT-FALSE", "check_ascii": "123456789", "check": 0x29B1},
           "frames": frames, "bad_frames": bad, "streams": streams}
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
