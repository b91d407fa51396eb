"""Record a simulated session in the raw format, with `ground_truth/` beside it.

The recorder owns time. It lays out the session (pre-roll, demos, gaps), draws the clocks,
then walks each demo's events in true-time order: a video frame (mid-exposure) or a pad sample.
Frames are rendered, given the QR lead-in and streamed to the MP4; pad samples get ADC noise
and are streamed to the CSVs (dropped ones are not written). Each video is its lead-in (the QR
screen, then a still settle: the source held at its start, time 0) followed by the demo's
`duration_s`, so the task starts once the code is gone, as a demonstrator would start it. Pads
stream between demos too, reading the next demo's start state (after the last demo: its end
state). The whole folder appears at once (atomic rename).
"""

from __future__ import annotations

import dataclasses
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from touchwild.formats import ground_truth as gt
from touchwild.formats.atomic import atomic_dir
from touchwild.formats.pads import ADC_MAX, PAD_SHAPE
from touchwild.formats.qr_payload import encode_payload
from touchwild.formats.session import PAD_FILES, TRAJECTORY_FILE, SessionMeta, write_session_meta
from touchwild.formats.tactile_csv import TACTILE_HEADER, format_tactile_row
from touchwild.formats.trajectory import TRAJECTORY_COLUMNS, write_trajectory
from touchwild.formats.video import VideoWriter
from touchwild.sim.clocks import (
    NS_PER_S,
    ClockConfig,
    PadSchedule,
    QrSchedule,
    SessionClocks,
    draw_clocks,
    pad_schedule,
)
from touchwild.sim.qr_screen import LeadIn, LeadInConfig
from touchwild.sim.source import DemoSource, DemoSpec, SourceFactory

EPOCH_NS = 1_767_225_600 * NS_PER_S  # 2026-01-01T00:00:00Z; sessions start within a year after
SIDES = ("left", "right")
SLAM_TRACKING, SLAM_LOST = 2, 1


@dataclass(frozen=True)
class RecorderConfig:
    clocks: ClockConfig = ClockConfig()
    lead_in: LeadInConfig = LeadInConfig()
    preroll_s: float = 1.0  # pads stream before the first video
    gap_s_range: tuple[float, float] = (2.0, 4.0)  # between videos
    postroll_s: float = 1.0
    adc_noise_counts: float = 1.5  # std of pad read noise
    no_qr_demos: tuple[int, ...] = field(default=())  # demo indices recorded without a QR screen


@dataclass(frozen=True)
class _DemoPlan:
    demo_id: str
    spec: DemoSpec
    frame_ns: np.ndarray  # (F,) int64 mid-exposure host times
    lead_in: LeadIn

    def task_time_s(self, host_ns: int) -> float:
        """The source's time at host time `host_ns`: 0 through the lead-in, then the video's clock,
        held at the demo's end."""
        t_s = (int(host_ns) - self.start_ns) / NS_PER_S - self.lead_in.task_start_s
        return min(max(t_s, 0.0), self.spec.duration_s)

    @property
    def start_ns(self) -> int:
        return int(self.frame_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.frame_ns[-1])


class _PadWriter:
    """Streams one pad's received samples to its CSV; keeps the truth rows."""

    def __init__(self, path: Path, schedule: PadSchedule, noise_counts: float, rng: np.random.Generator):
        self.schedule, self.noise, self.rng = schedule, noise_counts, rng
        self.file = path.open("w", newline="")
        self.file.write(",".join(TACTILE_HEADER) + "\n")
        self.next = 0  # next sample index
        self.csv_row = np.full(len(schedule.sample_ns), -1, np.int64)
        self.true_counts = np.zeros((len(schedule.sample_ns), *PAD_SHAPE), np.uint16)
        self.rows = 0

    def sample(self, counts: np.ndarray) -> None:
        """Sample `next` reads (12, 32) noise-free `counts`."""
        i, s = self.next, self.schedule
        self.true_counts[i] = counts
        if not s.dropped[i]:
            noisy = np.clip(
                np.rint(counts + self.rng.normal(0.0, self.noise, counts.shape)), 0, ADC_MAX
            ).astype(np.int64)
            self.file.write(format_tactile_row(s.arrival_ns[i], s.device_time_us[i], s.seq[i], noisy))
            self.csv_row[i] = self.rows
            self.rows += 1
        self.next += 1

    def truth(self) -> dict:
        s = self.schedule
        return {
            "csv_row": self.csv_row,
            "seq": s.seq,
            "device_time_us": s.device_time_us,
            "boot": s.boot,
            "sample_ns": s.sample_ns,
            "arrival_ns": s.arrival_ns,
            "true_counts": self.true_counts,
        }


def _plan(
    meta: SessionMeta,
    specs: list[DemoSpec],
    lead_ins: list[LeadIn],
    config: RecorderConfig,
    rng: np.random.Generator,
):
    """Session start, demo plans and end (host ns), with the clocks drawn."""
    start = EPOCH_NS + int(rng.integers(0, 365 * 86_400)) * NS_PER_S + int(rng.integers(0, NS_PER_S))
    sensor_ids = (meta.sensors.left, meta.sensors.right)
    fps = config.clocks.camera.fps
    if min(spec.duration_s for spec in specs) * fps < 2:
        raise ValueError(
            f"demo durations {[s.duration_s for s in specs]} s: each needs at least 2 video frames"
        )
    n_frames = [
        int(np.floor((lead_in.task_start_s + spec.duration_s) * fps))
        for spec, lead_in in zip(specs, lead_ins)
    ]
    gaps_s = rng.uniform(*config.gap_s_range, len(specs))  # (D,) the last one is unused
    total_s = config.preroll_s + sum(n / fps for n in n_frames) + gaps_s[:-1].sum() + config.postroll_s
    clocks = draw_clocks(config.clocks, start, start + int(total_s * NS_PER_S), rng)
    plans, t = [], start + int(config.preroll_s * NS_PER_S)
    for index, (spec, n, lead_in) in enumerate(zip(specs, n_frames, lead_ins)):
        frame_ns = clocks.camera.frame_host_ns(t, n)
        spec = dataclasses.replace(spec, sensor_ids=sensor_ids)
        plans.append(_DemoPlan(f"demo_{index:02d}", spec, frame_ns, lead_in))
        t = int(frame_ns[-1]) + int(gaps_s[index] * NS_PER_S)
    end = plans[-1].end_ns + int(config.postroll_s * NS_PER_S)
    return start, plans, end, clocks


def _record_demo(
    session_dir: Path,
    plan: _DemoPlan,
    source: DemoSource,
    pads: dict[str, _PadWriter],
    qr: QrSchedule,
    clocks: SessionClocks,
    truth: dict[str, list],
) -> None:
    """Walk one demo's frames and the pad samples up to its last frame, in true-time order."""
    camera = clocks.camera
    screen = None
    exp_start, exp_end = camera.exposure_ns(plan.frame_ns)
    with ExitStack() as stack:
        writer = None
        for k, host_ns in enumerate(plan.frame_ns):
            _sample_pads(pads, source, plan, int(host_ns))
            t_s = (int(host_ns) - plan.start_ns) / NS_PER_S  # video time
            source.advance(plan.task_time_s(host_ns))
            image = source.render()  # (H, W, 3) uint8
            if k == 0:
                screen = plan.lead_in.screen((image.shape[1], image.shape[0]))
            lit = [
                (j, int(qr.drawn_ns[j]), share)
                for j, share in qr.lit_during(int(exp_start[k]), int(exp_end[k]))
            ]
            shown, in_view = screen.code_visibility(t_s) if screen is not None else (False, False)
            if screen is not None:
                image = screen.composite(image, t_s, lit, camera.exposure_ms / 1000)
            if writer is None:
                size_wh = (image.shape[1], image.shape[0])
                writer = stack.enter_context(
                    VideoWriter(session_dir / f"{plan.demo_id}.MP4", camera.fps, size_wh)
                )
            writer.write(image)
            shown = lit if shown else []
            pose = source.pose()
            truth["frames"].append(
                (
                    plan.demo_id,
                    k,
                    k / camera.fps,
                    int(host_ns),
                    int(exp_start[k]),
                    int(exp_end[k]),
                    in_view,
                    *_payload_and_share(shown, 0),
                    *_payload_and_share(shown, 1),
                )
            )
            tracking = screen is None or screen.corners(t_s) is None
            truth["trajectory"].append(
                (
                    plan.demo_id,
                    k,
                    k / camera.fps,
                    SLAM_TRACKING if tracking else SLAM_LOST,
                    not tracking,
                    k % 10 == 0,
                    *pose.tolist(),
                    source.gripper_width(),
                )
            )
            truth["state"].append(
                {"demo_id": plan.demo_id, "frame_index": k, "host_time_ns": int(host_ns), **source.state()}
            )


def _payload_and_share(lit: list[tuple[int, int, float]], rank: int) -> tuple[str, float]:
    return (encode_payload(lit[rank][1]), float(lit[rank][2])) if len(lit) > rank else ("", 0.0)


def _sample_pads(pads: dict[str, _PadWriter], source: DemoSource, plan: _DemoPlan, until_ns: int) -> None:
    """Take every pad sample due before `until_ns`, in time order, advancing the source to each."""
    while True:
        due = [
            (p.schedule.sample_ns[p.next], side)
            for side, p in pads.items()
            if p.next < len(p.schedule.sample_ns)
        ]
        due = [d for d in due if d[0] < until_ns]
        if not due:
            return
        sample_ns, side = min(due)
        source.advance(plan.task_time_s(sample_ns))
        pads[side].sample(source.tactile_counts()[SIDES.index(side)])  # (12, 32)


def record_session(
    out_dir: Path,
    meta: SessionMeta,
    demo_specs: list[DemoSpec],
    source_factory: SourceFactory,
    config: RecorderConfig = RecorderConfig(),
    seed: int = 0,
    extra_truth: dict | None = None,
) -> Path:
    """Write `out_dir/<session_id>/` (raw format + ground_truth/) and return its path.

    `extra_truth`: more keys for ground_truth/truth.yaml (e.g. the batch's cache fingerprint).
    """
    if not demo_specs:
        raise ValueError("record_session needs at least one DemoSpec")
    rng = np.random.default_rng([seed, 0])
    lead_ins = [
        config.lead_in.draw(np.random.default_rng([seed, 4, i]), with_screen=i not in config.no_qr_demos)
        for i in range(len(demo_specs))
    ]
    start, plans, end, clocks = _plan(meta, demo_specs, lead_ins, config, rng)
    qr = clocks.display.schedule(start - NS_PER_S, end, np.random.default_rng([seed, 1]))
    target = Path(out_dir) / meta.session_id
    with atomic_dir(target) as tmp:
        pads = {
            side: _PadWriter(
                tmp / PAD_FILES[side],
                pad_schedule(clocks.pads[side], start, end, np.random.default_rng([seed, 2, i])),
                config.adc_noise_counts,
                np.random.default_rng([seed, 3, i]),
            )
            for i, side in enumerate(SIDES)
        }
        truth: dict[str, list] = {"frames": [], "trajectory": [], "state": []}
        source = None
        try:
            for plan in plans:
                source = source_factory(plan.spec)
                _record_demo(tmp, plan, source, pads, qr, clocks, truth)
            _sample_pads(pads, source, plans[-1], end + 1)  # post-roll: the last demo's final state
        finally:
            for pad in pads.values():
                pad.file.close()
        _write_outputs(tmp, meta, plans, clocks, qr, pads, truth, seed, config, extra_truth or {})
    return target


def _write_outputs(
    tmp: Path,
    meta: SessionMeta,
    plans: list[_DemoPlan],
    clocks: SessionClocks,
    qr: QrSchedule,
    pads: dict[str, _PadWriter],
    truth: dict[str, list],
    seed: int,
    config: RecorderConfig,
    extra_truth: dict,
) -> None:
    """Trajectory, ground truth, then session.yaml last: a folder left half-written by a kill
    has no session.yaml, so no reader takes it for a session."""
    traj_columns = list(zip(*truth["trajectory"]))
    write_trajectory(tmp / TRAJECTORY_FILE, pa.table(dict(zip(TRAJECTORY_COLUMNS, traj_columns))))
    gt_dir = gt.ground_truth_dir(tmp)
    gt.write_frames(gt_dir, dict(zip(gt.FRAMES_SCHEMA.names, map(list, zip(*truth["frames"])))))
    gt.write_codes(
        gt_dir,
        {
            "code_index": np.arange(len(qr.drawn_ns)),
            "payload": [encode_payload(d) for d in qr.drawn_ns],
            "drawn_ns": qr.drawn_ns,
            "lit_ns": qr.lit_ns,
            "unlit_ns": qr.unlit_ns,
        },
    )
    for side, pad in pads.items():
        gt.write_pad(gt_dir, side, pad.truth())
    gt.write_state(gt_dir, truth["state"])
    gt.write_truth_meta(
        gt_dir,
        {
            "session_id": meta.session_id,
            "seed": seed,
            "camera": dataclasses.asdict(clocks.camera),
            "display": {**dataclasses.asdict(clocks.display), "mean_delay_ms": clocks.display.mean_delay_ms},
            "pads": {
                side: {
                    "sensor_id": sid,
                    "drift_ppm": clocks.pads[side].drift_ppm,
                    "device_offset_us": clocks.pads[side].device_offset_us,
                    "reset_ns": clocks.pads[side].reset_ns,
                    "received": pads[side].rows,
                    "dropped": int(pads[side].schedule.dropped.sum()),
                }
                for side, sid in zip(SIDES, (meta.sensors.left, meta.sensors.right))
            },
            "demos": [
                {
                    "demo_id": p.demo_id,
                    "task": p.spec.task,
                    "environment": p.spec.environment,
                    "seed": p.spec.seed,
                    "video_start_ns": p.start_ns,
                    "frames": len(p.frame_ns),
                    "qr_lead_in": i not in config.no_qr_demos,
                    "task_start_s": round(p.lead_in.task_start_s, 6),
                }
                for i, p in enumerate(plans)
            ],
            **extra_truth,
        },
    )
    overrides = {p.demo_id: p.spec.task for p in plans if p.spec.task != meta.task}
    meta = meta.model_copy(
        update={
            "qr_display_latency_ms": round(clocks.display.mean_delay_ms, 3),
            "demo_tasks": {**meta.demo_tasks, **overrides},
        }
    )
    write_session_meta(meta, tmp)
