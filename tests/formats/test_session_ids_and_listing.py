"""Ids that name files, the listing of a session folder and of a raw root: nothing escapes, nothing
is lost silently, one bad folder never stops the others."""

from __future__ import annotations

import math

import pytest
import yaml

from touchwild.formats.quarantine import QuarantineEntry, listing_entries, read_quarantine, write_quarantine
from touchwild.formats.session import (
    ID_PATTERN,
    SESSION_FILE,
    SessionFormatError,
    check_id,
    demo_videos,
    list_session,
    read_session_meta,
    scan_raw_root,
)

GOOD = {
    "session_id": "s1",
    "task": "grasp",
    "environment": "kitchen",
    "gripper": "g1",
    "sensors": {"left": "L", "right": "R"},
}


def _session(folder, **over):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SESSION_FILE).write_text(yaml.safe_dump(GOOD | over))
    return folder


@pytest.mark.parametrize(
    "value", ["../../x", "a/b", "..", ".hidden", "", " pad", "pad 1", "pad\n", "-x", "é"]
)
def test_an_id_that_could_leave_its_folder_is_rejected_naming_the_pattern(value):
    with pytest.raises(SessionFormatError) as error:
        check_id(value, "sensor id")
    assert "sensor id" in str(error.value) and ID_PATTERN in str(error.value)


@pytest.mark.parametrize("value", ["pad-L0", "GX010001", "a.b_c-d", "0"])
def test_ordinary_ids_pass(value):
    assert check_id(value, "id") == value


@pytest.mark.parametrize(
    "over, key",
    [
        ({"sensors": {"left": "../../../../tmp/x", "right": "R"}}, "sensors.left"),
        ({"sensors": {"left": "L", "right": "a/b"}}, "sensors.right"),
        ({"session_id": "../s"}, "session_id"),
        ({"gripper": "g/1"}, "gripper"),
    ],
)
def test_session_yaml_with_a_path_in_an_id_names_the_file_and_the_key(tmp_path, over, key):
    _session(tmp_path, **over)
    with pytest.raises(SessionFormatError) as error:
        read_session_meta(tmp_path)
    message = str(error.value)
    assert str(tmp_path / SESSION_FILE) in message and key in message and "not a valid id" in message


@pytest.mark.parametrize("value", [5000, -1, math.inf, math.nan])
def test_display_latency_out_of_range_names_the_key(tmp_path, value):
    _session(tmp_path, qr_display_latency_ms=value)
    with pytest.raises(SessionFormatError) as error:
        read_session_meta(tmp_path)
    assert "qr_display_latency_ms" in str(error.value)


def test_display_latency_within_bounds_is_kept(tmp_path):
    _session(tmp_path, qr_display_latency_ms=1000)
    assert read_session_meta(tmp_path).qr_display_latency_ms == 1000


def test_camera_extensions_of_any_case_are_demos(tmp_path):
    for name in ("GX010001.MP4", "clip.MOV", "b.mov", "c.m4v", "d.Mp4"):
        (tmp_path / name).write_bytes(b"")
    assert [v.name for v in demo_videos(tmp_path)] == ["GX010001.MP4", "b.mov", "c.m4v", "clip.MOV", "d.Mp4"]
    assert list_session(tmp_path).rejected == []


def test_two_videos_of_one_demo_id_are_both_quarantined_naming_both(tmp_path):
    for name in ("demo_01.MP4", "demo_01.mp4", "Demo_02.mp4", "demo_02.MOV", "demo_03.MP4"):
        (tmp_path / name).write_bytes(b"")
    listing = list_session(tmp_path)
    assert [v.name for v in listing.videos] == ["demo_03.MP4"]
    rejected = {r.path.name: r for r in listing.rejected}
    assert set(rejected) == {"demo_01.MP4", "demo_01.mp4", "Demo_02.mp4", "demo_02.MOV"}
    for name, other in (("demo_01.MP4", "demo_01.mp4"), ("demo_02.MOV", "Demo_02.mp4")):
        assert (
            rejected[name].kind == "demo" and other in rejected[name].reason and name in rejected[name].reason
        )
    assert listing.demo_ids == ["Demo_02", "demo_01", "demo_02", "demo_03"]


def test_files_that_are_no_demo_are_reported_as_skipped(tmp_path):
    _session(tmp_path)
    for name in ("tactile_left.csv", "tactile_right.csv", "trajectory.csv", "capture_log.jsonl", "d.MP4"):
        (tmp_path / name).write_bytes(b"")
    for name in ("GX010001.THM", "notes.txt", "bad name.MP4", ".d.MP4.123.abcdefgh.tmp"):
        (tmp_path / name).write_bytes(b"")
    listing = list_session(tmp_path)
    assert [v.name for v in listing.videos] == ["d.MP4"]
    kinds = {r.path.name: r.kind for r in listing.rejected}
    assert kinds == {"GX010001.THM": "skipped", "notes.txt": "skipped", "bad name.MP4": "demo"}
    entries = listing_entries(tmp_path, "qr_decode")
    write_quarantine(tmp_path, entries)
    assert read_quarantine(tmp_path) == sorted(entries, key=lambda e: (e.demo_id, e.stage))


def test_quarantine_json_without_kind_still_reads():
    assert QuarantineEntry("", "align", "p", "r").kind == "session"
    assert QuarantineEntry("d", "align", "p", "r").kind == "demo"


def test_two_session_folders_of_one_name_are_both_rejected_and_the_rest_kept(tmp_path):
    first, second = _session(tmp_path / "lab" / "s1"), _session(tmp_path / "field" / "s1")
    other = _session(tmp_path / "s2", session_id="s2")
    (tmp_path / "loose").mkdir()
    (tmp_path / "loose" / "demo_00.MP4").write_bytes(b"")  # a recording without session.yaml
    (tmp_path / "calibration").mkdir()
    (tmp_path / "calibration" / "pad-L0.json").write_text("{}")  # shared files: not a session
    root = scan_raw_root(tmp_path)
    assert root.sessions == {"s2": other}
    by_path = {r.path: r for r in root.rejected}
    assert set(by_path) == {first, second, tmp_path / "loose"}
    for folder in (first, second):
        assert by_path[folder].kind == "session" and str(first) in by_path[folder].reason
        assert str(second) in by_path[folder].reason
    assert (
        by_path[tmp_path / "loose"].kind == "skipped" and SESSION_FILE in by_path[tmp_path / "loose"].reason
    )


def test_a_session_folder_whose_name_is_no_id_is_rejected(tmp_path):
    bad = _session(tmp_path / "my session")
    root = scan_raw_root(tmp_path)
    assert root.sessions == {} and [r.path for r in root.rejected] == [bad]
    assert "not a valid id" in root.rejected[0].reason


@pytest.mark.parametrize(
    "over, key, problem",
    [
        ({"task": ""}, "task", "is empty"),
        ({"task": "  "}, "task", "is empty"),
        ({"environment": ""}, "environment", "is empty"),
        ({"demo_tasks": {"demo_00": ""}}, "demo_tasks.demo_00", "is empty"),
        ({"sensors": {"left": "pad-7", "right": "pad-7"}}, "sensors", "both 'pad-7'"),
        ({"sensors": {"left": "pad-7", "right": "PAD-7"}}, "sensors", "both 'pad-7'"),  # one file on macOS
    ],
)
def test_an_empty_label_or_one_id_for_both_pads_is_refused_naming_the_key(tmp_path, over, key, problem):
    _session(tmp_path, **over)
    with pytest.raises(SessionFormatError) as error:
        read_session_meta(tmp_path)
    assert f"{key}: " in str(error.value) and problem in str(error.value)


def test_a_key_given_twice_is_refused_naming_it_and_both_lines(tmp_path):
    text = yaml.safe_dump(GOOD, sort_keys=False)
    (tmp_path / SESSION_FILE).write_text(text + "task: pour\n")
    with pytest.raises(SessionFormatError, match=r"key 'task' is given twice \(lines 2 and 8\)"):
        read_session_meta(tmp_path)
    (tmp_path / SESSION_FILE).write_text(text.replace("left: L", "left: L\n  left: X"))
    with pytest.raises(SessionFormatError, match="key 'left' is given twice"):
        read_session_meta(tmp_path)


def test_folders_declaring_one_session_id_are_both_rejected_naming_both(tmp_path):
    original, copy = _session(tmp_path / "s1"), _session(tmp_path / "backup" / "s1_copy")
    other = _session(tmp_path / "s2", session_id="s2")
    root = scan_raw_root(tmp_path)
    assert root.sessions == {"s2": other}
    for folder in (original, copy):
        (rejection,) = [r for r in root.rejected if r.path == folder]
        assert rejection.kind == "session" and "session_id 's1'" in rejection.reason
        assert str(original) in rejection.reason and str(copy) in rejection.reason


def test_a_session_behind_a_symbolic_link_is_read_and_links_not_followed_are_reported(tmp_path):
    raw, elsewhere = tmp_path / "raw", tmp_path / "elsewhere"
    inside = _session(raw / "s1")
    linked = _session(elsewhere / "s2", session_id="s2")
    (raw / "field").mkdir()
    (raw / "field" / "s2").symlink_to(linked)  # a session kept on another disk
    (raw / "mirror").symlink_to(elsewhere)  # a second way to the same folder: read once, first by name
    (linked / "up").symlink_to(elsewhere)  # a loop, inside the linked tree
    (raw / "same").symlink_to(inside)  # a folder under the root: read as itself
    (raw / "gone").symlink_to(tmp_path / "unplugged")
    root = scan_raw_root(raw)
    assert root.sessions == {"s1": inside, "s2": raw / "field" / "s2"}
    skipped = {r.path.relative_to(raw).as_posix(): r.reason for r in root.rejected if r.kind == "skipped"}
    assert set(skipped) == {"mirror/s2", "field/s2/up", "same", "gone"}, skipped
    assert "a loop" in skipped["field/s2/up"] and "does not exist" in skipped["gone"]
    assert "read as itself" in skipped["same"] and str(raw / "field" / "s2") in skipped["mirror/s2"]
    assert [r for r in root.rejected if r.kind != "skipped"] == []
