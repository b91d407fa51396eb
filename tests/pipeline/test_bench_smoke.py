"""The sync and ingest benchmarks run end to end on tiny cases (their figures are not checked here:
timing belongs to the benchmarks themselves, not to unit tests on a noisy machine)."""

from __future__ import annotations

import json

from click.testing import CliRunner

from touchwild.pipeline.cli import main


def test_bench_sync_prints_both_methods_and_every_target(tmp_path):
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "sync",
            "--sessions",
            "1",
            "--demos",
            "1",
            "--duration-s",
            "3",
            "--workers",
            "1",
            "--params",
            str(tmp_path / "none.yaml"),
            "--out",
            str(tmp_path),
        ],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    for line in (
        "QR fit (ours)",
        "first code + latency",
        "pad clock envelope",
        "host arrival",
        "targets met",
    ):
        assert line in result.output
    assert result.output.count("PASS") + result.output.count("FAIL") == 5


def test_bench_ingest_reports_ratio_memory_and_cores(tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCHWILD_MLFLOW", "0")
    out = tmp_path / "bench.json"
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "ingest",
            "--seconds",
            "2.5",
            "--seconds",
            "3",
            "--sessions",
            "1",
            "--demos",
            "1",
            "--workers",
            "1",
            "--frame-size",
            "native",
            "--workdir",
            str(tmp_path / "work"),
            "--json",
            str(out),
        ],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    verdict = json.loads(out.read_text())
    assert {"ratio_longest", "memory_growth", "ingest_cores_longest"} <= set(verdict)
    (short, long) = verdict["cases"]
    assert long["frames"] > short["frames"] > 0 and long["samples"] > 0
    assert long["video"] == "640x480 mpeg4"
