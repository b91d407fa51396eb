"""The raw tactile CSV: one row per pad frame, `host_time_ns,device_time_us,seq,v000..v383`.

Reading is tolerant and counted: a torn last line (a power cut mid-write), garbage rows (not 387
integers, an integer beyond int64, a host time far from its neighbours' such as 9e18), values
out of ADC range, duplicated and out-of-order rows are removed and reported in a
:class:`TactileReadReport`, never silently dropped. A UTF-8 byte-order mark and CRLF line ends
(spreadsheet exports) are read. A file that cannot be read at all (missing, wrong header, UTF-16)
raises :class:`TactileFormatError` naming the file and the fix.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.pads import ADC_MAX, PAD_COLS, PAD_ROWS, PAD_TAXELS

VALUE_COLUMNS = [f"v{i:03d}" for i in range(PAD_TAXELS)]
TACTILE_HEADER = ["host_time_ns", "device_time_us", "seq", *VALUE_COLUMNS]
_INTEGER = r"[ \t]*-?[0-9]+[ \t]*"  # what pyarrow's int64 conversion reads (it trims blanks)
_COMPLETE_ROW = re.compile(rf"{_INTEGER}(?:,{_INTEGER}){{{len(TACTILE_HEADER) - 1}}}\r?")
UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")
_LONG_INTEGER = re.compile(r"[0-9]{19,}")  # may not fit int64 (host times have 19 digits)
HOST_TIME_OUTLIER_NS = 10 * 10**9  # a row this far from the median of its 10 neighbours is garbage
_NEIGHBOURS = 5  # on each side: a burst of up to 5 bad host times is found


class TactileFormatError(ValueError):
    """A tactile CSV that cannot be used at all."""


@dataclass
class TactileReadReport:
    """What reading removed, with counts; `rows_kept + sum of the rest` = data lines in the file."""

    path: str
    rows_in_file: int = 0
    rows_kept: int = 0
    torn_last_line: bool = False
    garbage_rows: int = 0
    out_of_range_rows: int = 0
    duplicate_rows: int = 0
    out_of_order_rows: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def rows_removed(self) -> int:
        return self.rows_in_file - self.rows_kept


@dataclass
class TactileLog:
    """One pad's frames in arrival order."""

    host_time_ns: np.ndarray  # (N,) int64
    device_time_us: np.ndarray  # (N,) int64
    seq: np.ndarray  # (N,) int64
    values: np.ndarray  # (N, 12, 32) uint16 ADC counts
    report: TactileReadReport

    def __len__(self) -> int:
        return len(self.host_time_ns)


def format_tactile_row(host_time_ns: int, device_time_us: int, seq: int, values: np.ndarray) -> str:
    """One CSV line (with newline) for one pad frame; `values` is (12, 32) integer counts."""
    flat = np.asarray(values).reshape(PAD_TAXELS)  # (384,)
    return f"{int(host_time_ns)},{int(device_time_us)},{int(seq)}," + ",".join(map(str, flat.tolist())) + "\n"


def write_tactile_csv(path: Path, host_time_ns, device_time_us, seq, values: np.ndarray) -> None:
    """Write a whole pad log atomically; `values` is (N, 12, 32)."""
    lines = [",".join(TACTILE_HEADER) + "\n"]
    lines += [format_tactile_row(h, d, s, v) for h, d, s, v in zip(host_time_ns, device_time_us, seq, values)]
    atomic_write_text(Path(path), "".join(lines))


def read_tactile_csv(path: Path) -> TactileLog:
    """Read a pad log, removing and counting bad rows (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise TactileFormatError(
            f"{path}: tactile CSV missing; record both pads (tactile_left.csv, tactile_right.csv)"
        )
    data = path.read_bytes()
    if data.startswith(UTF16_BOMS):
        raise TactileFormatError(
            f"{path}: UTF-16 text (it opens with a UTF-16 byte-order mark); save it as UTF-8 CSV"
        )
    text = data.decode("utf-8-sig", errors="replace")  # a spreadsheet's UTF-8 byte-order mark is dropped
    report = TactileReadReport(path=str(path))
    header, _, body = text.partition("\n")
    if [name.strip() for name in header.split(",")] != TACTILE_HEADER:
        raise TactileFormatError(
            f"{path}: header is not `host_time_ns,device_time_us,seq,v000..v383` (it begins "
            f"{header[:40]!r}); re-export the pad log with `touchwild capture record` or fix the first line"
        )
    body = body.replace("\r\n", "\n")  # CRLF line ends, as spreadsheets write them
    lines = body.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    elif lines:
        report.torn_last_line = True  # the file does not end with a newline: last write was cut
        report.notes.append("last line has no newline (interrupted write); dropped")
    report.rows_in_file = len(lines)
    complete = lines[: len(lines) - report.torn_last_line]
    table = _parse_clean(complete)
    if table is None:  # some row is not 387 int64 integers: find and count them, parse the rest
        good = [line for line in complete if _looks_complete(line) and _fits_int64(line)]
        report.garbage_rows = len(complete) - len(good)
        table = _parse(good, path)
    host, dev, seq, vals = _columns(table)
    spikes = _host_time_outliers(host)
    if spikes.any():
        report.garbage_rows += int(spikes.sum())
        report.notes.append(
            f"{int(spikes.sum())} rows with host_time_ns more than {HOST_TIME_OUTLIER_NS / 1e9:.0f} s from "
            f"their neighbours' (e.g. {int(host[spikes][0])}); dropped as garbage"
        )
        host, dev, seq, vals = host[~spikes], dev[~spikes], seq[~spikes], vals[~spikes]
    keep = (vals >= 0).all(axis=1) & (vals <= ADC_MAX).all(axis=1)
    report.out_of_range_rows = int((~keep).sum())
    host, dev, seq, vals = host[keep], dev[keep], seq[keep], vals[keep]
    host, dev, seq, vals = _drop_duplicates_and_disorder(host, dev, seq, vals, report)
    report.rows_kept = len(host)
    return TactileLog(host, dev, seq, vals.astype(np.uint16).reshape(-1, PAD_ROWS, PAD_COLS), report)


def _looks_complete(line: str) -> bool:
    """Every field of the header there, each an integer (a compiled regex: logs have ~10^5 rows)."""
    return _COMPLETE_ROW.fullmatch(line) is not None


def _fits_int64(line: str) -> bool:
    """Every field within int64 (checked in Python only for lines with a 19+ digit field)."""
    if _LONG_INTEGER.search(line) is None:
        return True
    return all(-(2**63) <= int(field) < 2**63 for field in line.split(","))


def _host_time_outliers(host: np.ndarray) -> np.ndarray:
    """(N,) bool: rows whose host time is far from the median of the rows around them.

    On a log whose arrival times only go forward the median of a window is its middle row, so
    nothing is flagged; a step (a long unplug, the host clock set back) moves the median with it;
    only a burst of at most `_NEIGHBOURS` rows far off both sides is flagged.
    """
    flagged = np.zeros(len(host), bool)
    half = min(_NEIGHBOURS, (len(host) - 1) // 2)
    if half < 1 or np.all(np.diff(host) >= 0):
        return flagged
    padded = np.pad(host, half, mode="reflect")  # (N + 2 * half,)
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)  # (N, 2 * half + 1)
    median = np.median(windows, axis=1)  # float64: exact enough for a 10 s threshold
    return np.abs(host.astype(np.float64) - median) > HOST_TIME_OUTLIER_NS


def _parse_clean(lines: list[str]) -> pa.Table | None:
    """All rows in one pyarrow pass (the usual, undamaged log), or None if any row is unreadable."""
    try:
        table = _read(lines)
    except pa.ArrowInvalid:
        return None
    return table if table.num_rows == len(lines) else None  # pyarrow skips blank lines: count them as garbage


def _parse(lines: list[str], path: Path) -> pa.Table:
    try:
        return _read(lines)
    except pa.ArrowInvalid as error:  # pre-filtered: nothing should get here
        raise TactileFormatError(f"{path}: unreadable rows ({error}); check the recorder output") from error


def _read(lines: list[str]) -> pa.Table:
    if not lines:
        return pa.table({name: pa.array([], pa.int64()) for name in TACTILE_HEADER})
    data = ("\n".join(lines) + "\n").encode()
    convert = pacsv.ConvertOptions(
        column_types={name: pa.int64() for name in TACTILE_HEADER}, null_values=[]
    )  # an empty field is unreadable
    read = pacsv.ReadOptions(column_names=TACTILE_HEADER)
    return pacsv.read_csv(io.BytesIO(data), read_options=read, convert_options=convert)


def _columns(table: pa.Table):
    host = table.column("host_time_ns").to_numpy()  # (N,)
    dev = table.column("device_time_us").to_numpy()
    seq = table.column("seq").to_numpy()
    if not len(table):
        return host, dev, seq, np.zeros((0, PAD_TAXELS), np.int64)
    vals = np.stack([table.column(c).to_numpy() for c in VALUE_COLUMNS], axis=1)  # (N, 384)
    return host, dev, seq, vals


def _drop_duplicates_and_disorder(host, dev, seq, vals, report: TactileReadReport):
    """Remove repeated rows (same arrival, device time and seq) and rows whose arrival goes backwards.

    Device time and seq alone are not a key: a pad that restarts counts from zero again.
    """
    _, first = np.unique(np.stack([host, dev, seq], axis=1), axis=0, return_index=True)  # (N, 3) keys
    unique = np.zeros(len(host), bool)
    unique[first] = True
    report.duplicate_rows = int((~unique).sum())
    host, dev, seq, vals = host[unique], dev[unique], seq[unique], vals[unique]
    in_order = np.ones(len(host), bool)
    if len(host):
        in_order[1:] = host[1:] >= np.maximum.accumulate(host)[:-1]
    report.out_of_order_rows = int((~in_order).sum())
    return host[in_order], dev[in_order], seq[in_order], vals[in_order]
