"""The Dagster asset graph is DVC's stage graph: same nodes, same edges, partitions from `meta`."""

from pathlib import Path

import dagster as dg
import pytest
import yaml

from touchwild.pipeline.dagster_dvc import SESSIONS, build_definitions
from touchwild.pipeline.dataset_checks import CHECKS
from touchwild.pipeline.dvc_graph import DvcGraphError, read_graph, stage_address

REPO = Path(__file__).resolve().parents[3]


def dvc_own_graph(root: Path) -> tuple[set[str], set[tuple[str, str]]]:
    """Nodes and (upstream, downstream) edges as DVC itself computes them (`dvc dag`)."""
    from dvc.repo import Repo
    from dvc.stage import PipelineStage

    with Repo(str(root)) as repo:
        graph = repo.index.graph  # edges point from a stage to the stage it depends on
        nodes = {stage_address(s, root) for s in graph.nodes if isinstance(s, PipelineStage)}
        edges = {
            (stage_address(b, root), stage_address(a, root))
            for a, b in graph.edges
            if isinstance(a, PipelineStage) and isinstance(b, PipelineStage)
        }
    return nodes, edges


def dagster_graph(defs: dg.Definitions) -> tuple[set[str], set[tuple[str, str]], dict]:
    repo = defs.get_repository_def()
    graph = repo.asset_graph
    keys = {key for key in graph.get_all_asset_keys() if graph.get(key).is_materializable}
    edges = {
        (parent.to_user_string(), key.to_user_string())
        for key in keys
        for parent in graph.get(key).parent_keys
    }
    partitions = {key.to_user_string(): graph.get(key).partitions_def for key in keys}
    return {k.to_user_string() for k in keys}, edges, partitions


def load_project_definitions(root: Path, monkeypatch) -> dg.Definitions:
    """The code location exactly as `dagster dev` loads it, pointed at `root`."""
    monkeypatch.setenv("TOUCHWILD_DVC_ROOT", str(root))
    from touchwild.pipeline.definitions import defs

    return defs()


def assert_same_graph(root: Path, defs: dg.Definitions) -> None:
    dvc_nodes, dvc_edges = dvc_own_graph(root)
    nodes, edges, partitions = dagster_graph(defs)
    names = {s.name: s.asset_name for s in read_graph(root).stages.values()}
    assert nodes == {names[n] for n in dvc_nodes}
    assert edges == {(names[a], names[b]) for a, b in dvc_edges}
    for stage in read_graph(root).stages.values():
        assert partitions[stage.asset_name] == (SESSIONS if stage.per_session else None), stage.name


def test_definitions_load_and_match_dvc(toy_project, monkeypatch):
    defs = load_project_definitions(toy_project, monkeypatch)
    assert_same_graph(toy_project, defs)
    repo = defs.get_repository_def()
    assert {s.name for s in repo.sensor_defs} == {"new_sessions"}
    checks = {k.name for k in repo.asset_graph.asset_check_keys if k.asset_key == dg.AssetKey("dataset")}
    assert checks == set(CHECKS)
    assert dagster_graph(defs)[0] == {"decode", "dataset", "summary"}


def test_new_stage_appears_without_touching_defs(toy_project, monkeypatch):
    dvc_yaml = toy_project / "dvc.yaml"
    spec = yaml.safe_load(dvc_yaml.read_text())
    spec["stages"]["report"] = {
        "cmd": "python -c pass",
        "deps": ["out/summary.json", "out/decode/s01"],
        "outs": ["out/report"],
        "meta": {"partitioned_by": "session"},
    }
    spec["stages"]["lone"] = {
        "foreach": ["a", "b"],
        "do": {"cmd": "echo ${item}", "outs": ["out/lone_${item}"]},
    }
    dvc_yaml.write_text(yaml.safe_dump(spec))
    defs = load_project_definitions(toy_project, monkeypatch)
    assert_same_graph(toy_project, defs)
    nodes, edges, partitions = dagster_graph(defs)
    assert {"report", "lone_a", "lone_b"} <= nodes
    assert {("summary", "report"), ("decode", "report")} <= edges
    assert partitions["report"] == SESSIONS


def test_not_a_dvc_project_names_the_remedy(tmp_path):
    with pytest.raises(DvcGraphError, match="dvc init"):
        build_definitions(tmp_path)


@pytest.mark.skipif(not (REPO / "dvc.yaml").is_file(), reason="the repository has no dvc.yaml yet")
def test_repository_definitions_match_its_dvc_graph(monkeypatch):
    monkeypatch.delenv("TOUCHWILD_DVC_ROOT", raising=False)
    from touchwild.pipeline.definitions import defs

    definitions = defs()
    assert_same_graph(REPO, definitions)
    assert any(p == SESSIONS for p in dagster_graph(definitions)[2].values()), (
        "no per-session stage in dvc.yaml"
    )
