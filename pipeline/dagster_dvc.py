"""Dagster assets built from DVC's stage graph, as dagster-dbt builds them from a dbt manifest.

One asset per `dvc.yaml` stage, upstream edges from DVC's deps and outs, a dynamic partition per
session (recorded, or planned by a simulation stage) for stages whose `meta` says
`partitioned_by: session`. Materializing an asset (or any set of its partitions) runs
`dvc repro --single-item <stage>`, so dvc.lock, the DVC cache and MLflow stay true; the stage's
per-session cache makes that cost only the new sessions' work, so a partition's output is by
construction what `dvc repro` writes. All stages share one pool ("dvc"), since DVC runs one stage
per repository at a time; lock contention with other DVC processes is retried (see dvc_run). The
dataset checks run in the same step, right after the stage, on the whole dataset.
"""

import os
from pathlib import Path

import dagster as dg

from touchwild.pipeline import stage_outputs
from touchwild.pipeline.dvc_graph import DvcGraph, DvcStage, read_graph, rel_posix, session_ids
from touchwild.pipeline.dvc_run import repro_stage
from touchwild.pipeline.sim_plan import planned_sessions
from touchwild.pipeline.stage_record import AssetChecks, stage_records

SESSIONS = dg.DynamicPartitionsDefinition(name="sessions")
POOL = "dvc"
GROUP = "dvc"
ROOT_ENV = "TOUCHWILD_DVC_ROOT"
MAX_METRICS = 60
SEVERITY = {"error": dg.AssetCheckSeverity.ERROR, "warn": dg.AssetCheckSeverity.WARN}


def _paths_md(paths, root: Path) -> dg.MetadataValue:
    return dg.MetadataValue.md("\n".join(f"- `{rel_posix(p, root)}`" for p in paths) or "(none)")


def stage_spec(stage: DvcStage, graph: DvcGraph) -> dg.AssetSpec:
    """The asset of one stage: its DVC declaration as metadata, its upstream stages as deps."""
    root = graph.root
    return dg.AssetSpec(
        key=stage.asset_name,
        deps=[graph.stages[name].asset_name for name in graph.upstream(stage.name)],
        description=f"DVC stage `{stage.name}`: `{stage.cmd}`",
        group_name=GROUP,
        kinds={"dvc"},
        partitions_def=SESSIONS if stage.per_session else None,
        tags={"touchwild/per_session": str(stage.per_session).lower()},
        metadata={
            "dvc/stage": stage.name,
            "dvc/cmd": stage.cmd,
            "dvc/deps": _paths_md(stage.deps, root),
            "dvc/outs": _paths_md(stage.outs, root),
            "dvc/params": dg.MetadataValue.md("\n".join(f"- `{p}`" for p in stage.params) or "(none)"),
        },
    )


def _figures_md(paths: list[Path], root: Path) -> dg.MetadataValue:
    """Thumbnails (data-URI JPEGs) of the first figures, then every figure's path."""
    lines = []
    for path in paths[:4]:
        uri = stage_outputs.thumbnail_data_uri(path)
        if uri:
            lines.append(f"![{path.name}]({uri})")
    lines += [f"- `{rel_posix(p, root)}`" for p in paths]
    return dg.MetadataValue.md("\n\n".join(lines))


def _scalar(value):
    return value if isinstance(value, (int, float, str, bool)) else str(value)


def require_sessions(stage: DvcStage, sessions: list[str]) -> None:
    """Fail naming each session the stage wrote no finished output for."""
    missing = [sid for sid in sessions if stage_outputs.session_dir(stage, sid) is None]
    if missing:
        outs = ", ".join(rel_posix(p, stage.wdir) for p in stage.outs)
        raise dg.Failure(
            description=f"dvc repro {stage.name} succeeded but wrote no finished output for session(s) "
            f"{', '.join(missing)} under {outs}; the stage's log above and its quarantine table say why",
        )


def run_metadata(stage: DvcStage, root: Path, run) -> dict:
    """What every partition of one finished stage run shares: DVC's attempts and time, the MLflow
    link, the stage's preview."""
    metadata: dict = {"dvc/attempts": run.attempts, "dvc/duration_s": round(run.duration_s, 2)}
    link = stage_outputs.mlflow_run_link(root, stage.name)
    if link:
        metadata["mlflow_run"] = dg.MetadataValue.url(link)
    text = stage_outputs.preview(stage)
    if text:
        metadata["preview"] = dg.MetadataValue.md(text)
    return metadata


def scope_metadata(stage: DvcStage, root: Path, session: str | None = None) -> dict:
    """Metrics, row counts and figures of one session's partition (of the whole stage when None)."""
    sessions = [session] if session else []
    metrics = stage_outputs.metrics_for(stage, sessions)
    if session:
        metrics.update({f"session.{k}": v for k, v in stage_outputs.session_metrics(stage, session).items()})
    metadata = {f"metrics/{k}": _scalar(v) for k, v in list(metrics.items())[:MAX_METRICS]}
    counts = stage_outputs.row_counts(list(stage.data_outs), set(sessions) if session else None)
    metadata.update({f"rows/{table}": rows for table, rows in counts.items()})
    if counts:
        metadata["dagster/row_count"] = counts.get("samples", sum(counts.values()))
    shown = (stage_outputs.figures(stage, session) if session else []) or stage_outputs.figures(stage)
    if shown:
        metadata["figures"] = _figures_md(shown, root)
    return metadata


def check_results(stage: DvcStage, checks: AssetChecks, params_file: Path):
    """The stage record's checks on the whole of what the stage wrote (every session, not only the
    run's: a check's status is the asset's, whichever partition ran last). An unexpected failure has
    its check's severity; one that only intended simulated faults explain is a warning."""
    outcomes = checks.run(list(stage.data_outs), None, params_file)
    for name, outcome in outcomes.items():
        failed = sorted(outcome.failed_sessions)
        yield dg.AssetCheckResult(
            check_name=name,
            passed=outcome.passed,
            description=outcome.description,
            severity=SEVERITY[checks.specs[name][1]] if outcome.failures else dg.AssetCheckSeverity.WARN,
            metadata={
                **outcome.stats,
                "failed_sessions": ", ".join(failed) or "none",
                "failures": dg.MetadataValue.md("\n".join(f"- {f}" for f in outcome.failures) or "none"),
                "expected": dg.MetadataValue.md("\n".join(f"- {e}" for e in outcome.expected) or "none"),
            },
        )


def stage_asset(stage: DvcStage, graph: DvcGraph, checks: AssetChecks | None) -> dg.AssetsDefinition:
    """The asset whose materialization is `dvc repro --single-item <stage>`."""
    spec = stage_spec(stage, graph)
    check_specs = (
        [dg.AssetCheckSpec(n, asset=spec.key, description=d) for n, (d, _) in checks.specs.items()]
        if checks
        else None
    )

    @dg.multi_asset(
        name=f"dvc_{stage.asset_name}",
        specs=[spec],
        check_specs=check_specs,
        pool=POOL,
        backfill_policy=dg.BackfillPolicy.single_run() if stage.per_session else None,
    )
    def _materialize(context: dg.AssetExecutionContext):
        sessions = sorted(context.partition_keys) if stage.per_session else []
        run = repro_stage(graph.root, stage.name, log=context.log.info)
        require_sessions(stage, sessions)
        for session in sessions:  # each partition its own numbers
            context.add_asset_metadata(scope_metadata(stage, graph.root, session), partition_key=session)
        shared = run_metadata(stage, graph.root, run)
        yield dg.MaterializeResult(
            metadata=shared if sessions else {**shared, **scope_metadata(stage, graph.root)}
        )
        if checks:
            yield from check_results(stage, checks, graph.root / "params.yaml")

    return _materialize


def planned_session_ids(graph: DvcGraph) -> set[str]:
    """Ids of the sessions that the graph's simulation stages plan in params.yaml, where they record
    them under a per-session stage's sessions root (known before they are recorded)."""
    roots = {root for stage in graph.per_session_stages() for root in stage.sessions_roots()}
    recorders = [
        s.name for s in graph.stages.values() if any(o.is_relative_to(r) for o in s.outs for r in roots)
    ]
    return set(planned_sessions(graph.root / "params.yaml", recorders))


def sessions_sensor(graph: DvcGraph) -> dg.SensorDefinition:
    """Keeps the `sessions` partitions equal to the session folders under the per-session stages'
    roots plus the simulated sessions params.yaml plans there."""

    @dg.sensor(
        name="new_sessions", minimum_interval_seconds=15, default_status=dg.DefaultSensorStatus.RUNNING
    )
    def new_sessions(context: dg.SensorEvaluationContext):
        known = set(context.instance.get_dynamic_partitions(SESSIONS.name))
        wanted = session_ids(graph) | planned_session_ids(graph)
        new, gone = sorted(wanted - known), sorted(known - wanted)
        if not new and not gone:
            return dg.SkipReason(f"sessions unchanged ({len(known)} known)")
        context.log.info(f"sessions: adding {new or 'none'}, removing {gone or 'none'}")
        requests = [SESSIONS.build_add_request(new)] if new else []
        requests += [SESSIONS.build_delete_request(gone)] if gone else []
        return dg.SensorResult(dynamic_partitions_requests=requests)

    return new_sessions


def build_definitions(root: Path) -> dg.Definitions:
    """Every stage of the DVC project at `root` as an asset, plus the dataset checks and the sensor."""
    graph = read_graph(root)
    records = stage_records()
    assets = [
        stage_asset(s, graph, records[s.name].checks if s.name in records else None)
        for s in graph.stages.values()
    ]
    return dg.Definitions(assets=assets, sensors=[sessions_sensor(graph)])


class DvcProjectComponent(dg.Component, dg.Model, dg.Resolvable):
    """A DVC project's stages as assets.

    In `defs.yaml`: `type: touchwild.pipeline.dagster_dvc.DvcProjectComponent`. `project_dir` is
    relative to the dg project root; the environment variable TOUCHWILD_DVC_ROOT, where set, points
    at another checkout (a temporary copy in tests, say).
    """

    project_dir: str = "."

    def build_defs(self, context: dg.ComponentLoadContext) -> dg.Definitions:
        return build_definitions(Path(os.environ.get(ROOT_ENV) or context.project_root / self.project_dir))
