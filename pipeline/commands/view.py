"""`touchwild view`: a dataset episode, or an evaluation's episode replayed, in Rerun, saved as an
.rrd or served to the web viewer."""

from __future__ import annotations

import json
import signal
import sys
import time
from functools import partial
from pathlib import Path
from urllib.parse import quote

import click

from touchwild.pipeline.commands.options import folder_option

HOST = "127.0.0.1"
APPLICATION_ID = "touchwild"
SHOWN_KEYS = 10  # episode keys listed in the error for an unknown one


def open_episode(dataset: Path, episode: str | None):
    """The episode's key, the dataset's rows of `episode` (default: its first), the number of
    episodes and the dataset's folder; a ClickException naming the folder or the episode when
    either is not there."""
    from touchwild.formats.dataset import StaleDatasetError, open_dataset
    from touchwild.formats.schema import SchemaError
    from touchwild.pipeline.view.episode import COLUMNS

    try:
        handle = open_dataset(dataset)
    except (FileNotFoundError, SchemaError, StaleDatasetError) as error:
        raise click.ClickException(f"--dataset {dataset}: {error}") from error
    keys = handle.keys
    if not keys:
        raise click.ClickException(f"--dataset {dataset}: no episodes (see its quarantine table)")
    key = episode or keys[0]
    if key not in keys:
        shown = keys[:SHOWN_KEYS] + ([f"... ({len(keys)} in all)"] if len(keys) > SHOWN_KEYS else [])
        listed = ", ".join(shown)
        raise click.ClickException(f"--episode {key}: not in {handle.root}; its SESSION/DEMO keys: {listed}")
    return key, handle.episode(key, COLUMNS), len(keys), handle.root


def open_evaluation(folder: Path, seed: int | None):
    """The evaluation in `folder`: its name, its rollout job, the seed to replay (default: its first)
    and that episode's row of episodes.parquet; a ClickException naming what is missing."""
    import pyarrow.parquet as pq

    from touchwild.pipeline.evaluate.rollouts import RolloutJob

    try:
        summary = json.loads((folder / "summary.json").read_text())
        rows = pq.read_table(folder / "episodes.parquet").to_pylist()
    except FileNotFoundError as error:
        raise click.ClickException(
            f"--evaluation {folder}: no {Path(error.filename).name} (run `dvc repro evaluate@{folder.name}`)"
        ) from error
    name = summary["evaluation"]
    if "rollout" not in summary:
        raise click.ClickException(
            f"--evaluation {folder}: its summary.json was written before evaluations kept their rollout "
            f"job; run `dvc repro evaluate@{name}` again"
        )
    seeds = summary["seeds"]
    seed = seeds[0] if seed is None else seed
    if seed not in seeds:
        raise click.ClickException(
            f"--seed {seed}: not one of evaluate@{name}'s {len(seeds)} episodes "
            f"(seeds {seeds[0]}..{seeds[-1]})"
        )
    job = RolloutJob.from_dict(summary["rollout"])
    if not job.policy_file.is_file():
        raise click.ClickException(
            f"--evaluation {folder}: its policy {job.policy_file} is not there (run from the folder "
            f"the evaluation ran in, or `dvc repro policy@{summary['policy']}`)"
        )
    return name, job, seed, next(row for row in rows if row["seed"] == seed)


def _dataset_view(dataset: Path, episode: str | None, qr: Path | None):
    from touchwild.pipeline.view.episode import blueprint, log_episode, log_qr_fit, qr_views

    key, rows, n_episodes, root = open_episode(dataset, episode)
    click.echo(f"episode {key}: {rows.num_rows} frames ({n_episodes} episodes; --episode picks one)")
    clock_file = (qr or root.parent / "qr") / f"{key}.clock.json"
    clock = json.loads(clock_file.read_text()) if clock_file.is_file() else None
    why = (
        "not there"
        if clock is None
        else f"status {clock.get('status')}: {clock.get('reason')}"
        if clock.get("status") != "ok"
        else "holds no codes"
        if "codes" not in clock
        else None
    )
    if why is not None:
        click.echo(f"no QR clock fit shown: {clock_file} {why} (--qr DIR names qr_decode's folder)")
        return key, partial(log_episode, rows), blueprint()

    def log(recording) -> None:
        log_episode(rows, recording)
        log_qr_fit(clock, recording)

    return key, log, blueprint(*qr_views())


def _evaluation_view(folder: Path, seed: int | None):
    from touchwild.pipeline.evaluate.rollouts import replay
    from touchwild.pipeline.view.episode import blueprint
    from touchwild.pipeline.view.rollout import log_rollout, rollout_views

    name, job, seed, row = open_evaluation(folder, seed)
    click.echo(f"evaluate@{name}: replaying seed {seed} ({job.task}, {job.policy_file})")
    result = replay(job, seed)

    def outcome(end_reason: str, whole: bool) -> str:
        return f"{end_reason}, Whole Task {'met' if whole else 'not met'}"

    replayed = outcome(result.end_reason, result.stages["Whole Task"])
    click.echo(f"seed {seed}: {replayed} after {result.duration_s:.1f} s, {result.chunks} chunks")
    recorded = outcome(row["end_reason"], row["Whole Task"])
    if (replayed, result.steps) != (recorded, row["steps"]):
        click.echo(
            f"warning: the evaluation recorded {recorded} after {row['steps']} steps: the policy file "
            "or the code has changed since it ran",
            err=True,
        )
    return (
        f"{name}/seed{seed}",
        partial(log_rollout, result, job.env.control_rate_hz),
        blueprint(*rollout_views()),
    )


def serve(recording, layout, web_port: int, grpc_port: int) -> None:
    """Serve `recording` with its `layout` to Rerun's web viewer on 127.0.0.1 until Ctrl-C or SIGTERM."""
    import rerun as rr

    uri = rr.serve_grpc(bind_ip=HOST, grpc_port=grpc_port, default_blueprint=layout, recording=recording)
    rr.serve_web_viewer(bind_ip=HOST, web_port=web_port, open_browser=False, connect_to=uri)
    click.echo(f"Rerun web viewer: http://{HOST}:{web_port}/?url={quote(uri, safe=':/')}  (Ctrl-C stops it)")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        click.echo("stopping")


@click.command("view")
@folder_option("--dataset", "a dataset folder (OUT/dataset/, or OUT holding it)")
@click.option("--episode", default=None, help="SESSION/DEMO key (default: the dataset's first episode)")
@folder_option("--qr", "qr_decode's folder, for the QR clock fit (default: qr/ beside the dataset folder)")
@folder_option("--evaluation", "an evaluation's folder (out/evaluate/<name>): one of its episodes, replayed")
@click.option("--seed", type=int, default=None, help="the evaluation's episode (default: its first seed)")
@click.option(
    "--save",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="write the recording to FILE.rrd (open it later with `rerun FILE.rrd`) instead of serving it",
)
@click.option("--web-port", default=9090, show_default=True, help="the web viewer's port, without --save")
@click.option("--grpc-port", default=9876, show_default=True, help="the recording's port, without --save")
def view(
    dataset: Path | None,
    episode: str | None,
    qr: Path | None,
    evaluation: Path | None,
    seed: int | None,
    save: Path | None,
    web_port: int,
    grpc_port: int,
) -> None:
    """Show a dataset episode (camera, both pads and their force, pose and gripper width, its QR
    clock fit, on the host clock) or an evaluation's episode, replayed from its seed (the same
    streams on the simulation's clock, each chunk as predicted and as run, the stages met and the
    end) in Rerun (docs/view.md)."""
    import rerun as rr

    if (dataset is None) == (evaluation is None):
        raise click.UsageError("give one of --dataset DIR and --evaluation DIR")
    dataset_only = episode is not None or qr is not None
    if (dataset_only and dataset is None) or (seed is not None and evaluation is None):
        raise click.UsageError("--episode and --qr go with --dataset, --seed with --evaluation")
    if dataset is not None:
        recording_id, log, layout = _dataset_view(dataset, episode, qr)
    else:
        recording_id, log, layout = _evaluation_view(evaluation, seed)
    recording = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if save:
        save.parent.mkdir(parents=True, exist_ok=True)
        recording.save(save, default_blueprint=layout)
    log(recording)
    if save:
        recording.flush()
        click.echo(f"wrote {save}")
    else:
        serve(recording, layout, web_port, grpc_port)
