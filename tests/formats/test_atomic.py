"""Atomic writes leave nothing half-written; what a killed writer left is cleaned on the next run."""

from __future__ import annotations

import os

from touchwild.formats.atomic import atomic_dir, atomic_write_text, clean_stale_temps


def test_temp_names_carry_the_writers_process_id(tmp_path):
    with atomic_dir(tmp_path / "dataset") as tmp:
        assert tmp.name.startswith(f".dataset.{os.getpid()}.") and tmp.name.endswith(".tmp")
        assert clean_stale_temps(tmp_path) == []  # its writer is alive: kept
    atomic_write_text(tmp_path / "a.json", "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "dataset"]


def test_leftovers_of_dead_writers_go_and_a_swapped_out_folder_comes_back(tmp_path):
    dead = tmp_path / ".dataset.999999999.k3j4h5g6.tmp"
    dead.mkdir()
    (tmp_path / ".a.json.999999999.q1w2e3r4.tmp").write_text("half")
    old = tmp_path / ".dataset.old"  # killed between the two renames: the target is missing
    old.mkdir()
    (old / "episodes.parquet").write_text("previous")
    other = tmp_path / ".other.999999999.z9x8c7v6.tmp"
    other.mkdir()
    removed = clean_stale_temps(tmp_path, names={"dataset", "a.json"})
    assert {p.name for p in removed} == {dead.name, ".a.json.999999999.q1w2e3r4.tmp"}
    assert (tmp_path / "dataset" / "episodes.parquet").read_text() == "previous" and not old.exists()
    assert other.is_dir()  # not one of the names asked for
