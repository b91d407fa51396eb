"""`touchwild bench ingest`: the whole ingest (qr_decode, align, dataset) against plain OpenCV decoding.

For each demo length, on the same generated videos and in the same run:
- plain decode: every frame read with `cv2.VideoCapture`, one process per video (`--workers`);
- ingest: the stages `touchwild ingest --no-figures` runs (qr-decode, align, dataset), in-process
  (their stages use one process per demo or session), fresh output; the sync-report stage (the
  figures) is left out. MLflow is off unless `--mlflow`. Both contenders read the same videos:
  by default the generated ones re-encoded as H.264 at a camera's size (`--frame-size`, 1920x1440:
  a GoPro's 4:3 1440p; x264 `ultrafast`, which decodes faster than a camera's own H.264 or HEVC
  and so keeps the baseline conservative; `--codec hevc10` for 10-bit HEVC), or with
  `--frame-size native` the procedural source's own 640x480 MPEG-4, so cheap to decode that the
  per-frame work around it weighs twice as much.
Printed per length: frames/s of both and their ratio (target >= 0.5; `cpu ratio` is the same
from CPU seconds, steadier than wall time on a shared machine), peak memory of the whole
process tree (PSS summed over all processes, sampled every 50 ms), and CPU seconds per wall
second (target: both cores busy, >= 1.5 of 2), with each stage's share of the time. Memory
flat in video length: the peak at
the longest length over the shortest (target <= 1.25 while the videos grow `--seconds` fold).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import click
from tqdm import tqdm

RATIO_TARGET = 0.5
MEMORY_GROWTH_TARGET = 1.25
CORES_TARGET = 1.5


@dataclass
class Usage:
    wall_s: float = 0.0
    cpu_s: float = 0.0  # user + system of this process and every child, during the block
    peak_mb: float = 0.0  # largest sum of PSS (proportional set size) over the process tree at one moment
    peak_busy_processes: int = 0  # most processes of the tree on a CPU (state running) at one sample

    @property
    def cores(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s else 0.0


def _cpu_s() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


@contextmanager
def measure(period_s: float = 0.05) -> Iterator[Usage]:
    """Wall time, CPU time and peak memory (PSS summed over all processes) of the enclosed block.

    CPU of children counts once they are reaped (process pools are shut down inside the block).
    """
    import psutil

    usage, stop = Usage(), threading.Event()
    me = psutil.Process()

    def sample() -> None:
        while not stop.is_set():
            total, busy = 0, 0
            for process in [me, *me.children(recursive=True)]:
                try:
                    total += (
                        process.memory_full_info().pss
                    )  # shared pages split between sharers: sums to the truth
                    busy += process.status() == psutil.STATUS_RUNNING
                except psutil.Error:  # exited between listing and reading
                    pass
            usage.peak_mb = max(usage.peak_mb, total / 2**20)
            usage.peak_busy_processes = max(usage.peak_busy_processes, busy)
            stop.wait(period_s)

    sampler = threading.Thread(target=sample, daemon=True)
    cpu0, t0 = _cpu_s(), time.perf_counter()
    sampler.start()
    try:
        yield usage
    finally:
        stop.set()
        sampler.join()
        usage.wall_s, usage.cpu_s = time.perf_counter() - t0, _cpu_s() - cpu0


def decode_all(video: Path) -> int:
    """Read every frame of one video with plain OpenCV; returns the frame count."""
    import cv2

    capture = cv2.VideoCapture(str(video), cv2.CAP_FFMPEG)
    frames = 0
    while capture.read()[0]:
        frames += 1
    capture.release()
    return frames


CODECS = {  # --codec -> (encoder, pixel format, its options): what cameras record, encoded fast
    "h264": ("libx264", "yuv420p", {"preset": "ultrafast", "crf": "20"}),
    "hevc10": (
        "libx265",
        "yuv420p10le",
        {"preset": "ultrafast", "crf": "22", "x265-params": "log-level=error"},
    ),  # GoPro HERO9+
}


def reencode(video: Path, size_wh: tuple[int, int], codec: str = "h264") -> Path:
    """Re-encode one video in place at `size_wh` with a camera's codec, frame for frame
    (same count and times)."""
    import av

    encoder, pixel_format, options = CODECS[codec]
    partial = video.with_name(f".{video.stem}.{codec}.mp4")
    with av.open(str(video)) as source, av.open(str(partial), "w") as target:
        stream = source.streams.video[0]
        rate = stream.guessed_rate
        out = target.add_stream(encoder, rate=rate)
        out.width, out.height, out.pix_fmt = *size_wh, pixel_format
        out.options = dict(options)
        for index, frame in enumerate(source.decode(stream)):
            scaled = frame.reformat(
                width=size_wh[0], height=size_wh[1], format=pixel_format, interpolation="BILINEAR"
            )
            scaled.pts, scaled.time_base = index, 1 / rate
            target.mux(out.encode(scaled))
        target.mux(out.encode())
    partial.replace(video)
    return video


def generate(root: Path, sessions: int, demos: int, duration_s: float, workers: int) -> list[Path]:
    """Simulated sessions (procedural source) with demos of `duration_s`; their videos."""
    from touchwild.formats.session import demo_videos, find_sessions
    from touchwild.sim.batch import SimParams, run_job, stale_sessions

    params = SimParams(
        tasks=["cube_pick"],
        environments=["lab"],
        sessions_per_combination=sessions,
        demos_per_session=demos,
        demo_duration_s=duration_s,
        display_refresh_hz=[144.0],
        workers=workers,
    )
    todo, _ = stale_sessions(params, root)
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo) or 1))) as pool:
        list(pool.map(run_job, [params] * len(todo), todo, [root] * len(todo)))
    return [v for s in find_sessions(root) for v in demo_videos(s)]


@dataclass
class Case:
    seconds: float
    frames: int
    plain: Usage
    ingest: Usage
    stages: dict[str, Usage]
    samples: int
    video: str  # size and codec of the videos both contenders read

    @property
    def ratio(self) -> float:
        return self.plain.wall_s / self.ingest.wall_s


def run_case(
    root: Path,
    seconds: float,
    sessions: int,
    demos: int,
    workers: int,
    params: Path | None,
    frame_size: tuple[int, int] | None = None,
    codec: str = "h264",
) -> Case:
    from touchwild.formats.dataset import open_dataset
    from touchwild.formats.video import probe_video
    from touchwild.pipeline.commands.ingest import stage_commands
    from touchwild.pipeline.commands.stage import stage

    raw = root / (f"raw_{seconds:g}s" + (f"_{frame_size[0]}x{frame_size[1]}_{codec}" if frame_size else ""))
    videos = generate(raw, sessions, demos, seconds, workers)
    if frame_size:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            list(
                tqdm(
                    pool.map(reencode, videos, [frame_size] * len(videos), [codec] * len(videos)),
                    total=len(videos),
                    desc=f"{codec} {frame_size[0]}x{frame_size[1]}",
                    unit="video",
                )
            )
    decode_all(videos[0])  # warm the page cache for both contenders alike
    with measure() as plain, ProcessPoolExecutor(max_workers=workers) as pool:
        frames = sum(pool.map(decode_all, videos))
    out = root / f"out_{seconds:g}s"
    shutil.rmtree(out, ignore_errors=True)
    stages: dict[str, Usage] = {}
    with measure() as ingest:
        for args in stage_commands(
            raw, out, params, figures=False
        ):  # what `touchwild ingest` runs, in-process
            with measure() as stages[args[0]]:
                stage.main(args, prog_name="touchwild stage", standalone_mode=False)
    samples = sum(open_dataset(out / "dataset").episodes["samples"].to_pylist())
    info = probe_video(videos[0])
    return Case(seconds, frames, plain, ingest, stages, samples, f"{info.width}x{info.height} {info.codec}")


def report(cases: list[Case], workers: int) -> dict:
    lines = [
        f"videos: {', '.join(sorted({c.video for c in cases}))}",
        f"{'demo s':>7} {'frames':>7} {'plain fps':>10} {'ingest fps':>11} {'ratio':>6} {'cpu ratio':>9} "
        f"{'plain MB':>9} {'ingest MB':>10} {'plain cores':>12} {'ingest cores':>13}",
    ]
    for c in cases:
        lines.append(
            f"{c.seconds:7g} {c.frames:7d} {c.frames / c.plain.wall_s:10.0f} "
            f"{c.frames / c.ingest.wall_s:11.0f} "
            f"{c.ratio:6.2f} {c.plain.cpu_s / c.ingest.cpu_s:9.2f} {c.plain.peak_mb:9.0f} "
            f"{c.ingest.peak_mb:10.0f} {c.plain.cores:12.2f} {c.ingest.cores:13.2f}"
        )
        lines.append(
            "        stages: "
            + ", ".join(
                f"{name} {u.wall_s:.1f} s ({c.plain.wall_s / u.wall_s:.2f}x plain alone, "
                f"{u.cores:.2f} cores, "
                f"{u.peak_busy_processes} processes running at once, {u.peak_mb:.0f} MB)"
                for name, u in c.stages.items()
            )
        )
    growth = cases[-1].ingest.peak_mb / cases[0].ingest.peak_mb
    longest = cases[-1]
    verdict = {
        "ratio_longest": round(longest.ratio, 3),
        "ratio_ok": longest.ratio >= RATIO_TARGET,
        "memory_growth": round(growth, 3),
        "memory_flat": growth <= MEMORY_GROWTH_TARGET,
        "ingest_cores_longest": round(longest.ingest.cores, 2),
        "cores_ok": longest.ingest.cores >= min(CORES_TARGET, workers - 0.5),
    }
    lines += [
        f"ingest / plain decode at {longest.seconds:g} s demos: {longest.ratio:.2f}x "
        f"(target >= {RATIO_TARGET}): "
        f"{'ok' if verdict['ratio_ok'] else 'BELOW TARGET'}",
        f"peak memory {cases[0].seconds:g} s -> {longest.seconds:g} s demos: x{growth:.2f} "
        f"(target <= {MEMORY_GROWTH_TARGET}): "
        f"{'flat' if verdict['memory_flat'] else 'GROWS'}",
        f"ingest CPU: {longest.ingest.cores:.2f} cores busy of {workers} workers "
        f"(target >= {min(CORES_TARGET, workers - 0.5)}): "
        f"{'ok' if verdict['cores_ok'] else 'BELOW TARGET'}",
    ]
    lines.append(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end "
        "(other jobs on the same cores slow both contenders and cut the cores this run gets)"
    )
    for line in lines:
        click.echo(line)
    return {"cases": [{**asdict(c), "ratio": c.ratio} for c in cases], **verdict}


@click.command("ingest")
@click.option(
    "--seconds",
    "seconds",
    multiple=True,
    type=float,
    default=(8.0, 32.0),
    show_default=True,
    help="demo lengths to compare (repeat the option)",
)
@click.option("--sessions", default=2, show_default=True)
@click.option("--demos", default=2, show_default=True, help="demos per session")
@click.option(
    "--workers", default=2, show_default=True, help="processes for plain decode and for every stage"
)
@click.option(
    "--params",
    "params",
    type=click.Path(path_type=Path, dir_okay=False, exists=True),
    default=None,
    help="params file (default: built-in defaults); `workers` of every stage section is overridden",
)
@click.option(
    "--workdir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="keep sessions and outputs here",
)
@click.option(
    "--frame-size",
    "frame_size",
    default="1920x1440",
    show_default=True,
    metavar="WxH|native",
    help="re-encode the generated videos at this size first "
    "(a GoPro's 4:3 1440p by default; codec: --codec); "
    "native: the generator's 640x480 MPEG-4 as it is",
)
@click.option(
    "--codec",
    type=click.Choice(sorted(CODECS)),
    default="h264",
    show_default=True,
    help="codec of the re-encoded videos (hevc10: 10-bit HEVC, as GoPro HERO9 and later record)",
)
@click.option(
    "--mlflow/--no-mlflow", default=False, show_default=True, help="log MLflow runs during the ingest"
)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False), default=None)
def ingest(seconds, sessions, demos, workers, params, workdir, frame_size, codec, mlflow, json_out) -> None:
    """Throughput, peak memory and CPU use of the whole ingest against plain OpenCV decoding."""
    import yaml

    size_wh = None if frame_size == "native" else _frame_size(frame_size)

    if not mlflow:
        os.environ["TOUCHWILD_MLFLOW"] = "0"
    root = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="bench_ingest_"))
    root.mkdir(parents=True, exist_ok=True)
    data = yaml.safe_load(Path(params).read_text()) if params else {}
    for section in ("qr_decode", "align", "dataset"):
        data.setdefault(section, {})["workers"] = workers
    bench_params = root / "params.yaml"
    bench_params.write_text(yaml.safe_dump(data))
    try:
        cases = [
            run_case(root, s, sessions, demos, workers, bench_params, size_wh, codec) for s in sorted(seconds)
        ]
        result = report(cases, workers)
        if json_out:
            Path(json_out).write_text(json.dumps(result, indent=2))
    finally:
        if workdir is None:
            shutil.rmtree(root, ignore_errors=True)


def _frame_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"{text!r}: give WIDTHxHEIGHT, e.g. 1920x1440, or native") from None
    if width < 64 or height < 64 or width % 2 or height % 2:
        raise click.BadParameter(f"{text!r}: both sides even and at least 64 px (H.264 4:2:0)")
    return width, height
