"""sim_record stage: the simulated raw sessions of the `sim:` section (docs/sim_sessions.md).

`sim_record_downstream` runs the same code on the `sim_downstream:` section (the downstream
tasks' demos for stage 2).

Writes `<out>/<session>/` in the raw session format with `ground_truth/` beside it. Sessions whose
plan and generator code are unchanged are kept; planned-away ones and leftovers of an interrupted
run are removed. One process per session.
"""

from __future__ import annotations

from concurrent.futures import as_completed
from pathlib import Path

import click

from touchwild.pipeline.pools import fresh_process_pool
from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.sim.batch import SimParams


def main(run: StageRun, stage: str = "sim_record") -> None:
    """Record the planned sessions; `stage` names the MLflow run (the stage whose section this is)."""
    from touchwild.pipeline.tracking import stage_run
    from touchwild.sim.batch import plan_jobs

    params: SimParams = run.params
    with stage_run(stage, params={"sim": params.model_dump()}) as tracked:
        generated, failures = _record(params, run)
        planned = len(plan_jobs(params))
        tracked.log_metrics(
            {"sessions_planned": planned, "sessions_generated": generated, "sessions_failed": len(failures)}
        )
        if failures:
            raise click.ClickException(f"{len(failures)} session(s) failed:\n" + "\n".join(failures))


def _record(params: SimParams, run: StageRun) -> tuple[int, list[str]]:
    """Generate the planned sessions not yet up to date; (how many were written, failures)."""
    from tqdm import tqdm

    from touchwild.sim.batch import remove_session, run_job, stale_sessions

    todo, orphans = stale_sessions(params, run.out)
    for orphan in orphans:
        remove_session(orphan)
        why = (
            "left by an interrupted run" if orphan.name.startswith(".") else f"no longer in {run.params_file}"
        )
        click.echo(f"removed {orphan} ({why})")
    click.echo(f"sim: {len(todo)} session(s) to generate in {run.out}, the others are up to date")
    Path(run.out).mkdir(parents=True, exist_ok=True)
    failures: list[str] = []
    if not todo:
        return 0, failures
    with fresh_process_pool(min(params.workers, len(todo))) as pool:
        futures = {pool.submit(run_job, params, job, run.out): job for job in todo}
        for future in tqdm(as_completed(futures), total=len(futures), desc="sim sessions", unit="session"):
            job = futures[future]
            try:
                future.result()
            except Exception as error:  # one broken session must not stop the others
                failures.append(f"{job.session_id}: {type(error).__name__}: {error}")
    return len(todo) - len(failures), failures


STAGE = Stage(
    name="sim_record",
    help="Generate the simulated raw sessions of the `sim:` section (unchanged ones are kept).",
    main=main,
    params=SimParams,
    section="sim",
    code=("touchwild.sim", "touchwild.formats"),
)
