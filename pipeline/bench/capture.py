"""`touchwild bench capture`: host decoder speed and the highest pad rate the link carries.

1. Decoder: frames/s and CPU time per frame (best of 3) of ``FrameDecoder`` on a stream with noise,
   alone and with the CSV row formatting the recorder adds; baseline in the same run: the
   official release's ASCII text frames (16 lines of 32 integers, a short line ends a frame)
   parsed line by line as its ROS2 node does.
2. Link: the highest frame rate one pad gets through at ``--baud`` (8N1): computed
   (baud / 10 / frame bytes) and measured by recording the pad emulator, paced as a UART
   at that baud over a pty, with the real recorder; the ASCII format's computed rate beside it.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import click
import numpy as np

PAPER_RATE_HZ = 23.0


def _binary_stream(frames: np.ndarray, rng: np.random.Generator) -> bytes:
    from touchwild.capture.protocol import encode_frame

    parts = []
    for seq, values in enumerate(frames):
        if seq % 20 == 0:
            parts.append(rng.integers(0, 256, 16, dtype=np.uint8).tobytes())  # 5% of frames: noise burst
        parts.append(encode_frame(0, seq, seq * 43_478, values))
    return b"".join(parts)


def _ascii_frame(values: np.ndarray) -> bytes:
    """The release's text frame: 16 rows (4 unused + 12) of 32 integers, then a short line."""
    rows = np.vstack([np.zeros((4, 32), int), values])  # (16, 32)
    return ("".join(" ".join(map(str, r)) + "\n" for r in rows.tolist()) + "\n").encode()


def _ascii_parse(stream: bytes) -> int:
    frames, rows = 0, []
    for line in stream.decode().split("\n"):
        parts = line.split()
        if len(parts) < 32:  # a short line ends a frame
            if len(rows) == 16:
                np.array(rows[4:], dtype=np.int64)  # (12, 32)
                frames += 1
            rows = []
        else:
            rows.append([int(x) for x in parts])
    return frames


def _timed(fn, *args, repeats: int = 3) -> tuple[float, float, object]:
    """Best (wall s, CPU s) of a few runs, so another process's burst does not count; and the result."""
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = fn(*args)
        best_wall, best_cpu = (
            min(best_wall, time.perf_counter() - wall),
            min(best_cpu, time.process_time() - cpu),
        )
    return best_wall, best_cpu, result


def _decode(stream: bytes, with_rows: bool) -> int:
    from touchwild.capture.decoder import FrameDecoder
    from touchwild.formats.tactile_csv import format_tactile_row

    decoder, n = FrameDecoder(), 0
    for start in range(0, len(stream), 4096):
        for r in decoder.feed(stream[start : start + 4096], start):
            if with_rows:
                format_tactile_row(r.host_time_ns, r.frame.device_time_us, r.frame.seq, r.frame.values)
            n += 1
    return n


def _measure_link(baud: int, seconds: float) -> tuple[float, int, dict]:
    """Record an emulated pad paced at ``baud`` and sending as fast as it can; rows/s received."""
    from touchwild.capture.emulator import EmulatorConfig, PadEmulator
    from touchwild.capture.recorder import RecordConfig, record
    from touchwild.formats.tactile_csv import read_tactile_csv

    with tempfile.TemporaryDirectory() as tmp:
        emulator = PadEmulator(
            EmulatorConfig(rate_hz=0.0, baud=baud, pattern="press", duration_s=seconds + 1.0),
            Path(tmp) / "pad",
        )
        stop = threading.Event()
        thread = threading.Thread(target=emulator.run, args=(stop,))
        thread.start()
        try:
            final = record(
                RecordConfig(
                    Path(tmp) / "s",
                    {"left": str(emulator.link)},
                    duration_s=seconds + 0.5,
                    status_interval_s=0.1,
                ),
                status_stream=None,
            )
        finally:
            stop.set()
            thread.join()
        log = read_tactile_csv(Path(tmp) / "s" / "tactile_left.csv")
    host = log.host_time_ns[5:]  # skip the start-up
    rate = (len(host) - 1) / ((host[-1] - host[0]) * 1e-9) if len(host) > 1 else float("nan")
    return rate, len(log), final["left"]


@click.command()
@click.option("--frames", default=3000, show_default=True, help="frames in the decoder benchmark stream")
@click.option("--baud", default=2_000_000, show_default=True, help="link rate for the rate figures")
@click.option("--seconds", default=3.0, show_default=True, help="length of the emulator link measurement")
def capture(frames: int, baud: int, seconds: float) -> None:
    """Decoder frames/s and CPU per frame; the highest pad rate at --baud, computed and measured."""
    from touchwild.capture.patterns import press
    from touchwild.capture.protocol import FRAME_LEN, WIRE_BITS_PER_BYTE, max_frame_rate_hz

    rng = np.random.default_rng(0)
    values = np.stack([press(i, i / PAPER_RATE_HZ, rng) for i in range(frames)])  # (N, 12, 32)
    binary = _binary_stream(values, rng)
    text = b"".join(_ascii_frame(v) for v in values)
    rows = []
    for name, fn, args, size in [
        ("binary decoder (ours)", _decode, (binary, False), len(binary)),
        ("binary decoder + CSV row", _decode, (binary, True), len(binary)),
        ("ASCII parser (release baseline)", _ascii_parse, (text,), len(text)),
    ]:
        wall, cpu, n = _timed(fn, *args)
        assert n == frames, f"{name} decoded {n} of {frames} frames"
        rows.append((name, n / wall, cpu / n * 1e6, size / n))
    click.echo(
        f"{'decoder':34s} {'frames/s':>10s} {'CPU us/frame':>13s} {'frames/CPU-s':>13s} {'bytes/frame':>12s}"
    )
    for name, fps, cpu_us, bpf in rows:
        click.echo(f"{name:34s} {fps:10.0f} {cpu_us:13.1f} {1e6 / cpu_us:13.0f} {bpf:12.1f}")
    click.echo(
        f"binary decoder vs the ASCII baseline: {rows[2][2] / rows[0][2]:.1f}x less CPU a frame "
        f"({rows[0][1] / rows[2][1]:.1f}x the wall-clock rate; wall figures move with other load)"
    )

    computed = max_frame_rate_hz(baud)
    ascii_rate = baud / (WIRE_BITS_PER_BYTE * rows[2][3])
    measured, n_rows, counters = _measure_link(baud, seconds)
    click.echo(f"\nlink at {baud} baud, 8N1 ({baud // WIRE_BITS_PER_BYTE} bytes/s), {FRAME_LEN}-byte frames:")
    click.echo(
        f"  computed max pad rate        {computed:8.1f} Hz  "
        f"({computed / PAPER_RATE_HZ:.1f}x the paper's 23 Hz)"
    )
    click.echo(
        f"  measured on the emulator     {measured:8.1f} Hz  ({measured / computed:.1%} of computed; "
        f"{n_rows} frames, {counters['drops']} drops, {counters['crc_errors']} CRC errors)"
    )
    click.echo(f"  ASCII format, computed       {ascii_rate:8.1f} Hz  ({rows[2][3]:.0f} bytes a frame)")
