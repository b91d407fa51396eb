"""DVC's stage graph, read from `dvc.yaml` through DVC's own index (never parsed twice).

Everything that presents the pipeline (Dagster assets, their checks, the docs) reads the graph from
here, the way dagster-dbt reads a dbt manifest: one node per DVC stage, an edge wherever one stage's
output is (a parent or child of) another stage's dependency. A stage that works session by session
says so in its `meta` (`meta: {partitioned_by: session}`), which DVC keeps and otherwise ignores.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

PARTITION_KEY = "partitioned_by"
SESSION_PARTITIONS = "session"
SESSIONS_ROOT_KEY = "sessions_root"


class DvcGraphError(RuntimeError):
    """A project whose DVC stage index cannot be read."""


def rel_posix(path: Path | str, root: Path) -> str:
    """`path` relative to `root`, with `/`; a path outside `root` keeps its `../`."""
    return Path(os.path.relpath(path, root)).as_posix()


@dataclass(frozen=True)
class DvcStage:
    """One `dvc.yaml` stage: its command and the paths it reads and writes (absolute)."""

    name: str  # DVC's address: "align", or "train@small" for a foreach stage
    cmd: str
    wdir: Path
    deps: tuple[Path, ...]
    outs: tuple[Path, ...]  # every output, metrics and plots included
    params: tuple[str, ...]  # "params.yaml:align.rate_hz"; a bare file name means all its keys
    metrics: tuple[Path, ...]
    plots: tuple[Path, ...]
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def asset_name(self) -> str:
        """The stage name as a Dagster asset name (letters, digits, underscores)."""
        return re.sub(r"\W", "_", self.name)

    @property
    def per_session(self) -> bool:
        return self.meta.get(PARTITION_KEY) == SESSION_PARTITIONS

    @property
    def data_outs(self) -> tuple[Path, ...]:
        """Outputs that are neither metrics nor plots."""
        return tuple(p for p in self.outs if p not in self.metrics and p not in self.plots)

    def sessions_roots(self) -> tuple[Path, ...]:
        """Where this stage's sessions may live: `meta.sessions_root`, else all its deps."""
        declared = self.meta.get(SESSIONS_ROOT_KEY)
        return ((self.wdir / declared).resolve(),) if declared else self.deps


@dataclass(frozen=True)
class DvcGraph:
    """The stages of one DVC project and the edges between them, upstream first."""

    root: Path
    stages: dict[str, DvcStage]
    edges: frozenset[tuple[str, str]]  # (upstream stage, downstream stage)

    def upstream(self, name: str) -> list[str]:
        return sorted(a for a, b in self.edges if b == name)

    def per_session_stages(self) -> list[DvcStage]:
        return [s for s in self.stages.values() if s.per_session]


def _related(a: Path, b: Path) -> bool:
    """True when `a` and `b` are the same path or one contains the other."""
    return a == b or a.is_relative_to(b) or b.is_relative_to(a)


def stage_edges(stages: dict[str, DvcStage]) -> frozenset[tuple[str, str]]:
    """(producer, consumer) for every consumer dep that is, or is inside, or holds, a producer out."""
    edges = set()
    for producer in stages.values():
        for consumer in stages.values():
            if producer.name != consumer.name and any(
                _related(dep, out) for dep in consumer.deps for out in producer.outs
            ):
                edges.add((producer.name, consumer.name))
    return frozenset(edges)


def stage_address(stage, root: Path) -> str:
    """The stage's `dvc repro` target from `root`: its name, prefixed by its dvc.yaml if nested."""
    dvcfile = Path(stage.dvcfile.path).resolve().relative_to(root)
    return stage.name if dvcfile == Path("dvc.yaml") else f"{dvcfile.as_posix()}:{stage.name}"


def _from_dvc_stage(stage, root: Path) -> DvcStage:
    deps, params = [], []
    for dep in stage.deps:
        keys = getattr(dep, "params", None)
        if keys is not None:  # a ParamsDependency: a params file and the keys read from it
            rel = rel_posix(dep.fs_path, root)
            params.extend(f"{rel}:{key}" for key in keys) if keys else params.append(rel)
        else:
            deps.append(Path(dep.fs_path))
    outs = [Path(o.fs_path) for o in stage.outs]
    cmd = stage.cmd if isinstance(stage.cmd, str) else " && ".join(stage.cmd)
    return DvcStage(
        name=stage_address(stage, root),
        cmd=cmd,
        wdir=Path(stage.wdir),
        deps=tuple(deps),
        outs=tuple(outs),
        params=tuple(params),
        metrics=tuple(Path(o.fs_path) for o in stage.outs if o.metric),
        plots=tuple(Path(o.fs_path) for o in stage.outs if o.plot),
        meta=dict(stage.meta or {}),
    )


def read_graph(root: Path) -> DvcGraph:
    """The pipeline stages of the DVC project at `root` (an empty graph when it has no dvc.yaml)."""
    from dvc.exceptions import DvcException
    from dvc.repo import Repo
    from dvc.stage import PipelineStage

    root = Path(root).resolve()
    if not (root / ".dvc").is_dir():
        raise DvcGraphError(f"{root}: not a DVC project (no .dvc/); run `dvc init` there first")
    try:
        with Repo(str(root)) as repo:
            found = [s for s in repo.index.stages if isinstance(s, PipelineStage)]
            stages = {stage.name: stage for stage in (_from_dvc_stage(s, root) for s in found)}
    except DvcException as error:
        raise DvcGraphError(
            f"{root / 'dvc.yaml'}: DVC cannot read its stages ({error}); fix the file "
            "until `dvc stage list` succeeds"
        ) from error
    return DvcGraph(root=root, stages=stages, edges=stage_edges(stages))


def session_ids(graph: DvcGraph) -> set[str]:
    """Ids (folder names) of the raw sessions that the per-session stages read."""
    from touchwild.formats.session import find_sessions

    roots = {root for stage in graph.per_session_stages() for root in stage.sessions_roots()}
    return {folder.name for root in roots if root.is_dir() for folder in find_sessions(root)}
