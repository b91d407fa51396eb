"""DESIGN.md's layout: the floors at the repository root, no import upward or sideways, no circles."""

from __future__ import annotations

import ast
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FLOOR = {"formats": 0, "capture": 1, "sim": 1, "models": 1, "pipeline": 2}
# Inside pipeline/: the library folders never import the doors above them.
PIPELINE_LIBRARY = ("dataset", "sync", "pretrain", "interop")
PIPELINE_DOORS = ("stages", "commands", "defs", "dagster_dvc", "dagster_checks", "definitions", "cli")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["touchwild", *parts])


MODULES = {module_name(p): p for floor in FLOOR for p in sorted((REPO / floor).rglob("*.py"))}


def imports(path: Path) -> set[str]:
    """Every touchwild module `path` imports, at any depth of the file (lazy imports count)."""
    package = module_name(path).rsplit(".", 0 if path.name == "__init__.py" else 1)[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in names if name in MODULES}


def floor_of(module: str) -> str:
    return module.split(".")[1]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_stay_on_or_below_their_floor(module):
    own = floor_of(module)
    for target in imports(MODULES[module]):
        if floor_of(target) != own:
            assert FLOOR[floor_of(target)] < FLOOR[own], f"{module} imports {target}"


def test_pipeline_library_never_imports_its_doors():
    for module, path in MODULES.items():
        parts = module.split(".")
        if parts[1] == "pipeline" and len(parts) > 2 and parts[2] in PIPELINE_LIBRARY:
            for target in imports(path):
                target_parts = target.split(".")
                assert not (
                    target_parts[1] == "pipeline"
                    and len(target_parts) > 2
                    and target_parts[2] in PIPELINE_DOORS
                ), f"{module} imports {target}"


def _cycle() -> list[str] | None:
    graph = {m: {t for t in imports(p) if t != m and not m.startswith(t + ".")} for m, p in MODULES.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                return stack[stack.index(target) :] + [target]
            if target not in state and (found := visit(target)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for module in sorted(graph):
        if module not in state and (found := visit(module)):
            return found
    return None


def test_no_import_circles():
    cycle = _cycle()
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_floors_sit_at_the_repository_root():
    assert not (REPO / "src").exists()
    for floor in FLOOR:
        assert (REPO / floor / "__init__.py").is_file(), f"{floor}/ is missing at the repository root"


@pytest.mark.slow
def test_wheel_installs_only_namespaced_packages(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(REPO),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("touchwild-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}
    assert top == {"touchwild"}, top
    for floor in FLOOR:
        assert f"touchwild/{floor}/__init__.py" in names
    assert "touchwild/pipeline/stages/qr_decode.py" in names
    assert "touchwild/capture/qr_clock.html" in names
