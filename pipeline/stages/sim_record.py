"""sim_record stage: the simulated raw sessions of the `sim:` section (docs/sim_sessions.md).

Writes `<out>/<session>/` in the raw session format with `ground_truth/` beside it. Sessions whose
plan and generator code are unchanged are kept; planned-away ones and leftovers of an interrupted
run are removed. One process per session.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed

import click

from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.sim.batch import SimParams


def main(run: StageRun) -> None:
    from tqdm import tqdm

    from touchwild.sim.batch import remove_session, run_job, stale_sessions

    params: SimParams = run.params
    todo, orphans = stale_sessions(params, run.out)
    for orphan in orphans:
        remove_session(orphan)
        why = (
            "left by an interrupted run" if orphan.name.startswith(".") else f"no longer in {run.params_file}"
        )
        click.echo(f"removed {orphan} ({why})")
    click.echo(f"sim: {len(todo)} session(s) to generate in {run.out}, the others are up to date")
    if not todo:
        return
    failures = []
    with ProcessPoolExecutor(max_workers=min(params.workers, len(todo))) as pool:
        futures = {pool.submit(run_job, params, job, run.out): job for job in todo}
        for future in tqdm(as_completed(futures), total=len(futures), desc="sim sessions", unit="session"):
            job = futures[future]
            try:
                future.result()
            except Exception as error:  # one broken session must not stop the others
                failures.append(f"{job.session_id}: {type(error).__name__}: {error}")
    if failures:
        raise click.ClickException(f"{len(failures)} session(s) failed:\n" + "\n".join(failures))


STAGE = Stage(
    name="sim_record",
    help="Generate the simulated raw sessions of the `sim:` section (unchanged ones are kept).",
    main=main,
    params=SimParams,
    section="sim",
    code=("touchwild.sim", "touchwild.formats"),
)
