"""`touchwild capture ...`: record pads, start a session, emulate pads, show the QR clock."""

from __future__ import annotations

import json
import signal
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import click


def _stop_on_sigterm() -> None:
    """Make SIGTERM stop like Ctrl-C, so a service manager also gets a clean stop."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


@click.group()
def capture() -> None:
    """The recorder: tactile pads over serial, session.yaml, pad emulator, QR clock page."""


@capture.command()
@click.option("--left", "left_port", help="serial port of the left pad, e.g. /dev/touchwild-pad-left")
@click.option("--right", "right_port", help="serial port of the right pad")
@click.option(
    "--session",
    "session_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="session folder (made by `capture session new`)",
)
@click.option("--baud", default=2_000_000, show_default=True, help="nominal (the pads' USB CDC ignores it)")
@click.option("--duration-s", type=float, help="stop after this long (default: until Ctrl-C)")
@click.option("--no-fsync", is_flag=True, help="skip fsync per batch (faster, not power-cut safe)")
@click.option("--no-pad-id-check", is_flag=True, help="do not warn when a pad's id does not match its side")
def record(left_port, right_port, session_dir, baud, duration_s, no_fsync, no_pad_id_check) -> None:
    """Record tactile_left.csv / tactile_right.csv until Ctrl-C; reconnects replugged pads."""
    from touchwild.capture.csv_appender import CsvAppendError
    from touchwild.capture.recorder import RecordConfig
    from touchwild.capture.recorder import record as run_record

    ports = {side: port for side, port in (("left", left_port), ("right", right_port)) if port}
    if not ports:
        raise click.UsageError("give --left and/or --right serial ports")
    if not (session_dir / "session.yaml").is_file():
        click.echo(
            f"warning: {session_dir}/session.yaml missing; create it with `touchwild capture session new`",
            err=True,
        )
    _stop_on_sigterm()
    config = RecordConfig(
        session_dir,
        ports,
        baud,
        fsync_every_batch=not no_fsync,
        check_pad_ids=not no_pad_id_check,
        duration_s=duration_s,
    )
    try:
        final = run_record(config)
    except (CsvAppendError, RuntimeError, ValueError) as error:
        raise click.ClickException(str(error)) from error
    for side, c in final.items():
        click.echo(
            f"{side}: {c['rows_written']} rows, {c['drops']} dropped, {c['crc_errors']} CRC errors, "
            f"{c['version_errors']} version errors, {c['skipped_bytes']} bytes skipped, "
            f"{c['disconnects']} disconnects"
        )


@capture.group()
def session() -> None:
    """Session folders."""


@session.command("new")
@click.option("--root", default=Path("data/raw"), show_default=True, type=click.Path(path_type=Path))
@click.option("--session-id", help="default: UTC time, e.g. 20260613T141502Z")
@click.option("--task", required=True)
@click.option("--environment", required=True)
@click.option("--gripper", required=True)
@click.option("--left-sensor", required=True, help="id of the pad on the left finger")
@click.option("--right-sensor", required=True, help="id of the pad on the right finger")
@click.option("--qr-display-latency-ms", default=0.0, show_default=True, type=float)
@click.option("--notes", default="")
@click.option("--force", is_flag=True, help="overwrite an existing session.yaml")
def session_new(
    root,
    session_id,
    task,
    environment,
    gripper,
    left_sensor,
    right_sensor,
    qr_display_latency_ms,
    notes,
    force,
) -> None:
    """Create <root>/<session_id>/session.yaml and print the folder."""
    from pydantic import ValidationError

    from touchwild.formats.session import SESSION_FILE, SessionMeta, write_session_meta

    session_id = session_id or datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    options = {"session_id": "--session-id", "gripper": "--gripper", "sensors": "--left/--right-sensor"}
    try:  # validated before anything is made: ids become file names (formats.session.ID_PATTERN)
        meta = SessionMeta(
            session_id=session_id,
            task=task,
            environment=environment,
            gripper=gripper,
            sensors={"left": left_sensor, "right": right_sensor},
            qr_display_latency_ms=qr_display_latency_ms,
            notes=notes,
        )
    except ValidationError as error:
        problems = "; ".join(
            f"{options.get(str(e['loc'][0]), str(e['loc'][0]))}"
            f"{'.' + '.'.join(map(str, e['loc'][1:])) if len(e['loc']) > 1 else ''}: {e['msg']}"
            for e in error.errors()
        )
        raise click.BadParameter(problems) from error
    folder = root / meta.session_id
    if (folder / SESSION_FILE).exists() and not force:
        raise click.ClickException(
            f"{folder / SESSION_FILE} exists; pick another --session-id or pass --force"
        )
    folder.mkdir(parents=True, exist_ok=True)
    write_session_meta(meta, folder)
    click.echo(str(folder))


@capture.command()
@click.option("--left", "left_link", type=click.Path(path_type=Path), help="symlink to create for pad 0")
@click.option("--right", "right_link", type=click.Path(path_type=Path), help="symlink to create for pad 1")
@click.option("--rate-hz", default=23.0, show_default=True, help="0: as fast as --baud allows")
@click.option("--pattern", default="press", show_default=True)
@click.option("--drift-ppm", default=0.0, show_default=True)
@click.option("--start-device-us", default=0, show_default=True, help="e.g. 4293967296 to wrap after 1 s")
@click.option("--baud", default=0, show_default=True, help="pace the bytes as a UART at this rate (0: off)")
@click.option("--noise-prob", default=0.0, show_default=True)
@click.option("--corrupt-prob", default=0.0, show_default=True)
@click.option("--drop-prob", default=0.0, show_default=True)
@click.option("--truncate-prob", default=0.0, show_default=True, help="partial frames")
@click.option("--version-prob", default=0.0, show_default=True, help="frames of protocol version 2")
@click.option("--disconnect-every-s", default=0.0, show_default=True)
@click.option("--disconnect-for-s", default=1.0, show_default=True)
@click.option("--reset-on-reconnect", is_flag=True, help="seq and clock restart after a disconnect")
@click.option("--seed", default=0, show_default=True)
@click.option("--duration-s", type=float, help="default: until Ctrl-C")
@click.option("--summary", type=click.Path(path_type=Path), help="write what was sent (JSON) here at the end")
def emulate(left_link, right_link, summary, seed, **options) -> None:
    """Stream emulated pads on pseudo-terminals, reachable through the given symlinks."""
    from touchwild.capture.emulator import EmulatorConfig, PadEmulator

    links = {side: link for side, link in (("left", left_link), ("right", right_link)) if link}
    if not links:
        raise click.UsageError("give --left and/or --right symlink paths")
    stop = threading.Event()
    try:
        emulators = {
            side: PadEmulator(EmulatorConfig(pad_id=i, seed=seed + i, **options), links[side])
            for i, side in enumerate(("left", "right"))
            if side in links
        }
    except ValueError as error:
        raise click.UsageError(str(error)) from error
    threads = [threading.Thread(target=e.run, args=(stop,), daemon=True) for e in emulators.values()]
    _stop_on_sigterm()
    for thread in threads:
        thread.start()
    for side, e in emulators.items():
        e.linked.wait(5.0)
        click.echo(f"{side}: {e.link} -> {e.link.resolve()}", err=True)
    try:
        while any(t.is_alive() for t in threads):
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    stop.set()
    for thread in threads:
        thread.join()
    counts = {side: vars(e.counts) for side, e in emulators.items()}
    for side, c in counts.items():
        click.echo(f"{side}: " + ", ".join(f"{k} {v}" for k, v in c.items() if k != "good"), err=True)
    if summary:
        from touchwild.formats.atomic import atomic_write_text

        atomic_write_text(summary, json.dumps(counts))


@capture.command("qr-clock")
@click.option("--port", default=8765, show_default=True, help="0 picks a free port")
def qr_clock(port) -> None:
    """Serve the QR clock page on 127.0.0.1 (open the printed URL full screen; Ctrl-C stops)."""
    from touchwild.capture.qr_clock import QrClockServer

    _stop_on_sigterm()
    with QrClockServer(port=port) as server:
        click.echo(server.url, nl=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
