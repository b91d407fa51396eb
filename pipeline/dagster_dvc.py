"""Dagster assets built from DVC's stage graph, as dagster-dbt builds them from a dbt manifest.

One asset per `dvc.yaml` stage, upstream edges from DVC's deps and outs, a dynamic partition per
session for stages whose `meta` says `partitioned_by: session`. Materializing an asset (or any
set of its partitions) runs `dvc repro --single-item <stage>`, so dvc.lock, the DVC cache and
MLflow stay true; the stage's per-session cache makes that cost only the new sessions' work, so a
partition's output is by construction what `dvc repro` writes. All stages share one pool ("dvc"),
since DVC runs one stage per repository at a time; lock contention with other DVC processes is
retried (see dvc_run). The dataset checks run in the same step, right after the stage.
"""

import os
from pathlib import Path

import dagster as dg

from touchwild.pipeline import stage_outputs
from touchwild.pipeline.dvc_graph import DvcGraph, DvcStage, read_graph, rel_posix, session_ids
from touchwild.pipeline.dvc_run import repro_stage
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


def _sessions_md(stage: DvcStage, sessions: list[str]) -> dg.MetadataValue:
    """One row per session of a multi-partition run: what its `_done.json` recorded."""
    rows = {sid: stage_outputs.session_metrics(stage, sid) for sid in sessions}
    keys = sorted({k for metrics in rows.values() for k in metrics})[:12]
    lines = ["| session | " + " | ".join(keys) + " |", "|" + " --- |" * (len(keys) + 1)]
    lines += [f"| {sid} | " + " | ".join(str(m.get(k, "")) for k in keys) + " |" for sid, m in rows.items()]
    return dg.MetadataValue.md("\n".join(lines))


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


def materialization_metadata(stage: DvcStage, sessions: list[str], root: Path, run) -> dict:
    """Metrics, row counts, MLflow link and figure previews of one finished stage run."""
    metadata: dict = {"dvc/attempts": run.attempts, "dvc/duration_s": round(run.duration_s, 2)}
    metrics = stage_outputs.metrics_for(stage, sessions)
    if len(sessions) == 1:
        metrics.update(
            {f"session.{k}": v for k, v in stage_outputs.session_metrics(stage, sessions[0]).items()}
        )
    for key, value in list(metrics.items())[:MAX_METRICS]:
        metadata[f"metrics/{key}"] = _scalar(value)
    if len(sessions) > 1:
        metadata["metrics/sessions"] = _sessions_md(stage, sessions)
    counts = stage_outputs.row_counts(list(stage.data_outs), set(sessions) if sessions else None)
    for table, rows in counts.items():
        metadata[f"rows/{table}"] = rows
    if counts:
        metadata["dagster/row_count"] = counts.get("samples", sum(counts.values()))
    link = stage_outputs.mlflow_run_link(root, stage.name)
    if link:
        metadata["mlflow_run"] = dg.MetadataValue.url(link)
    text = stage_outputs.preview(stage)
    if text:
        metadata["preview"] = dg.MetadataValue.md(text)
    session_figures = [f for sid in sessions for f in stage_outputs.figures(stage, sid)]
    shown = session_figures or stage_outputs.figures(stage)
    if shown:
        metadata["figures"] = _figures_md(shown, root)
    return metadata


def check_results(stage: DvcStage, checks: AssetChecks, sessions: list[str], params_file: Path):
    """The stage record's checks on what this run wrote (only its sessions' rows where partitioned)."""
    outcomes = checks.run(list(stage.data_outs), set(sessions) if sessions else None, params_file)
    for name, outcome in outcomes.items():
        yield dg.AssetCheckResult(
            check_name=name,
            passed=outcome.passed,
            description=outcome.description,
            severity=SEVERITY[checks.specs[name][1]],
            metadata={
                **outcome.stats,
                "sessions": ", ".join(sessions) or "all",
                "failures": dg.MetadataValue.md("\n".join(f"- {f}" for f in outcome.failures) or "none"),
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
        yield dg.MaterializeResult(metadata=materialization_metadata(stage, sessions, graph.root, run))
        if checks:
            yield from check_results(stage, checks, sessions, graph.root / "params.yaml")

    return _materialize


def sessions_sensor(graph: DvcGraph) -> dg.SensorDefinition:
    """Adds a `sessions` partition for each new session folder under the per-session stages' roots."""

    @dg.sensor(
        name="new_sessions", minimum_interval_seconds=15, default_status=dg.DefaultSensorStatus.RUNNING
    )
    def new_sessions(context: dg.SensorEvaluationContext):
        known = set(context.instance.get_dynamic_partitions(SESSIONS.name))
        new = sorted(session_ids(graph) - known)
        if not new:
            return dg.SkipReason(f"no new session folders ({len(known)} known)")
        context.log.info(f"adding {len(new)} session partition(s): {', '.join(new)}")
        return dg.SensorResult(dynamic_partitions_requests=[SESSIONS.build_add_request(new)])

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
