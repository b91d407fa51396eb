"""One replayed evaluation episode as Rerun streams, on the simulation's timeline (`sim_time`, s).

| entity | what | time of each row |
| --- | --- | --- |
| `camera` | what the policy saw (S x S RGB) | each control step |
| `tactile/{left,right}`, `force/{left,right,total}` | as a dataset episode's | each control step |
| `world/trajectory`, `world/gripper`, `gripper_width` | camera pose, gripper sensor | each control step |
| `world/chunk/predicted` | the chunk's targets (xyz in the world), as predicted | its observation |
| `world/chunk/executed` | the part of that chunk that ran | its observation |
| `gripper_width/commanded` | each executed action's width | the step it ran |
| `stages/<column>` | 1 once met (latched), else 0: `grasp`, ..., `whole_task` | each control step |
| `events` | each column met, then the end reason | when it happened |
"""

from __future__ import annotations

import numpy as np

from touchwild.formats.actions import apply_action
from touchwild.pipeline.view.episode import log_pads, log_pose
from touchwild.sim.rollout import EpisodeResult

TIMELINE = "sim_time"


def sim_times(seconds) -> list:
    """Rows' times on the simulation's timeline, from seconds since the episode's reset."""
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=np.asarray(seconds, np.float64))]


def rollout_views() -> tuple:
    """The views a rollout adds to `pipeline.view.episode.blueprint`'s."""
    import rerun.blueprint as rrb

    return (
        rrb.TimeSeriesView(origin="/stages", name="stages met"),
        rrb.TextLogView(origin="/events", name="events"),
    )


def log_rollout(result: EpisodeResult, control_rate_hz: float, recording) -> None:
    """Send a recorded episode (`run_episode(..., record=True)`: its frames and chunks) to `recording`."""
    import rerun as rr

    frames = result.frames
    times = sim_times([f.time_s for f in frames])
    rr.send_columns(
        "camera",
        times,
        rr.Image.columns(
            buffer=[f.image.tobytes() for f in frames], format=[_rgb_format(frames[0].image)] * len(frames)
        ),
        recording=recording,
    )
    log_pads(times, np.stack([f.tactile for f in frames]), recording)
    width = np.array([f.gripper_width for f in frames])  # (T,)
    log_pose(times, np.stack([f.pose for f in frames]).astype(np.float64), width, recording)
    _log_chunks(result, 1.0 / control_rate_hz, recording)
    _log_stages(result, times, recording)


def _rgb_format(image: np.ndarray):
    import rerun as rr

    height, width, _ = image.shape
    return rr.components.ImageFormat(width=width, height=height, color_model="RGB", channel_datatype="U8")


def _log_chunks(result: EpisodeResult, step_s: float, recording) -> None:
    import rerun as rr

    run_times, run_widths = [], []
    for chunk in result.predicted:
        targets = [apply_action(chunk.anchor.astype(np.float64), a) for a in chunk.actions]
        xyz = np.stack([pose[:3] for pose, _ in targets])  # (Ta, 3)
        rr.set_time(TIMELINE, duration=chunk.time_s, recording=recording)
        rr.log("world/chunk/predicted", rr.LineStrips3D([xyz], colors=[(120, 160, 255)]), recording=recording)
        executed = xyz[: max(chunk.executed, 1)]
        rr.log(
            "world/chunk/executed", rr.LineStrips3D([executed], colors=[(255, 140, 40)]), recording=recording
        )
        for i, (_, width) in enumerate(targets[: chunk.executed]):
            run_times.append(chunk.time_s + (i + 1) * step_s)
            run_widths.append(width)
    if run_times:
        rr.send_columns(
            "gripper_width/commanded",
            sim_times(run_times),
            rr.Scalars.columns(scalars=run_widths),
            recording=recording,
        )


def _log_stages(result: EpisodeResult, times: list, recording) -> None:
    import rerun as rr

    frames = result.frames
    for column in result.stages:
        met = np.array([f.stages.get(column, False) for f in frames], np.float64)  # (T,) latched 0/1
        entity = f"stages/{column.lower().replace(' ', '_')}"
        rr.send_columns(entity, times, rr.Scalars.columns(scalars=met), recording=recording)
        if met.any():
            rr.set_time(TIMELINE, duration=frames[int(met.argmax())].time_s, recording=recording)
            rr.log("events", rr.TextLog(f"{column} met", level="INFO"), recording=recording)
    rr.set_time(TIMELINE, duration=frames[-1].time_s, recording=recording)
    level = "INFO" if result.stages.get("Whole Task") else "WARN"
    rr.log("events", rr.TextLog(f"end: {result.end_reason}", level=level), recording=recording)
