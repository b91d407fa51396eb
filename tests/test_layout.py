"""The floors of DESIGN.md's layout: no module imports upward or sideways."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "touchwild"
FLOOR = {"formats": 0, "capture": 1, "sim": 1, "models": 1, "pipeline": 2}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return {name.split(".")[1] for name in names if name.startswith("touchwild.") and name.count(".") >= 1}


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.relative_to(PACKAGE).parts[0] in FLOOR)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_imports_stay_on_or_below_their_floor(path):
    own = path.relative_to(PACKAGE).parts[0]
    for target in _imports(path) & FLOOR.keys():
        if target == own:
            continue
        assert FLOOR[target] < FLOOR[own], f"{path.relative_to(PACKAGE)} imports touchwild.{target}"
