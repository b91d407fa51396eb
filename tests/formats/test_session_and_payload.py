import pyarrow as pa
import pytest

from touchwild.formats.qr_payload import decode_payload, encode_payload
from touchwild.formats.schema import SAMPLES_SCHEMA, SchemaError, check_schema
from touchwild.formats.session import (
    Sensors,
    SessionFormatError,
    SessionMeta,
    find_sessions,
    read_session_meta,
    write_session_meta,
)


def _meta(**over):
    fields = dict(
        session_id="s1",
        task="grasp",
        environment="kitchen",
        gripper="g1",
        sensors=Sensors(left="L", right="R"),
    )
    return SessionMeta(**(fields | over))


def test_session_meta_round_trip_and_demo_task_override(tmp_path):
    write_session_meta(_meta(demo_tasks={"GX01": "wipe"}, qr_display_latency_ms=12.5), tmp_path)
    meta = read_session_meta(tmp_path)
    assert meta.qr_display_latency_ms == 12.5
    assert meta.task_of("GX01") == "wipe" and meta.task_of("GX02") == "grasp"


def test_missing_field_names_file_and_field(tmp_path):
    (tmp_path / "session.yaml").write_text("session_id: s1\ntask: grasp\n")
    with pytest.raises(SessionFormatError) as error:
        read_session_meta(tmp_path)
    assert "session.yaml" in str(error.value) and "environment" in str(error.value)


def test_find_sessions_skips_ground_truth(tmp_path):
    for name in ("a", "b/c"):
        write_session_meta(_meta(session_id=name.split("/")[-1]), tmp_path / name)
    (tmp_path / "a" / "ground_truth").mkdir()
    (tmp_path / "a" / "ground_truth" / "session.yaml").write_text("x: 1")
    assert [p.relative_to(tmp_path).as_posix() for p in find_sessions(tmp_path)] == ["a", "b/c"]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("1765651200123456789", 1765651200123456789),
        ("2025-12-13T18:40:00.123456Z", 1765651200123456000),
        ("hello", None),
        ("12", None),
        ("17656512001234567\u00b2\u00b3", None),  # superscript digits pass str.isdigit(), not int()
        ("\u0661\u0667\u0666\u0665\u0666\u0665\u0661\u0662\u0660\u0660\u0661\u0662\u0663\u0664\u0665", None),
        ("99999999999999999999", None),  # beyond int64
    ],
)
def test_payload_formats(text, expected):
    assert decode_payload(text) == expected


def test_payload_round_trip():
    assert decode_payload(encode_payload(1_765_651_200_000_000_001)) == 1_765_651_200_000_000_001


def test_check_schema_names_missing_and_mistyped_columns():
    table = pa.table({"session_id": pa.array([1], pa.int64())})
    with pytest.raises(SchemaError) as error:
        check_schema(table, SAMPLES_SCHEMA, "samples.parquet")
    message = str(error.value)
    assert (
        "samples.parquet" in message
        and "'session_id' is int64" in message
        and "missing column 'tactile'" in message
    )


def test_find_sessions_skips_folders_being_written(tmp_path):
    write_session_meta(_meta(session_id="done"), tmp_path / "done")
    write_session_meta(_meta(session_id="tmp"), tmp_path / ".done.abc.tmp")
    assert find_sessions(tmp_path) == [tmp_path / "done"]
