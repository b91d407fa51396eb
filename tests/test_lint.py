"""Lint gate: `ruff check` and `ruff format --check` pass over the repository (rules in pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# the ruff that pyproject.toml pins, installed beside this interpreter (not resolved: a venv's python
# is a link to the base interpreter, whose folder has no ruff)
RUFF = Path(sys.executable).parent / ("ruff.exe" if sys.platform == "win32" else "ruff")


def ruff(*args: str) -> subprocess.CompletedProcess:
    if not RUFF.is_file():
        pytest.skip(
            f"ruff is not installed beside {sys.executable} (pyproject.toml pins it; pip install -e .)"
        )
    # --no-cache: nothing written into the checkout while tests run
    return subprocess.run(
        [str(RUFF), *args, "--no-cache", "."], cwd=REPO, capture_output=True, text=True, timeout=300
    )


def test_ruff_check_is_clean():
    result = ruff("check", "--output-format", "concise")
    assert result.returncode == 0, f"ruff check found problems:\n{result.stdout}{result.stderr}"


def test_ruff_format_is_clean():
    result = ruff("format", "--check")
    assert result.returncode == 0, (
        f"ruff format would change files (run `ruff format`):\n{result.stdout}{result.stderr}"
    )
