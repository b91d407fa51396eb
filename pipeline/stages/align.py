"""align stage: both pads on the host clock, and each demo's (video frame, left, right) pairs.

Reads the raw session (session.yaml, tactile CSVs) and qr_decode's clock fits; writes
`<out>/<session>/pads.json` (pad clock fits, drops, resets, and what reading the CSVs removed),
`<out>/<session>/<demo>.pairs.parquet` and `quarantine.json` (the figures are sync_report's).
A missing or unreadable pad file or a broken session.yaml quarantines the whole session; a
demo without a clock fit is skipped (qr_decode already quarantined it) or quarantined here.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import click
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import Field

from touchwild.formats.atomic import atomic_path, atomic_write_text
from touchwild.formats.params import Params
from touchwild.formats.quarantine import QuarantineEntry, read_quarantine, whole_session, write_quarantine
from touchwild.formats.session import (
    PAD_FILES,
    SESSION_FILE,
    SessionFormatError,
    demo_videos,
    read_session_meta,
)
from touchwild.formats.stage_files import CLOCK_SUFFIX, PADS_FILE, PAIRS_SCHEMA, PAIRS_SUFFIX
from touchwild.formats.tactile_csv import TactileFormatError, TactileLog, TactileReadReport, read_tactile_csv
from touchwild.pipeline.session_cache import (
    StageReport,
    cache_key,
    demo_rows,
    fingerprint,
    run_sessions,
    session_totals,
)
from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.pipeline.sync.pad_clock import PadClockFit, PadClockParams, fit_pad_clock
from touchwild.pipeline.sync.pairing import PairingParams, Pairs, pair_frames
from touchwild.pipeline.sync.video_clock import clock_host_time_ns

_FIGURE_POINTS = 1500


class AlignParams(Params):
    """The `align:` section of params.yaml (docs/sync.md)."""

    pad_clock: PadClockParams = PadClockParams()
    pairing: PairingParams = PairingParams()
    workers: int = Field(0, ge=0, le=1024)  # processes; 0: one per core


def frame_host_times(clock: dict) -> np.ndarray:
    """(F,) int64 host time of every frame the container claims, from a clock.json (constant rate)."""
    times_s = np.arange(int(clock["frame_count"]), dtype=np.float64) / float(clock["fps"])
    return clock_host_time_ns(clock["offset_ns"], clock["drift_ppm"], times_s)


def write_pairs(path: Path, pairs: Pairs) -> None:
    table = pa.table({name: getattr(pairs, name) for name in PAIRS_SCHEMA.names}, schema=PAIRS_SCHEMA)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def pad_record(log: TactileLog, fit: PadClockFit) -> dict:
    """pads.json entry of one pad: clock fit, drops, resets, read report, and a sample for figures."""
    step = max(1, len(log) // _FIGURE_POINTS)
    summary = fit.summary()
    return {
        **summary,
        "residual_median_ms": summary["latency_ms_median"],
        "residual_p99_ms": summary["latency_ms_p99"],
        "read_report": {**asdict(log.report), "rows_removed": log.report.rows_removed},
        "figure": {
            "host_ns": log.host_time_ns[::step].tolist(),
            "latency_ms": fit.latency_ms[::step].round(3).tolist(),
        },
    }


class AlignWork:
    """The stage's per-session work (a plain session_cache.SessionWork)."""

    def __init__(self, qr_dir: Path, params: AlignParams):
        self.qr_dir = Path(qr_dir)
        self.params = params

    def __call__(self, session_dir: Path, tmp: Path) -> dict:
        session_dir, tmp = Path(session_dir), Path(tmp)
        clocks = self._clocks(session_dir)
        skipped = {
            d for d, c in clocks.items() if c is not None and c.get("status") != "ok"
        } | self._qr_quarantined(session_dir)
        try:
            read_session_meta(session_dir)
            logs = {side: read_tactile_csv(session_dir / name) for side, name in PAD_FILES.items()}
        except (SessionFormatError, TactileFormatError) as error:
            path = session_dir / (SESSION_FILE if isinstance(error, SessionFormatError) else "")
            write_quarantine(tmp, whole_session(session_dir, STAGE.name, path, str(error), skip=skipped))
            return {"session_quarantined": True, "reason": str(error), "demos": 0}
        fits = {side: fit_pad_clock(log, side, self.params.pad_clock) for side, log in logs.items()}
        times = {side: fit.sample_time_ns for side, fit in fits.items()}
        pads = {side: pad_record(logs[side], fits[side]) for side in PAD_FILES}
        atomic_write_text(tmp / PADS_FILE, json.dumps(pads, indent=1) + "\n")
        entries, per_demo = [], {}
        for demo_id, clock in sorted(clocks.items()):
            if demo_id in skipped:
                continue
            video = session_dir / next(v.name for v in demo_videos(session_dir) if v.stem == demo_id)
            reason, metrics = self._demo(session_dir.name, demo_id, clock, times, logs, tmp)
            if reason is not None:
                entries.append(QuarantineEntry(demo_id, STAGE.name, str(video), reason))
            else:
                per_demo[demo_id] = metrics
        write_quarantine(tmp, entries)
        return {
            "session_quarantined": False,
            "demos": len(per_demo),
            "quarantined": len(entries),
            "skipped_by_qr_decode": len(skipped),
            "per_demo": per_demo,
            "pads": {
                side: {k: pads[side][k] for k in ("drops", "resets", "spikes", "residual_p99_ms")}
                | {"rows_removed": pads[side]["read_report"]["rows_removed"]}
                for side in PAD_FILES
            },
        }

    def _qr_quarantined(self, session_dir: Path) -> set[str]:
        """Demos qr_decode already quarantined (listed once, by the stage that found the problem)."""
        try:
            entries = read_quarantine(self.qr_dir / session_dir.name)
        except (OSError, ValueError):
            return set()
        return {e.demo_id for e in entries}

    def _clocks(self, session_dir: Path) -> dict[str, dict | None]:
        out = {}
        for video in demo_videos(session_dir):
            path = self.qr_dir / session_dir.name / f"{video.stem}{CLOCK_SUFFIX}"
            try:
                out[video.stem] = json.loads(path.read_text())
            except (OSError, ValueError):
                out[video.stem] = None
        return out

    def _demo(
        self, session_id: str, demo_id: str, clock: dict | None, times: dict, logs: dict, tmp: Path
    ) -> tuple[str | None, dict]:
        if clock is None:
            return (
                f"no {demo_id}{CLOCK_SUFFIX} in {self.qr_dir / session_id}; "
                "run `touchwild stage qr-decode` first",
                {},
            )
        image_ns = frame_host_times(clock)  # (F,)
        if len(image_ns) == 0:
            return f"{clock.get('video')}: qr_decode timed no frame of this video; re-run qr-decode", {}
        for side, t in times.items():
            if not ((t >= image_ns[0]) & (t <= image_ns[-1])).any():
                return no_overlap_reason(side, image_ns, t, logs[side].report), {}
        pairs = pair_frames(image_ns, times["left"], times["right"], self.params.pairing)
        write_pairs(tmp / f"{demo_id}{PAIRS_SUFFIX}", pairs)
        drops = {side: _drops_between(logs[side], times[side], image_ns[0], image_ns[-1]) for side in logs}
        dt = np.abs(np.concatenate([pairs.left_dt_ms, pairs.right_dt_ms]))
        return None, {
            "pairs": len(pairs),
            "gaps": int(pairs.tactile_gap.sum()),
            "dt_ms_median": float(np.median(dt)),
            "dt_ms_max": float(dt.max()),
            "drops_left": drops["left"],
            "drops_right": drops["right"],
            "qr_uncertainty_ms": clock.get("uncertainty_ms"),
            "qr_codes": clock.get("codes_read"),
        }


_CLOCKS_DISAGREE_NS = 10 * 60 * 10**9  # farther apart than a recorder started late or stopped early


def no_overlap_reason(side: str, image_ns: np.ndarray, pad_ns: np.ndarray, read: TactileReadReport) -> str:
    """Why a demo has no frames of pad `side`: how far apart the video (on the QR clock) and the pad
    log (on the recording host's clock, `read` says what reading it kept) are, and which clock or
    log to check."""
    pad_file = read.path
    if len(pad_ns) == 0:
        return (
            f"{pad_file}: no usable rows ({read.rows_in_file} in the file, {read.garbage_rows} garbage, "
            f"{read.out_of_range_rows} out of range); check the pad log and the recorder's capture_log.jsonl"
        )
    video_span = f"{_utc(image_ns[0])} .. {_utc(image_ns[-1])}"
    pad_span = f"{_utc(pad_ns.min())} .. {_utc(pad_ns.max())}"
    if image_ns[0] > pad_ns.max():
        apart, order = int(image_ns[0] - pad_ns.max()), "after"
    elif image_ns[-1] < pad_ns.min():
        apart, order = int(pad_ns.min() - image_ns[-1]), "before"
    else:
        return (
            f"no {side} pad frames during the video ({video_span} UTC on the QR clock): {pad_file} "
            f"({pad_span}) has a gap over the whole demo; check capture_log.jsonl for a disconnect"
        )
    where = (
        f"the QR clock puts the video at {video_span} (UTC), {_duration(apart)} {order} {pad_file} "
        f"({pad_span}, the recording host's clock)"
    )
    if apart > _CLOCKS_DISAGREE_NS:
        return (
            f"no {side} pad frames during the video: the two clocks disagree by at least "
            f"{_duration(apart)} (the QR clock is {'ahead' if order == 'after' else 'behind'}): {where}; "
            "check the clock of the device that showed the QR page (its codes carry that clock) against "
            "the recording host's clock (host_time_ns), or whether this video belongs to another session"
        )
    return (
        f"no {side} pad frames during the video: {where}; the pads were not recording during the demo: "
        "check capture_log.jsonl for a late start, an early stop or a disconnect"
    )


def _utc(time_ns) -> str:
    from datetime import UTC, datetime

    return datetime.fromtimestamp(int(time_ns) / 1e9, UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def _duration(ns: int) -> str:
    """'1 d 0 h 00 min 03.250 s', '2 min 05.000 s', '0.250 s'."""
    seconds = ns / 1e9
    days, rest = divmod(seconds, 86400)
    hours, rest = divmod(rest, 3600)
    minutes, secs = divmod(rest, 60)
    if days:
        return f"{int(days)} d {int(hours)} h {int(minutes):02d} min {secs:06.3f} s"
    if hours:
        return f"{int(hours)} h {int(minutes):02d} min {secs:06.3f} s"
    if minutes:
        return f"{int(minutes)} min {secs:06.3f} s"
    return f"{secs:.3f} s"


def _drops_between(log: TactileLog, times: np.ndarray, start_ns: int, end_ns: int) -> int:
    """Frames a pad dropped (seq gaps, resets excluded) between host times start and end."""
    seq = log.seq[(times >= start_ns) & (times <= end_ns)]
    step = np.diff(seq)
    return int((step[step > 1] - 1).sum())


def align_inputs(session_dir: Path, inputs: dict[str, Path]) -> list[Path]:
    """The files align reads for one session: session.yaml, the pad CSVs and qr_decode's clock fits."""
    files = [session_dir / SESSION_FILE] + [
        session_dir / n for n in PAD_FILES.values() if (session_dir / n).is_file()
    ]
    qr_folder = Path(inputs["qr"]) / session_dir.name
    return files + (sorted(qr_folder.glob(f"*{CLOCK_SUFFIX}")) if qr_folder.is_dir() else [])


def run_align(raw: Path, qr: Path, out: Path, params: AlignParams) -> StageReport:
    """Run the stage on every session under `raw`, writing `<out>/<session>/`."""
    jobs = STAGE.session_jobs({"raw": Path(raw), "qr": Path(qr)})
    return run_sessions(
        STAGE.name,
        jobs,
        Path(out),
        cache_key(params, STAGE.code),
        AlignWork(Path(qr), params),
        workers=params.workers or None,
    )


def headline(report: StageReport, rows: list[dict]) -> dict:
    """The stage's metrics file: counts, the paired demos' median and worst frame-to-pad |dt|
    (`rows`: `demo_rows(report)`) and their pad drops."""
    paired = [r for r in rows if "pairs" in r]
    medians = [r["dt_ms_median"] for r in paired]
    return {
        **session_totals(report, ("demos", "quarantined")),
        "dt_ms_median": float(np.median(medians)) if medians else None,
        "dt_ms_max": max((r["dt_ms_max"] for r in paired), default=None),
        "pad_drops": sum(r["drops_left"] + r["drops_right"] for r in paired),
    }


def main(run: StageRun) -> int:
    from touchwild.pipeline.commands.metrics_file import write_metrics, write_rows
    from touchwild.pipeline.tracking import stage_run

    with stage_run(STAGE.name, params={STAGE.name: run.params.model_dump()}) as tracked:
        report = run_align(run.inputs["raw"], run.inputs["qr"], run.out, run.params)
        rows = demo_rows(report)
        result = headline(report, rows)
        sessions = dict(sorted(report.metrics.items()))
        tracked.tag_input("sessions", fingerprint([], dict(sorted(report.fingerprints.items()))))
        tracked.log_metrics(
            {**result, "sessions_computed": len(report.computed), "sessions_cached": len(report.cached)}
        )
        tracked.log_json(
            "pad_fits.json",
            {sid: {"pads": m.get("pads"), "per_demo": m.get("per_demo")} for sid, m in sessions.items()},
        )
    write_metrics(run.metrics, result)
    write_rows(run.plots, rows)
    click.echo(
        f"align: {result['demos']} demos paired, {result['quarantined']} quarantined "
        f"({len(report.computed)} sessions computed, {len(report.cached)} cached) -> {run.out}"
    )
    for sid, m in sessions.items():
        if m.get("session_quarantined"):
            click.echo(f"  {sid}: QUARANTINED: {m.get('reason')}")
        for demo, d in m.get("per_demo", {}).items():
            click.echo(
                f"  {sid}/{demo}: {d['pairs']} pairs, {d['gaps']} gaps, "
                f"|dt| median {d['dt_ms_median']:.1f} ms, "
                f"drops L/R {d['drops_left']}/{d['drops_right']}"
            )
    for sid, error in sorted(report.failed.items()):
        click.echo(f"  session {sid} failed: {error}", err=True)
    return result["quarantined"] + len(report.failed)


STAGE = Stage(
    name="align",
    help="Put both pads on the host clock and pair them with each demo's video frames.",
    main=main,
    inputs=("raw", "qr"),
    params=AlignParams,
    code=("touchwild.pipeline.stages.align", "touchwild.pipeline.sync", "touchwild.formats"),
    session_files=align_inputs,
    plots=True,
    ingest="data",
)
