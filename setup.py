"""Maps the root folders to `touchwild.<floor>` (pyproject.toml holds everything else).

`touchwild` itself is a namespace package: no generic top-level module such as `pipeline` or
`models` is installed.
"""

from pathlib import Path

from setuptools import find_namespace_packages, setup
from setuptools.command.build_py import build_py

FLOORS = ("formats", "capture", "sim", "models", "pipeline")
DATA = ["**/*.yaml", "**/*.xml", "**/*.html", "**/*.png"]
ROOT = Path(__file__).parent


def packages(floor: str) -> list[str]:
    """The floor's package and every folder below it (data-only folders included)."""
    below = find_namespace_packages(where=str(ROOT / floor), exclude=["*__pycache__*"])
    return [f"touchwild.{floor}"] + [f"touchwild.{floor}.{sub}" for sub in below]


class BuildPy(build_py):
    """Also ships the root's dvc.yaml inside `touchwild.pipeline`: `touchwild ingest` runs its stage
    commands outside any checkout. An editable install reads the root's file in place."""

    def run(self) -> None:
        super().run()
        if not self.editable_mode:
            self.copy_file(str(ROOT / "dvc.yaml"), str(Path(self.build_lib) / "touchwild/pipeline/dvc.yaml"))


setup(
    cmdclass={"build_py": BuildPy},
    package_dir={f"touchwild.{floor}": floor for floor in FLOORS},
    packages=[name for floor in FLOORS for name in packages(floor)],
    package_data={f"touchwild.{floor}": DATA for floor in FLOORS},
)
