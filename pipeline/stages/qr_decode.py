"""qr_decode stage: per demo, scan the QR lead-in and fit the camera clock to the host clock.

Writes `<out>/<session>/<demo>.clock.json` (the fit and its quality, or why there is none) and
`<out>/<session>/quarantine.json`. One process per demo; sessions are cached by fingerprint
(session.yaml and the videos). A broken session.yaml quarantines the session's demos.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import click
import numpy as np
from pydantic import Field

from touchwild.formats.atomic import atomic_write_text
from touchwild.formats.params import Params
from touchwild.formats.quarantine import (
    QUARANTINE_FILE,
    QuarantineEntry,
    listing_entries,
    whole_session,
    write_quarantine,
)
from touchwild.formats.session import (
    SESSION_FILE,
    SessionFormatError,
    demo_videos,
    list_session,
    read_session_meta,
)
from touchwild.formats.stage_files import CLOCK_SUFFIX
from touchwild.formats.video import VideoFormatError
from touchwild.pipeline.session_cache import (
    StageReport,
    cache_key,
    demo_rows,
    fingerprint,
    run_sessions,
    session_totals,
)
from touchwild.pipeline.stage_record import Stage, StageRun
from touchwild.pipeline.sync.display_lattice import LatticeParams, fit_lattice, switch_events
from touchwild.pipeline.sync.qr_blend import blend_shares
from touchwild.pipeline.sync.qr_scan import QrScan, QrScanParams, check_tail, scan_lead_in
from touchwild.pipeline.sync.video_clock import (
    ClockFitError,
    VideoClockParams,
    fit_switch_times,
    fit_video_clock,
)


class FitLimits(Params):
    """What a clock fit must meet to be used; beyond them the demo is quarantined (docs/sync.md)."""

    max_uncertainty_ms: float = Field(20.0, gt=0)  # a consistent interval is at most ~a code period wide
    max_crossing_ms: float = Field(17.0, ge=0)  # bounds may cross by a 60 Hz refresh (lit-time quantisation)
    max_rate_error_ppm: float = Field(10_000.0, gt=0)  # codes vs container times; camera clocks: < 100 ppm


class QrDecodeParams(Params):
    """The `qr_decode:` section of params.yaml (docs/sync.md)."""

    scan: QrScanParams = QrScanParams()
    clock: VideoClockParams = VideoClockParams()
    limits: FitLimits = FitLimits()
    lattice: LatticeParams = LatticeParams()
    use_lattice: bool = True  # refine with the display's refresh lattice where blends identify it
    frame_time_tolerance_ms: float = Field(
        2.0, gt=0, le=1000
    )  # container times must be frame_index / fps within this
    workers: int = Field(0, ge=0, le=1024)  # processes; 0: one per core


def decode_demo(video: Path, display_latency_ms: float, params: QrDecodeParams) -> dict:
    """The clock.json content of one demo: status "ok" with the fit, or "quarantined" with a reason."""
    record: dict = {"demo_id": video.stem, "video": video.name, "display_latency_ms": display_latency_ms}
    try:
        scan = scan_lead_in(video, params.scan)
    except VideoFormatError as error:
        return {**record, "status": "quarantined", "reason": f"unreadable video: {error}"}
    record.update(_scan_record(scan))
    reason = _video_problem(video, scan, params)
    if reason is None and not scan.sightings:
        reason = (
            f"no QR clock code in the first {scan.frames_scanned} frames; "
            "record the lead-in with the QR clock "
            "page held before the lens"
            + (f" ({scan.foreign_codes} other QR codes seen)" if scan.foreign_codes else "")
        )
    if reason is None:
        try:
            fit = fit_video_clock(scan.sightings, display_latency_ms, params.clock)
        except ClockFitError as error:
            reason = f"clock fit failed: {error}; the lead-in is too short or the codes too blurred"
    if reason is not None:
        return {**record, "status": "quarantined", "reason": reason}
    fit_fields = asdict(fit)
    codes = fit_fields.pop("codes")
    record = {
        **record,
        "status": "ok",
        "reason": None,
        **fit_fields,
        "method": "interval",
        "residual_median_ms": fit.violation_ms_median,
        "residual_p99_ms": fit.violation_ms_p99,
        "codes": codes,
    }
    problem = fit_problem(record, params.limits)
    if problem is None and params.use_lattice:
        record = _with_lattice(record, scan, fit, display_latency_ms, params)
        problem = fit_problem(record, params.limits)
    return record if problem is None else {**record, "status": "quarantined", "reason": problem}


def fit_problem(record: dict, limits: FitLimits) -> str | None:
    """Why a demo's clock fit (its clock.json record) cannot be trusted, or None: the codes run at
    another rate than the container's times, its bounds contradict each other by more than a
    display's refresh explains, or its uncertainty (the interval's or the method's) is too wide."""
    rate_ppm, crossing_ms = record["code_rate_ppm"], -record["feasible_width_ms"]
    if rate_ppm is not None and abs(rate_ppm) > limits.max_rate_error_ppm:
        ratio = 1.0 + rate_ppm / 1e6
        return (
            f"the QR codes advance {ratio:.3f}x as fast as the video's frame times at its stated "
            f"{record['fps']:.3f} fps (limits.max_rate_error_ppm {limits.max_rate_error_ppm:.0f} ppm): the "
            f"frames were recorded at about {record['fps'] / ratio:.2f} fps; re-mux the video with its "
            "true frame rate"
        )
    if crossing_ms > limits.max_crossing_ms:
        return (
            f"clock fit inconsistent: the codes' bounds on the offset cross by {crossing_ms:.1f} ms "
            f"(limits.max_crossing_ms {limits.max_crossing_ms}), more than a display refresh explains; "
            "the video was re-timed or edited, or the QR page skipped codes: use the camera's file"
        )
    uncertainty_ms = max(record["uncertainty_ms"], abs(record["feasible_width_ms"]) / 2)
    if uncertainty_ms > limits.max_uncertainty_ms:
        return (
            f"clock uncertainty ±{uncertainty_ms:.1f} ms exceeds limits.max_uncertainty_ms "
            f"{limits.max_uncertainty_ms}; record the lead-in again with the QR clock page held steady "
            "before the lens"
        )
    return None


def _with_lattice(record: dict, scan: QrScan, fit, display_latency_ms: float, params: QrDecodeParams) -> dict:
    """Replace the interval centre by the refresh-lattice offset where that is identified and agrees,
    else by the switch-time fit where the blends point to a constant refresh wait (60 Hz) and it agrees."""
    shares = blend_shares(scan.frames, params.clock.code_period_ms)
    frame_period_ms = 1000.0 / scan.fps
    search = fit_lattice(
        shares,
        display_latency_ms,
        fit.drift_ppm,
        frame_period_ms,
        params.clock.code_period_ms,
        params.lattice,
    )
    record["blend_frames"] = sum(
        1 for f in shares if max(f.prev_share, f.next_share) > params.lattice.min_share
    )
    record["constant_wait"] = search.constant_wait
    lattice = search.fit
    if lattice is not None:
        record["lattice"] = asdict(lattice)
        allowed_ms = abs(fit.feasible_width_ms) / 2 + 500.0 / lattice.refresh_hz + 1.0
        if abs(lattice.offset_ns - fit.offset_ns) / 1e6 <= allowed_ms:
            return {
                **record,
                "method": "refresh lattice",
                "interval_offset_ns": fit.offset_ns,
                "offset_ns": lattice.offset_ns,
                "uncertainty_ms": lattice.blend_rms_ms + params.lattice.phase_step_ms / 2,
            }
        record["lattice_rejected"] = (
            f"offset {abs(lattice.offset_ns - fit.offset_ns) / 1e6:.1f} ms from the interval centre"
        )
    if not (params.clock.switch_fit and search.constant_wait):
        return record
    e0 = min(f.encoded_ns for f in shares)
    code, t_ns, k = switch_events(
        shares, e0, 1.0, params.lattice.min_share, params.clock.code_period_ms
    )  # (B,) each
    try:
        switch = fit_switch_times(
            code.astype(np.int64) + e0, t_ns / 1e9, k, display_latency_ms, frame_period_ms, params.clock
        )
    except ClockFitError as error:
        record["switch_fit_skipped"] = str(error)
        return record
    record["switch_fit"] = asdict(switch)
    away_ms = abs(switch.offset_ns - fit.offset_ns) / 1e6
    if (
        away_ms > abs(fit.feasible_width_ms) / 2 + params.clock.switch_max_from_interval_ms
    ):  # disagrees with the bounds
        record["switch_fit_rejected"] = f"offset {away_ms:.1f} ms from the interval centre"
        return record
    return {
        **record,
        "method": "switch times",
        "interval_offset_ns": fit.offset_ns,
        "offset_ns": switch.offset_ns,
        "drift_ppm": switch.drift_ppm,
        "drift_sd_ppm": switch.drift_sd_ppm,
        "uncertainty_ms": switch.uncertainty_ms,
    }


def _scan_record(scan: QrScan) -> dict:
    return {
        "fps": scan.fps,
        "frame_count": scan.frame_count,
        "frame_times": "cfr",
        "frames_scanned": scan.frames_scanned,
        "lead_in_end_frame": scan.lead_in_end_frame,
        "codes_read": len(scan.sightings),
        "decoded_frames": scan.decoded_frames,
        "fallback_decodes": scan.fallback_decodes,
        "foreign_codes": scan.foreign_codes,
        "sightings": [asdict(s) for s in scan.sightings],
    }


def _video_problem(video: Path, scan: QrScan, params: QrDecodeParams) -> str | None:
    """Why the video's frames cannot be timed as frame_index / fps (truncated, variable rate), or None."""
    if scan.error:
        return f"truncated video: {scan.error}; re-copy it from the camera"
    last_s, error = check_tail(video, scan.frame_count)
    if error:
        return f"truncated video: {error}; re-copy it from the camera"
    tol_s = params.frame_time_tolerance_ms / 1000.0
    checks = [(s.first_frame, s.first_time_s) for s in scan.sightings] + [(scan.frame_count - 1, last_s)]
    worst = max(abs(t - i / scan.fps) for i, t in checks)
    if worst > tol_s:
        return (
            f"container timestamps differ from frame_index / fps by {worst * 1000:.1f} ms "
            "(variable frame rate?); "
            "re-encode at a constant frame rate"
        )
    return None


class QrDecodeWork:
    """The stage's per-session work, one unit per demo video (see session_cache.SplitWork)."""

    def __init__(self, params: QrDecodeParams):
        self.params = params

    def units(self, session_dir: Path, tmp: Path) -> list[str]:
        try:
            read_session_meta(session_dir)
        except SessionFormatError as error:
            entries = whole_session(session_dir, STAGE.name, session_dir / SESSION_FILE, str(error))
            write_quarantine(tmp, entries + listing_entries(session_dir, STAGE.name))
            return []
        return [v.name for v in demo_videos(session_dir)]

    def unit(self, session_dir: Path, tmp: Path, unit: str) -> dict:
        meta = read_session_meta(session_dir)
        record = decode_demo(Path(session_dir) / unit, meta.qr_display_latency_ms, self.params)
        atomic_write_text(Path(tmp) / f"{Path(unit).stem}{CLOCK_SUFFIX}", json.dumps(record, indent=1) + "\n")
        return {
            k: record.get(k)
            for k in (
                "status",
                "reason",
                "codes_read",
                "uncertainty_ms",
                "residual_p99_ms",
                "drift_ppm",
                "consistent",
                "method",
                "lead_in_end_frame",
            )
        }

    def finish(self, session_dir: Path, tmp: Path, results: dict[str, dict], errors: dict[str, str]) -> dict:
        listing = list_session(session_dir)
        if (Path(tmp) / QUARANTINE_FILE).is_file():  # written by units(): the whole session
            return {
                "demos": len(listing.demo_ids),
                "quarantined": len(listing.demo_ids),
                "skipped_files": sum(r.kind == "skipped" for r in listing.rejected),
                "session_quarantined": True,
                "per_demo": {},
            }
        entries = [
            QuarantineEntry(Path(u).stem, STAGE.name, str(Path(session_dir) / u), f"qr_decode crashed: {e}")
            for u, e in errors.items()
        ]
        entries += [
            QuarantineEntry(Path(u).stem, STAGE.name, str(Path(session_dir) / u), r["reason"])
            for u, r in results.items()
            if r["status"] != "ok"
        ]
        entries += listing_entries(session_dir, STAGE.name)  # bad or clashing video names, other files
        write_quarantine(tmp, entries)
        per_demo = {Path(u).stem: r for u, r in sorted(results.items())}
        ok = [r for r in per_demo.values() if r["status"] == "ok"]
        return {
            "demos": len(listing.demo_ids),
            "quarantined": sum(e.kind != "skipped" for e in entries),
            "skipped_files": sum(e.kind == "skipped" for e in entries),
            "session_quarantined": False,
            "uncertainty_ms_max": max((r["uncertainty_ms"] for r in ok), default=None),
            "codes_read_min": min((r["codes_read"] for r in ok), default=None),
            "per_demo": per_demo,
        }


def qr_decode_inputs(session_dir: Path) -> list[Path]:
    """session.yaml, the demo videos and the files the listing rejected (its quarantine entries name
    them: adding or removing one must not leave a cached listing)."""
    listing = list_session(session_dir)
    rejected = [r.path for r in listing.rejected if r.path.is_file()]
    return [session_dir / SESSION_FILE, *listing.videos, *rejected]


def run_qr_decode(raw: Path, out: Path, params: QrDecodeParams) -> StageReport:
    """Run the stage on every session under `raw`, writing `<out>/<session>/`."""
    jobs = STAGE.session_jobs({"raw": Path(raw)})
    return run_sessions(
        STAGE.name,
        jobs,
        Path(out),
        cache_key(params, STAGE.code),
        QrDecodeWork(params),
        workers=params.workers or None,
    )


def headline(report: StageReport) -> dict:
    """The stage's metrics file: counts and the widest clock uncertainty of a decoded demo."""
    widest = [
        m["uncertainty_ms_max"] for m in report.metrics.values() if m.get("uncertainty_ms_max") is not None
    ]
    totals = session_totals(report, ("demos", "quarantined", "skipped_files"))
    return {**totals, "uncertainty_ms_max": max(widest, default=None)}


def main(run: StageRun) -> int:
    from touchwild.pipeline.commands.metrics_file import write_metrics, write_rows
    from touchwild.pipeline.tracking import stage_run

    with stage_run(STAGE.name, params={STAGE.name: run.params.model_dump()}) as tracked:
        report = run_qr_decode(run.inputs["raw"], run.out, run.params)
        result = headline(report)
        sessions = dict(sorted(report.metrics.items()))
        tracked.tag_input("sessions", fingerprint([], dict(sorted(report.fingerprints.items()))))
        tracked.log_metrics(
            {**result, "sessions_computed": len(report.computed), "sessions_cached": len(report.cached)}
        )
        tracked.log_metrics(
            {"session": {sid: {k: v for k, v in m.items() if k != "per_demo"} for sid, m in sessions.items()}}
        )
        tracked.log_json("clock_fits.json", {sid: m.get("per_demo", {}) for sid, m in sessions.items()})
    write_metrics(run.metrics, result)
    write_rows(run.plots, demo_rows(report))
    click.echo(
        f"qr_decode: {result['demos']} demos, {result['quarantined']} quarantined "
        f"({len(report.computed)} sessions computed, {len(report.cached)} cached) -> {run.out}"
    )
    for sid, m in sessions.items():
        for demo, d in m.get("per_demo", {}).items():
            line = (
                f"{d['codes_read']} codes, ±{d['uncertainty_ms']:.1f} ms ({d['method']}), "
                f"drift {d['drift_ppm']:.1f} ppm"
                if d["status"] == "ok"
                else f"QUARANTINED: {d['reason']}"
            )
            click.echo(f"  {sid}/{demo}: {line}")
    for sid, error in sorted(report.failed.items()):
        click.echo(f"  session {sid} failed: {error}", err=True)
    return result["quarantined"] + result["skipped_files"] + len(report.failed)


STAGE = Stage(
    name="qr_decode",
    help="Scan each demo's QR lead-in and fit its camera clock to the host clock.",
    main=main,
    inputs=("raw",),
    params=QrDecodeParams,
    code=("touchwild.pipeline.stages.qr_decode", "touchwild.pipeline.sync", "touchwild.formats"),
    session_files=lambda session_dir, inputs: qr_decode_inputs(session_dir),
    plots=True,
    ingest="data",
)
