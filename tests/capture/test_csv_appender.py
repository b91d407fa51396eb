"""The crash-safe appender, read back with the formats reader."""

import numpy as np
import pytest

from touchwild.capture.csv_appender import CsvAppendError, TactileCsvAppender
from touchwild.formats.tactile_csv import read_tactile_csv


def _rows(n, start=0):
    return [(1_000 + k, 10 * k, k, np.full((12, 32), k % 1024)) for k in range(start, start + n)]


def test_rows_round_trip(tmp_path):
    path = tmp_path / "tactile_left.csv"
    writer = TactileCsvAppender(path)
    writer.append(_rows(3))
    writer.close()
    log = read_tactile_csv(path)
    assert log.seq.tolist() == [0, 1, 2] and log.report.rows_removed == 0
    assert (log.values[2] == 2).all() and log.host_time_ns.tolist() == [1000, 1001, 1002]


def test_torn_tail_is_closed_before_appending(tmp_path):
    path = tmp_path / "tactile_left.csv"
    writer = TactileCsvAppender(path)
    writer.append(_rows(3))
    writer.close()
    data = path.read_bytes()
    path.write_bytes(data[:-700])  # a power cut in the middle of the last row
    assert read_tactile_csv(path).report.torn_last_line
    writer = TactileCsvAppender(path)
    assert writer.repaired_torn_tail
    writer.append(_rows(2, start=3))
    writer.close()
    log = read_tactile_csv(path)
    assert log.seq.tolist() == [0, 1, 3, 4]
    assert log.report.garbage_rows == 1 and not log.report.torn_last_line


def test_foreign_file_is_refused(tmp_path):
    path = tmp_path / "tactile_left.csv"
    path.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(CsvAppendError, match="different header"):
        TactileCsvAppender(path)
