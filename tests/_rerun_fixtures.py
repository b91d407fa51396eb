"""Reading a Rerun recording back with Rerun's own reader, and `touchwild view` run in-process."""

from __future__ import annotations

from click.testing import CliRunner

from touchwild.pipeline.cli import main


def read_rrd(path) -> dict[str, list]:
    """{entity path: [record batch, ...]} of the file's one recording, through Rerun's RrdReader."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1  # the data, and its layout
    reader.store()  # the file is complete: it has its footer
    streams: dict[str, list] = {}
    for chunk in reader.stream():
        streams.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return streams


def instances(batches: list, name: str) -> list:
    """Every instance of component `name`, over the rows that have it (each row is a list)."""
    columns = [batch.column(name) for batch in batches if name in batch.schema.names]
    return [value for column in columns for row in column.to_pylist() for value in row]


def times_ns(batches: list) -> list[int]:
    """The rows' times on the `host_time` timeline (static rows have none)."""
    timed = [batch.column("host_time") for batch in batches if "host_time" in batch.schema.names]
    return [t for times in timed for t in times.cast("int64").to_pylist()]


def view(*args: str):
    return CliRunner().invoke(main, ["view", *args])
