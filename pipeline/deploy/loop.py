"""The deployment loop: observe, infer, schedule, at the policy's control rate, every step logged.

Three threads share an episode. The watchdog ticks once a control period: it checks the streams
(stale camera, pads or robot; the gripper's force), logs the step (each source's newest sample
time and age, the robot's state and setpoint) and, on a stop, holds the robot at once, whatever
the policy is doing. The video thread writes the newest camera frame to the episode's video at
its rate (`log.VIDEO_FPS`). The loop itself runs UMI's cycle:
the observation at the newest camera frame (`observe`), its proprioception checked against the
policy's training range, `policy.act`, the chunk planned from the observation's capture time
(`schedule.plan_chunk`: rows already past dropped), the plan checked (workspace, speed) and sent;
then it waits out `execute_steps` control periods from the cycle's start, the robot following
the plan meanwhile. Its budget per cycle: the observation's age when inference starts, the
inference time, and the slack (the cycle's end minus the time the plan was sent; negative is
over budget).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from touchwild.pipeline.deploy.config import DeployConfig
from touchwild.pipeline.deploy.log import VIDEO_FPS, DeployLog
from touchwild.pipeline.deploy.observe import ObservationBuilder, calibrate
from touchwild.pipeline.deploy.robot import Robot
from touchwild.pipeline.deploy.safety import SafetyMonitor, Stop, Stops
from touchwild.pipeline.deploy.schedule import plan_chunk
from touchwild.pipeline.deploy.streams import Stream

Act = Callable[[dict[str, np.ndarray]], np.ndarray]  # the policy's observation -> (Ta, 10) chunk
ROBOT_POLL_HZ = 100.0
INTERRUPT = "interrupt"  # the stop of Ctrl-C or SIGTERM


@dataclass
class Sources:
    """What the loop reads: the camera, both pads (and a word on each pad's link), the robot."""

    camera: Stream
    pads: dict[str, Stream]
    pad_state: Callable[[str], str]
    robot: Stream = field(default_factory=lambda: Stream("robot", keep=256))


@dataclass(frozen=True)
class PolicyInfo:
    """What the loop needs of a policy beyond `act`: its horizon and its proprioception's range."""

    obs_horizon: int
    proprio_offset: np.ndarray  # (10,) the training range's centre (pose 9 + width)
    proprio_scale: np.ndarray  # (10,) its half width


@dataclass
class EpisodeReport:
    episode: str
    steps: int = 0
    chunks: int = 0
    stop: Stop | None = None  # a safety stop or the stop key
    end_reason: str | None = None  # the robot's own end (a simulated task's), or max_duration
    budget: list[dict] = field(default_factory=list)  # per chunk: obs_age_ms, inference_ms, slack_ms, dropped


def _poll_robot(robot: Robot, stream: Stream, done: threading.Event) -> None:
    last = None
    while not done.wait(1.0 / ROBOT_POLL_HZ):
        state = robot.read()
        if state is not None and state.time_ns != last:
            stream.push(state.time_ns, state)
            last = state.time_ns


def wait_for_sources(sources: Sources, baseline_frames: int, timeout_s: float, stops: Stops) -> None:
    """Until the camera has a new frame, each pad `baseline_frames` new frames and the robot a state;
    else a `start` stop saying which is missing."""
    deadline = time.monotonic() + timeout_s
    streams = [sources.camera, sources.robot, *sources.pads.values()]
    before = {id(s): s.count for s in streams}  # the streams outlive an episode: count its own samples
    new = lambda s: s.count - before[id(s)]
    while not stops.event.wait(0.05):
        missing = [s.name for s in (sources.camera, sources.robot) if new(s) == 0]
        missing += [
            f"{s.name}: {sources.pad_state(side)}, {new(s)} of {baseline_frames} frames"
            for side, s in sources.pads.items()
            if new(s) < baseline_frames
        ]
        if not missing:
            return
        if time.monotonic() > deadline:
            stops.fire(Stop("start", f"no data within {timeout_s:.0f} s from: {'; '.join(missing)}"))


def _step_record(now_ns: int, sources: Sources) -> dict:
    record = {}
    for name, stream in (("camera", sources.camera), *sources.pads.items(), ("robot", sources.robot)):
        newest = stream.newest()
        record[name] = (
            None
            if newest is None
            else {
                "index": newest.index,
                "time_ns": newest.time_ns,
                "age_ms": (now_ns - newest.time_ns) / 1e6,
            }
        )
    state = sources.robot.newest()
    if state is not None:
        s = state.value
        record["robot"].update(
            pose=s.pose, width_m=s.width_m, target_pose=s.target_pose, target_width_m=s.target_width_m
        )
    return record


def _watchdog(
    robot: Robot,
    sources: Sources,
    safety: SafetyMonitor,
    log: DeployLog,
    period_ns: int,
    stops: Stops,
    done: threading.Event,
    report: EpisodeReport,
) -> None:
    next_ns = time.time_ns()
    while not done.is_set():
        if robot.end_reason() is not None:  # the episode is over: its streams end with it
            stops.event.set()  # wakes the loop, which ends the episode
            return
        now = time.time_ns()
        stop = safety.streams(now, sources.camera, sources.pads, sources.robot, sources.pad_state)
        if stop is not None and stops.first is None:
            robot.hold()
            stops.fire(stop)
        log.step({"step": report.steps, "time_ns": now, **_step_record(now, sources)})
        report.steps += 1
        next_ns += period_ns
        done.wait(max(next_ns - time.time_ns(), 0) / 1e9)


def _record_video(sources: Sources, log: DeployLog, done: threading.Event) -> None:
    """The episode's video: in every 1/VIDEO_FPS slot the newest camera frame, with the robot's state
    when it was captured; a slot missed (the thread held up) gets the frame too, so that the video's
    clock stays the host's."""
    slot_ns, start, slot = 1e9 / VIDEO_FPS, time.time_ns(), 0
    while not done.is_set():
        due = start + int(slot * slot_ns)
        if due > time.time_ns():
            done.wait((due - time.time_ns()) / 1e9)
            continue
        frame = sources.camera.newest()
        log.frame(due, frame.value, sources.robot.nearest(frame.time_ns).value)
        slot += 1


def run_episode(
    act: Act,
    policy: PolicyInfo,
    robot: Robot,
    sources: Sources,
    config: DeployConfig,
    log: DeployLog,
    episode: str,
    stops: Stops,
    action_latency_ns: int,
) -> EpisodeReport:
    """One episode until the robot ends it, `max_duration_s` passes or a stop fires."""
    report = EpisodeReport(episode)
    done = threading.Event()
    poller = threading.Thread(target=_poll_robot, args=(robot, sources.robot, done), daemon=True)
    poller.start()
    log.start_episode(episode)
    watchdog = recorder = None
    try:
        wait_for_sources(sources, config.env.baseline_frames, config.start_timeout_s, stops)
        if stops.first is not None:
            return report
        calibrations = calibrate(sources.pads, config.env)
        log.event("calibration", **{c.sensor_id: c.to_dict() for c in calibrations})
        safety = SafetyMonitor(config.safety, calibrations)
        builder = ObservationBuilder(config.env, calibrations, policy.obs_horizon)
        watchdog = threading.Thread(
            target=_watchdog,
            args=(robot, sources, safety, log, config.period_ns, stops, done, report),
            name="watchdog",
            daemon=True,
        )
        watchdog.start()
        recorder = threading.Thread(
            target=_record_video, args=(sources, log, done), name="video", daemon=True
        )
        recorder.start()
        _cycles(act, policy, robot, sources, config, log, safety, builder, stops, report, action_latency_ns)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (the command makes it one): a stop like the others
        stops.fire(Stop(INTERRUPT, "interrupted (Ctrl-C or SIGTERM)"))
    finally:
        robot.hold()
        done.set()
        for thread in (poller, watchdog, recorder):
            if thread is not None:
                thread.join(timeout=5.0)
        report.stop = stops.first
        if report.stop is not None:
            log.event("stop", episode=episode, **report.stop.as_dict())
        log.end_episode(
            steps=report.steps,
            chunks=report.chunks,
            end_reason=report.end_reason,
            stop=None if report.stop is None else report.stop.as_dict(),
        )
    return report


def _cycles(act, policy, robot, sources, config, log, safety, builder, stops, report, action_latency_ns):
    """UMI's cycle until the robot ends the episode, the time limit or a stop."""
    cycle_ns = config.execute_steps * config.period_ns
    start_ns = time.time_ns()
    limit_ns = None if config.max_duration_s is None else start_ns + int(config.max_duration_s * 1e9)
    while stops.first is None:
        cycle_start = time.time_ns()
        report.end_reason = robot.end_reason()
        if report.end_reason is None and limit_ns is not None and cycle_start >= limit_ns:
            report.end_reason = "max_duration"
        if report.end_reason is not None:
            return
        obs = builder.build(sources.camera, sources.pads, sources.robot)
        proprio = np.concatenate([obs.policy["pose"], obs.policy["gripper_width"]], axis=-1)  # (To, 10)
        stop = safety.observation(proprio, policy.proprio_offset, policy.proprio_scale)
        if stop is not None:
            stops.fire(stop)
            return
        infer_start = time.time_ns()
        chunk = act(obs.policy)  # (Ta, 10)
        infer_end = time.time_ns()
        if stops.first is not None:  # fired while the policy thought: the plan is not sent
            return
        plan = plan_chunk(
            chunk, obs.anchor_pose, obs.time_ns, infer_end, config.env.control_rate_hz,
            config.env.action_lead_s, action_latency_ns,
        )  # fmt: skip
        current = sources.robot.newest().value
        stop = safety.plan(plan.waypoints, current.target_pose, time.time_ns(), config.period_ns)
        if stop is not None:
            stops.fire(stop)
            return
        robot.send(plan.waypoints)
        sent = time.time_ns()
        budget = {
            "obs_age_ms": (infer_start - obs.time_ns) / 1e6,
            "inference_ms": (infer_end - infer_start) / 1e6,
            "slack_ms": (cycle_start + cycle_ns - sent) / 1e6,
            "dropped": plan.dropped,
        }
        report.budget.append(budget)
        log.event(
            "chunk",
            episode=report.episode,
            chunk=report.chunks,
            observation_times_ns=obs.times(),
            anchor_pose=obs.anchor_pose,
            actions=chunk,
            row_times_ns=plan.row_times_ns,
            sent=[{"time_ns": w.time_ns, "pose": w.pose, "width_m": w.width_m} for w in plan.waypoints],
            **budget,
        )
        report.chunks += 1
        stops.event.wait(max(cycle_start + cycle_ns - time.time_ns(), 0) / 1e9)
