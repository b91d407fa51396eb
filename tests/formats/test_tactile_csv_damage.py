"""read_tactile_csv on damaged pad logs: every removed row is counted under its reason."""

import numpy as np
import pytest

from touchwild.formats.tactile_csv import TactileFormatError, read_tactile_csv, write_tactile_csv


@pytest.fixture
def pad_csv(make_sessions, damage, tmp_path):
    session = damage.copy(make_sessions(1, demos=1, duration_s=1.5)[0], tmp_path)
    return session / "tactile_left.csv"


def test_clean_log_keeps_everything(pad_csv):
    log = read_tactile_csv(pad_csv)
    assert log.report.rows_removed == 0 and len(log) == log.report.rows_in_file > 30


def test_torn_last_line(pad_csv, damage):
    clean = read_tactile_csv(pad_csv)
    damage.tear_last_line(pad_csv)
    log = read_tactile_csv(pad_csv)
    assert log.report.torn_last_line and len(log) == len(clean) - 1
    np.testing.assert_array_equal(log.host_time_ns, clean.host_time_ns[:-1])


def test_garbage_duplicates_and_disorder(pad_csv, damage):
    clean = read_tactile_csv(pad_csv)
    damage.duplicate_rows(pad_csv, [3, 10])
    damage.insert_garbage_rows(pad_csv, n=4, seed=1)
    log = read_tactile_csv(pad_csv)
    report = log.report
    assert (report.garbage_rows, report.duplicate_rows, report.out_of_order_rows) == (4, 2, 0)
    assert report.rows_kept + report.rows_removed == report.rows_in_file == len(clean) + 6
    np.testing.assert_array_equal(log.seq, clean.seq)


def test_swapped_rows_are_counted(pad_csv, damage):
    clean = read_tactile_csv(pad_csv)
    damage.swap_rows(pad_csv, [5, 20])
    log = read_tactile_csv(pad_csv)
    assert log.report.out_of_order_rows == 2 and len(log) == len(clean) - 2
    assert np.all(np.diff(log.host_time_ns) >= 0)


def test_missing_pad_file_names_the_file(make_sessions, damage, tmp_path):
    session = damage.copy(make_sessions(1, demos=1, duration_s=1.5)[0], tmp_path)
    damage.delete_pad_file(session, "right")
    with pytest.raises(TactileFormatError, match="tactile_right.csv"):
        read_tactile_csv(session / "tactile_right.csv")


def test_a_pad_restart_is_not_a_duplicate(tmp_path):
    values = np.zeros((4, 12, 32), np.uint16)
    # the pad restarts after row 1: its clock and seq count from the start again
    write_tactile_csv(tmp_path / "t.csv", [10, 20, 30, 30], [100, 143578, 100, 100], [0, 1, 0, 0], values)
    log = read_tactile_csv(tmp_path / "t.csv")
    assert log.report.duplicate_rows == 1  # only the exact repeat of row 2
    assert log.seq.tolist() == [0, 1, 0]


def test_near_integer_fields_are_garbage_and_blank_padded_crlf_rows_kept(pad_csv):
    lines = pad_csv.read_bytes().decode().split("\n")
    row = lines[1].split(",")
    lines.insert(2, ",".join(["--5", *row[1:]]))  # a doubled sign: not an integer
    lines.insert(
        3, ",".join([row[0], "\u0663", *row[2:]])
    )  # an Arabic-Indic digit: str.isdigit says yes, pyarrow no
    lines[4] = (
        ",".join(f" {field} " for field in lines[4].split(",")) + "\r"
    )  # blanks and CRLF: readable, kept
    lines.insert(6, "")  # an empty line: pyarrow would skip it unseen
    lines.insert(7, ",".join([row[0], "", *row[2:]]))  # an empty field: pyarrow would read a null
    pad_csv.write_bytes("\n".join(lines).encode())
    log = read_tactile_csv(pad_csv)
    assert log.report.garbage_rows == 4
    assert log.report.rows_kept == log.report.rows_in_file - 4


def test_blank_padded_crlf_log_reads_whole_in_one_pass(pad_csv):
    clean = read_tactile_csv(pad_csv)
    lines = pad_csv.read_bytes().decode().split("\n")
    pad_csv.write_bytes(
        "\r\n".join([lines[0], *(" " + line.replace(",", " ,") for line in lines[1:-1]), ""]).encode()
    )
    log = read_tactile_csv(pad_csv)
    assert log.report.rows_removed == 0 and len(log) == len(clean)
    np.testing.assert_array_equal(log.values, clean.values)


def _replace_field(path, row, column, value):
    """Set field `column` of data row `row` (0-based after the header) to the text `value`."""
    lines = path.read_text().split("\n")
    fields = lines[row + 1].split(",")
    fields[column] = value
    lines[row + 1] = ",".join(fields)
    path.write_text("\n".join(lines))


@pytest.mark.parametrize(
    "column, value",
    [(0, "9000000000000000000"), (0, "99999999999999999999"), (7, "99999999999999999999"), (0, "0")],
)
def test_one_wild_integer_is_one_garbage_row_and_the_rest_kept(pad_csv, column, value):
    clean = read_tactile_csv(pad_csv)
    _replace_field(pad_csv, 12, column, value)
    log = read_tactile_csv(pad_csv)
    assert log.report.garbage_rows == 1 and log.report.out_of_order_rows == 0
    assert log.report.rows_kept == len(clean) - 1 == log.report.rows_in_file - 1
    np.testing.assert_array_equal(log.seq, np.delete(clean.seq, 12))
    np.testing.assert_array_equal(log.values, np.delete(clean.values, 12, axis=0))


def test_a_host_clock_step_is_kept_not_taken_for_garbage(tmp_path):
    host = np.r_[np.arange(20) * 43_000_000, 600 * 10**9 + np.arange(20) * 43_000_000]  # 10 min unplug
    back = np.r_[np.arange(20) * 43_000_000, np.arange(20) * 43_000_000 - 30 * 10**9]  # clock set back 30 s
    values = np.zeros((40, 12, 32), np.uint16)
    for name, times in (("step.csv", host), ("back.csv", back)):
        write_tactile_csv(tmp_path / name, times, np.arange(40) * 43_000, np.arange(40), values)
    assert read_tactile_csv(tmp_path / "step.csv").report.rows_removed == 0
    report = read_tactile_csv(tmp_path / "back.csv").report
    assert report.garbage_rows == 0 and report.out_of_order_rows == 20  # as before: arrivals going back


def test_a_spreadsheet_export_with_bom_and_crlf_reads_as_the_original(pad_csv):
    clean = read_tactile_csv(pad_csv)
    text = pad_csv.read_text()
    pad_csv.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    log = read_tactile_csv(pad_csv)
    assert log.report.rows_removed == 0 and not log.report.torn_last_line
    np.testing.assert_array_equal(log.values, clean.values)
    np.testing.assert_array_equal(log.host_time_ns, clean.host_time_ns)


def test_a_utf16_export_and_a_foreign_header_are_named_in_the_reason(pad_csv):
    text = pad_csv.read_text()
    pad_csv.write_bytes(text.encode("utf-16"))
    with pytest.raises(TactileFormatError, match="UTF-16"):
        read_tactile_csv(pad_csv)
    pad_csv.write_text(text.replace(",", ";"))
    with pytest.raises(TactileFormatError, match="it begins 'host_time_ns;device_time_us;seq"):
        read_tactile_csv(pad_csv)
