"""A deployment session: the policy loaded and checked, the robot, camera and pads opened, its
episodes run through the loop into one session folder, and its summary.

`--robot sim` runs one episode per seed, each in a fresh simulated world (`sim_robot.SimRobot`);
the camera `sim` is that world's camera and the pads `sim` its pads, served on emulated serial
ports. A real arm (`arms`) runs one episode, until a stop, the stop key or `max_duration_s`.
The stop key and Ctrl-C (or SIGTERM) end the session; any other stop ends its episode (a
simulated session goes on to its next seed, with the stop kept in the summary).
"""

from __future__ import annotations

import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from touchwild.formats.session import SessionMeta
from touchwild.pipeline.deploy.budget import summarise
from touchwild.pipeline.deploy.camera import OpenCvCamera
from touchwild.pipeline.deploy.config import DeployConfig
from touchwild.pipeline.deploy.log import DeployLog
from touchwild.pipeline.deploy.loop import INTERRUPT, PolicyInfo, Sources, run_episode
from touchwild.pipeline.deploy.pads import Pads, emulated_ports
from touchwild.pipeline.deploy.safety import Stop, Stops
from touchwild.pipeline.deploy.stop_key import StopKey
from touchwild.pipeline.deploy.streams import Stream

SIM = "sim"


@dataclass(frozen=True)
class SessionSpec:
    policy_file: Path
    session_dir: Path
    robot: str  # sim, franky or ur
    camera: str  # sim, a device or a video file
    pads: dict[str, str]  # side -> sim or a serial port
    config: DeployConfig
    task: str = ""  # the session's task (the simulated world's, for sim)
    seeds: tuple[int, ...] = (0,)  # sim: one episode each
    host: str = ""  # a real arm's address
    camera_in_flange: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) a real arm's mount
    realtime: bool = True  # franky: refuse a kernel without realtime (False: a simulator double)
    sampler: tuple[str, int] | None = None  # (ddim | ddpm, steps); None: the policy's own
    stall_camera_after_s: float | None = None  # fault injection: the camera stops delivering then
    stop_fd: int | None = None  # the terminal whose stop key is watched (None: none)


class StallingStream(Stream):
    """A camera stream that stops taking frames `after_s` after its first (fault injection)."""

    def __init__(self, name: str, after_s: float):
        super().__init__(name)
        self.after_ns, self._first = int(after_s * 1e9), None

    def push(self, time_ns: int, value) -> None:
        self._first = time_ns if self._first is None else self._first
        if time_ns - self._first <= self.after_ns:
            super().push(time_ns, value)
        else:
            self.note = f"stalled by --stall-camera-after-s {self.after_ns / 1e9:g}"


def load_policy(path: Path, sampler: tuple[str, int] | None):
    """The policy and what the loop needs of it; a ValueError naming the file when it cannot deploy."""
    import torch

    from touchwild.models.policy import Policy
    from touchwild.models.policy.config import read_policy_config

    config = read_policy_config(path)  # a ValueError naming the file when it is no policy file
    if config.row.privileged:
        raise ValueError(
            f"{path}: the `{config.encoder}` oracle reads the simulator's privileged state, which no robot "
            "gives; deploy a policy of an image and pads encoder"
        )
    policy = Policy.load(path)
    if sampler is not None:
        policy.use_sampler(*sampler)
    norm = policy.proprio_norm
    info = PolicyInfo(config.obs_horizon, norm.offset.numpy().astype(float), norm.scale.numpy().astype(float))
    return policy, info, torch.Generator()


class _Current:
    """What the session's long-lived threads (emulated pads, stop key) reach: this episode's."""

    robot = None
    stops: Stops | None = None
    key: str | None = None


def _open_robot(spec: SessionSpec, seed: int, camera: Stream):
    """The robot of one episode and its action latency (ns) beyond the configured one."""
    if spec.robot == SIM:
        from touchwild.pipeline.deploy.sim_robot import SimRobot

        robot = SimRobot(spec.task, seed, spec.config.env, camera)
        return robot, robot.action_latency_ns
    from touchwild.pipeline.deploy.arms import FrankyRobot, UrRobot

    servo = {
        "camera_in_flange": spec.camera_in_flange,
        "servo_hz": 4 * spec.config.env.control_rate_hz,
        "lookahead_s": 1.0 / spec.config.env.control_rate_hz,
        "obs_latency_ms": spec.config.latency.robot_obs_ms,
    }
    if spec.robot == "franky":
        return FrankyRobot(spec.host, realtime=spec.realtime, **servo), 0
    if spec.robot == "ur":
        return UrRobot(spec.host, **servo), 0
    raise ValueError(f"--robot {spec.robot!r}: choose sim, franky or ur")


def run_session(spec: SessionSpec, echo=print) -> dict:
    """Every episode of `spec`; returns the summary that `deploy/summary.json` keeps."""
    policy, info, generator = load_policy(spec.policy_file, spec.sampler)
    config = spec.config
    if spec.robot != SIM and (spec.camera == SIM or SIM in spec.pads.values()):
        raise ValueError(
            "--camera sim and --left/--right sim are the simulated world's: they need --robot sim"
        )
    meta = SessionMeta(
        session_id=spec.session_dir.name,
        task=spec.task or "deploy",
        environment=config.env.environment,
        gripper="touchwild",
        sensors={"left": config.env.sensor_ids[0], "right": config.env.sensor_ids[1]},
        notes=f"touchwild deploy of {spec.policy_file} on --robot {spec.robot}",
    )
    log = DeployLog(spec.session_dir, meta)
    log.event(
        "session_start", policy=str(spec.policy_file), robot=spec.robot, config=config.model_dump(mode="json")
    )
    done, emulators_done = threading.Event(), threading.Event()  # emulated pads stop after their readers
    current = _Current()
    camera = (
        StallingStream(f"camera {spec.camera}", spec.stall_camera_after_s)
        if spec.stall_camera_after_s is not None
        else Stream(f"camera {spec.camera}")
    )
    episodes, pads, stop_key = [], None, None
    emulated = tempfile.TemporaryDirectory(prefix="touchwild-pads-")
    try:
        if spec.camera != SIM:
            OpenCvCamera(spec.camera, camera, config.latency.camera_ms, done).start()
        if spec.stop_fd is not None:
            stop_key = StopKey(spec.stop_fd, lambda key: _stop_key(current, key), done)
            stop_key.start()
        seeds = spec.seeds if spec.robot == SIM else (None,)
        for seed in seeds:
            if current.key is not None:
                break
            robot, robot_latency_ns = _open_robot(spec, seed, camera)
            current.robot, current.stops = robot, Stops()
            try:
                if pads is None:  # once the first world is up: the emulated pads read it
                    pads = _open_pads(spec, current, Path(emulated.name), emulators_done)
                sources = Sources(camera, pads.streams, pads.state)
                name = f"episode_seed{seed}" if seed is not None else "episode_000"
                if seed is not None:
                    generator.manual_seed(seed)
                act = lambda obs: policy.act(obs, generator)
                latency_ns = int(round(config.latency.robot_action_ms * 1e6)) + robot_latency_ns
                report = run_episode(act, info, robot, sources, config, log, name, current.stops, latency_ns)
            finally:
                robot.close()
            episode = {
                "episode": report.episode,
                "seed": seed,
                "steps": report.steps,
                "chunks": report.chunks,
                "stop": None if report.stop is None else report.stop.as_dict(),
                "end_reason": report.end_reason,
                **robot.report(),
                "budget": summarise(report.budget),
                "budget_rows": report.budget,
            }
            episodes.append(episode)
            echo(_episode_line(episode))
            if report.stop is not None and report.stop.limit == INTERRUPT:
                break
    finally:
        done.set()
        if stop_key is not None:
            stop_key.join(timeout=1.0)  # it gives the terminal its settings back
        if pads is not None:
            pads.close()
        emulators_done.set()
        emulated.cleanup()
        summary = _summary(spec, episodes)
        log.close(summary)
    return summary


def _open_pads(spec: SessionSpec, current: _Current, folder: Path, stop: threading.Event) -> Pads:
    """Both pads' readers on their ports; a pad given as sim is the simulated world's, emulated."""
    ports = dict(spec.pads)
    if SIM in ports.values():
        emulated = emulated_ports(folder, lambda side: current.robot.pad_counts(side), stop)
        ports = {side: emulated[side] if port == SIM else port for side, port in ports.items()}
    pads = Pads(spec.session_dir, ports, spec.config.latency.tactile_ms)
    pads.start()
    return pads


def _stop_key(current: _Current, key: str) -> None:
    current.key = key
    if current.robot is not None:
        current.robot.hold()
    if current.stops is not None:
        current.stops.fire(Stop("stop_key", f"the stop key ({key}) was pressed"))


def _episode_line(episode: dict) -> str:
    stop = episode["stop"]
    end = f"stopped: {stop['limit']}: {stop['message']}" if stop else f"ended: {episode['end_reason']}"
    stages = episode.get("stages")
    task = "" if stages is None else f", Whole Task {'yes' if stages['Whole Task'] else 'no'}"
    return f"{episode['episode']}: {episode['steps']} steps, {episode['chunks']} chunks{task}; {end}"


def _summary(spec: SessionSpec, episodes: list[dict]) -> dict:
    from touchwild.pipeline.evaluate.stats import wilson

    summary = {
        "policy": str(spec.policy_file),
        "robot": spec.robot,
        "task": spec.task,
        "camera": spec.camera,
        "pads": spec.pads,
        "config": spec.config.model_dump(mode="json"),
        "episodes": episodes,
        "budget": summarise([row for e in episodes for row in e["budget_rows"]]),
        "stops": [e["stop"] for e in episodes if e["stop"]],
    }
    staged = [e for e in episodes if e.get("stages") is not None]
    if staged:
        summary["whole_task"] = wilson(
            sum(bool(e["stages"]["Whole Task"]) for e in staged), len(staged)
        ).as_dict()
    return summary
