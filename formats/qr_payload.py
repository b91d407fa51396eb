"""The QR clock's payload: the host clock when the code was drawn.

Ours is Unix epoch nanoseconds in decimal. The official recorder's ISO-8601 UTC string
(`%Y-%m-%dT%H:%M:%S.%fZ`) is read too.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

_EPOCH_NS = re.compile(
    r"[0-9]{15,19}"
)  # ASCII digits only: str.isdigit() also takes "²", which int() refuses


def encode_payload(host_time_ns: int) -> str:
    return str(int(host_time_ns))


def decode_payload(text: str) -> int | None:
    """Host time in Unix epoch ns, or None when the text is neither format."""
    text = text.strip()
    if _EPOCH_NS.fullmatch(text):
        value = int(text)
        return value if value < 2**63 else None  # host times are int64 everywhere downstream
    try:
        moment = datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=UTC)
    except ValueError:
        return None
    whole = int(moment.replace(microsecond=0).timestamp())
    return whole * 1_000_000_000 + moment.microsecond * 1000
