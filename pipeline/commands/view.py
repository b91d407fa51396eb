"""`touchwild view`: a dataset episode in Rerun, saved as an .rrd or served to the web viewer."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from urllib.parse import quote

import click

HOST = "127.0.0.1"
APPLICATION_ID = "touchwild"
SHOWN_KEYS = 10  # episode keys listed in the error for an unknown one


def open_episode(dataset: Path, episode: str | None):
    """The dataset's rows of `episode` (default: its first) and the episode's key; a ClickException
    naming the folder or the episode when either is not there."""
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
    return key, handle.episode(key, COLUMNS), len(keys)


def serve(recording, web_port: int, grpc_port: int) -> None:
    """Serve `recording` to Rerun's web viewer on 127.0.0.1 until Ctrl-C or SIGTERM."""
    import rerun as rr

    from touchwild.pipeline.view.episode import blueprint

    uri = rr.serve_grpc(bind_ip=HOST, grpc_port=grpc_port, default_blueprint=blueprint(), recording=recording)
    rr.serve_web_viewer(bind_ip=HOST, web_port=web_port, open_browser=False, connect_to=uri)
    click.echo(f"Rerun web viewer: http://{HOST}:{web_port}/?url={quote(uri, safe=':/')}  (Ctrl-C stops it)")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        click.echo("stopping")


@click.command("view")
@click.option(
    "--dataset",
    type=click.Path(path_type=Path, file_okay=False),
    required=True,
    help="a dataset folder (OUT/dataset/, or OUT holding it)",
)
@click.option("--episode", default=None, help="SESSION/DEMO key (default: the dataset's first episode)")
@click.option(
    "--save",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="write the recording to FILE.rrd (open it later with `rerun FILE.rrd`) instead of serving it",
)
@click.option("--web-port", default=9090, show_default=True, help="the web viewer's port, without --save")
@click.option("--grpc-port", default=9876, show_default=True, help="the recording's port, without --save")
def view(dataset: Path, episode: str | None, save: Path | None, web_port: int, grpc_port: int) -> None:
    """Show one dataset episode in Rerun: camera, both pads and their force, pose and gripper width,
    on the host clock's one timeline (docs/view.md)."""
    import rerun as rr

    from touchwild.pipeline.view.episode import blueprint, log_episode

    key, rows, n_episodes = open_episode(dataset, episode)
    recording = rr.RecordingStream(APPLICATION_ID, recording_id=key)
    if save:
        save.parent.mkdir(parents=True, exist_ok=True)
        recording.save(save, default_blueprint=blueprint())
    log_episode(rows, recording)
    click.echo(f"episode {key}: {rows.num_rows} frames ({n_episodes} episodes; --episode picks one)")
    if save:
        recording.flush()
        click.echo(f"wrote {save}")
    else:
        serve(recording, web_port, grpc_port)
