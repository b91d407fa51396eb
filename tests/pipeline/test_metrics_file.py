"""A stage's DVC reports: flat metrics files (nested detail refused) and detail CSVs."""

from __future__ import annotations

import csv
import json

import pytest

from touchwild.pipeline.commands.metrics_file import write_metrics, write_rows


def test_metrics_are_flat_and_not_finite_numbers_become_null(tmp_path):
    path = tmp_path / "m.json"
    write_metrics(path, {"demos": 3, "ms": float("nan"), "task": "pick"})
    assert json.loads(path.read_text()) == {"demos": 3, "ms": None, "task": "pick"}


@pytest.mark.parametrize("detail", [{"s1": {"demos": 3}}, ["s1", "s2"]])
def test_nested_metrics_are_refused_before_anything_is_written(tmp_path, detail):
    path = tmp_path / "m.json"
    with pytest.raises(ValueError, match="sessions"):
        write_metrics(path, {"demos": 3, "sessions": detail})
    assert not path.exists()


def test_rows_get_every_key_any_row_has(tmp_path):
    path = tmp_path / "rows.csv"
    write_rows(path, [{"episode": "s/d0", "ms": 1.5}, {"episode": "s/", "error": "broken"}])
    rows = list(csv.DictReader(path.open()))
    assert rows == [
        {"episode": "s/d0", "ms": "1.5", "error": ""},
        {"episode": "s/", "ms": "", "error": "broken"},
    ]
