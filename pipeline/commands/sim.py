"""`touchwild sim record`: generate the simulated raw sessions of params.yaml's `sim:` section."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import click


@click.group()
def sim() -> None:
    """Simulated sessions in the raw format, with ground truth beside them."""


@sim.command()
@click.option("--params", "params_path", default="params.yaml", show_default=True,
              type=click.Path(dir_okay=False, path_type=Path), help="params file with a `sim:` section")
@click.option("--out", "out_dir", default="data/raw/sim", show_default=True,
              type=click.Path(file_okay=False, path_type=Path), help="raw root to write the sessions into")
@click.option("--workers", type=int, help="processes (default: sim.workers)")
def record(params_path: Path, out_dir: Path, workers: int | None) -> None:
    """Generate the planned sessions; unchanged ones are kept, unplanned generated ones removed."""
    from tqdm import tqdm

    from touchwild.sim.batch import load_sim_params, remove_session, run_job, stale_sessions

    try:
        params = load_sim_params(params_path)
    except (FileNotFoundError, KeyError, ValueError) as error:
        raise click.ClickException(str(error)) from error
    todo, orphans = stale_sessions(params, out_dir)
    for orphan in orphans:
        remove_session(orphan)
        why = "left by an interrupted run" if orphan.name.startswith(".") else f"no longer in {params_path}"
        click.echo(f"removed {orphan} ({why})")
    click.echo(f"sim: {len(todo)} session(s) to generate in {out_dir}, the others are up to date")
    if not todo:
        return
    failures = []
    with ProcessPoolExecutor(max_workers=min(workers or params.workers, len(todo))) as pool:
        futures = {pool.submit(run_job, params, job, out_dir): job for job in todo}
        for future in tqdm(as_completed(futures), total=len(futures), desc="sim sessions", unit="session"):
            job = futures[future]
            try:
                future.result()
            except Exception as error:  # one broken session must not stop the others
                failures.append(f"{job.session_id}: {type(error).__name__}: {error}")
    if failures:
        raise click.ClickException(f"{len(failures)} session(s) failed:\n" + "\n".join(failures))
