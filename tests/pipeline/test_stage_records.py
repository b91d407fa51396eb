"""The stage records and dvc.yaml agree: names, commands, code deps and outputs; a new stage module
appears in the CLI and among the Dagster assets with nothing else edited."""

from __future__ import annotations

import importlib.util
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from touchwild.pipeline import stages
from touchwild.pipeline.stage_record import stage_records

REPO = Path(__file__).resolve().parents[2]
FLOORS = ("formats", "capture", "sim", "models", "pipeline")
DVC = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]


def _paths(entries) -> set[str]:
    return {next(iter(e)) if isinstance(e, dict) else e for e in entries or []}


def _module_path(module: str) -> str:
    origin = Path(importlib.util.find_spec(module).origin)
    path = origin.parent if origin.name == "__init__.py" else origin
    return path.relative_to(REPO).as_posix()


def _covers(parent: str, child: str) -> bool:
    return child == parent or child.startswith(parent.rstrip("/") + "/")


def test_every_record_is_a_dvc_stage_and_back():
    assert set(stage_records()) == set(DVC)


@pytest.mark.parametrize("name", sorted(DVC))
def test_record_matches_its_dvc_stage(name):
    record, stage = stage_records()[name], DVC[name].get("do", DVC[name])  # foreach stages: their `do`
    assert ("foreach" in DVC[name] or "matrix" in DVC[name]) == record.variants
    args = shlex.split(stage["cmd"])
    assert args[:3] == ["touchwild", "stage", record.cli_name]
    options = dict(zip(args[3::2], args[4::2]))
    assert {f"--{i}" for i in record.inputs} | {"--out"} <= set(options), stage["cmd"]
    if record.params:
        assert options.get("--params") == "params.yaml"
        assert any(
            p == record.params_section or p.startswith(record.params_section + ".") for p in stage["params"]
        )

    code_deps = {d for d in _paths(stage["deps"]) if d.split("/")[0] in FLOORS}
    code = {_module_path(m) for m in record.code}
    for path in code:
        assert any(_covers(d, path) for d in code_deps), f"{name}: dvc.yaml deps miss {path} (record.code)"
    for dep in code_deps:
        assert any(_covers(path, dep) for path in code), (
            f"{name}: dvc.yaml dep {dep} is not in the record's code"
        )

    out = options["--out"]
    declared = {f"{out}/{o}".rstrip("/") for o in record.outputs} | (
        {options["--figures"]} if record.figures else set()
    )
    reports = set(options.get(k) for k in ("--metrics", "--plots")) - {None}
    written = (_paths(stage.get("outs")) | _paths(stage.get("plots"))) - reports
    assert declared == written, (
        f"{name}: record outputs {sorted(declared)} != dvc.yaml outs {sorted(written)}"
    )


NEW_STAGE = '''
    """A stage added as docs/pipeline.md shows."""
    import click

    from touchwild.pipeline.stage_record import Stage


    def main(run):
        click.echo(f"hello from {run.out}")


    STAGE = Stage(name="hello", help="Say hello.", main=main, inputs=("dataset",),
                  code=("touchwild.pipeline.stages.hello",))
'''


@pytest.fixture
def new_stage_module(tmp_path, monkeypatch):
    folder = tmp_path / "more_stages"
    folder.mkdir()
    (folder / "hello.py").write_text(textwrap.dedent(NEW_STAGE))
    monkeypatch.setattr(stages, "__path__", [*stages.__path__, str(folder)])
    stage_records.cache_clear()
    yield
    stage_records.cache_clear()


def test_a_new_stage_module_shows_in_the_cli(new_stage_module, tmp_path):
    from touchwild.pipeline.cli import main

    listing = CliRunner().invoke(main, ["stage", "--help"])
    assert "hello" in listing.output and "Say hello." in listing.output
    (tmp_path / "ds").mkdir()
    run = CliRunner().invoke(
        main, ["stage", "hello", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path / "o")]
    )
    assert run.exit_code == 0, run.output
    assert f"hello from {tmp_path / 'o'}" in run.output


def test_a_new_stage_becomes_a_dagster_asset(new_stage_module, tmp_path):
    from touchwild.pipeline.dagster_dvc import build_definitions

    project = tmp_path / "project"
    project.mkdir()
    dvc = {
        "stages": {
            **DVC,
            "hello": {
                "cmd": "touchwild stage hello --dataset out/dataset --out out/hello",
                "deps": ["out/dataset", "pipeline/stages/hello.py"],
                "outs": ["out/hello"],
            },
        }
    }
    (project / "dvc.yaml").write_text(yaml.safe_dump(dvc))
    (project / "params.yaml").write_text((REPO / "params.yaml").read_text())
    subprocess.run(
        [str(Path(sys.executable).parent / "dvc"), "init", "--no-scm", "-q"], cwd=project, check=True
    )
    keys = {key.to_user_string() for a in build_definitions(project).assets for key in a.keys}
    assert "hello" in keys and "dataset" in keys
