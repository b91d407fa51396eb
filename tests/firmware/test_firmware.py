"""Firmware: the protocol core's host tests (g++) and the AVR build of the sketch (check.sh)."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
CHECK = FIRMWARE / "check.sh"
HOST_BINARY = FIRMWARE / "host_tests" / "build" / "test_twproto"
IN_CI = os.environ.get("CI", "").lower() == "true"


def _require(tool: str, package: str) -> None:
    if shutil.which(tool) is None:
        if IN_CI:
            pytest.fail(f"{tool} missing in CI: apt-get install {package}")
        pytest.skip(f"{tool} not installed (apt-get install {package})")


@pytest.fixture(scope="module")
def host_tests():
    _require("g++", "g++")
    run = subprocess.run([str(CHECK), "--host-only"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout


def test_host_tests_reproduce_the_vectors(host_tests):
    vectors = json.loads((FIRMWARE / "test_vectors.json").read_text())
    assert (
        f"ok: {len(vectors['frames'])} frame vectors, {len(vectors['bad_frames'])} bad-frame vectors"
        in host_tests
    )


def test_host_tests_fail_on_a_changed_vector(host_tests, tmp_path):
    vectors = json.loads((FIRMWARE / "test_vectors.json").read_text())
    case = vectors["frames"][2]
    case["hex"] = case["hex"][:40] + ("0" if case["hex"][40] != "0" else "1") + case["hex"][41:]
    changed = tmp_path / "vectors.json"
    changed.write_text(json.dumps(vectors))
    run = subprocess.run(
        [str(HOST_BINARY), str(changed)],
        capture_output=True,
        text=True,
        env={**os.environ, "ASAN_OPTIONS": "detect_leaks=0"},
    )
    assert run.returncode == 1 and f"{case['name']}: encoded bytes differ" in run.stdout


@pytest.mark.slow
def test_avr_build_fits_the_atmega32u4():
    _require("avr-gcc", "gcc-avr avr-libc arduino-core-avr arduino-mk")
    run = subprocess.run([str(CHECK)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    flash = re.search(r"flash: (\d+) of (\d+) bytes", run.stdout)
    ram = re.search(r"ram:   (\d+) of (\d+) bytes", run.stdout)
    assert flash and ram, run.stdout
    assert int(flash.group(2)) == 28672 and int(ram.group(2)) == 2560  # leonardo, from boards.txt
    assert 0 < int(flash.group(1)) <= int(flash.group(2)) and 0 < int(ram.group(1)) <= int(ram.group(2))


@pytest.mark.slow
def test_avr_check_fails_over_the_limits(tmp_path):
    _require("avr-gcc", "gcc-avr avr-libc arduino-core-avr arduino-mk")
    tiny = tmp_path / "boards.txt"
    tiny.write_text("leonardo.upload.maximum_size=1000\nleonardo.upload.maximum_data_size=100\n")
    run = subprocess.run(
        [str(CHECK)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "TW_BOARDS_TXT": str(tiny)},
    )
    assert run.returncode == 1
    assert "flash use" in run.stderr and "static RAM use" in run.stderr
