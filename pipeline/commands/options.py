"""Click pieces more than one command shares."""

from __future__ import annotations

from pathlib import Path

import click

from touchwild.pipeline.tracking import repo_root


def params_option(dest: str, help_text: str):
    """`--params FILE` (an existing file; default None, see `repo_params`) stored as `dest`."""
    return click.option(
        "--params",
        dest,
        type=click.Path(path_type=Path, dir_okay=False, exists=True),
        default=None,
        help=help_text,
    )


def folder_option(name: str, help_text: str, **kwargs):
    """An optional folder option `name` (a Path, default None unless `kwargs` say otherwise)."""
    return click.option(
        name, type=click.Path(path_type=Path, file_okay=False), default=None, help=help_text, **kwargs
    )


def repo_params(params_file: Path | None) -> Path | None:
    """`params_file`, else the checkout's params.yaml where there is one."""
    if params_file is None and (repo_root() / "params.yaml").is_file():
        return repo_root() / "params.yaml"
    return params_file
