import json
from pathlib import Path

import pytest

VECTORS = Path(__file__).resolve().parents[2] / "firmware" / "test_vectors.json"


@pytest.fixture(scope="session")
def vectors() -> dict:
    return json.loads(VECTORS.read_text())
