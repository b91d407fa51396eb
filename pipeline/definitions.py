"""The Dagster code location `touchwild`: everything under `pipeline/defs/`.

Found by `dagster dev` and `dg dev` alike through `[tool.dg.project]` in pyproject.toml
(root module `touchwild.pipeline`, so this module is `<root_module>.definitions`).
"""

from pathlib import Path

import dagster as dg


@dg.definitions
def defs() -> dg.Definitions:
    return dg.load_from_defs_folder(path_within_project=Path(__file__).parent)
