"""Many simulated sessions from the `sim:` section of params.yaml, cached one by one.

Each planned session has a fingerprint (its job, the recorder config, the code of the recorder,
the formats and the source);
it is stored in the session's `ground_truth/truth.yaml`. A session whose fingerprint is
unchanged is not regenerated; a generated session that is no longer planned is removed.
Folders without simulator ground truth (real recordings) are never touched.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import re
import shutil
import zlib
from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import Field

from touchwild.formats.ground_truth import TRUTH_FILE, ground_truth_dir
from touchwild.formats.params import Params
from touchwild.formats.session import ID_PATTERN, Sensors, SessionMeta
from touchwild.sim.clocks import ClockConfig
from touchwild.sim.qr_screen import LeadInConfig
from touchwild.sim.recorder import RecorderConfig, record_session
from touchwild.sim.source import DemoSpec
from touchwild.sim.sources import SOURCES, get_source_factory

_LEFTOVER = re.compile(r"^\..+\.(tmp|old)$")  # formats.atomic.atomic_dir's temp names
GENERATOR_VERSION = 2  # bump when the recorder's output format changes


@functools.lru_cache(maxsize=4)
def code_fingerprint(source: str) -> str:
    """Hash of the code that shapes a session: `sim/*.py`, `formats/*.py` and, for a source that
    lives in a subpackage of `sim` (the MuJoCo world), all of that subpackage."""
    sim_dir = Path(__file__).parent
    files = sorted(sim_dir.glob("*.py")) + sorted((sim_dir.parent / "formats").glob("*.py"))
    module = SOURCES.get(source, "").split(":")[0].split(".")  # e.g. touchwild.sim.world.source
    if len(module) > 3 and (sim_dir / module[2]).is_dir():
        files += sorted((sim_dir / module[2]).rglob("*.py"))
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(sim_dir.parent).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


class SimParams(Params):
    """The `sim:` section of params.yaml."""

    source: str = "procedural"
    tasks: list[str] = Field(default_factory=lambda: ["cube_pick", "test_tube_collection"])
    environments: list[str] = Field(default_factory=lambda: ["lab", "kitchen"])
    sessions_per_combination: int = Field(1, ge=1, description="sessions per (task, environment)")
    sessions: int | None = Field(
        None, ge=1, description="instead: this many sessions, cycling over the tasks and the environments"
    )
    demos_per_session: int = Field(2, ge=1)
    demo_duration_s: float = Field(4.5, gt=0.1, description="each demo's task, after its lead-in")
    display_refresh_hz: list[float] = Field(
        default_factory=lambda: [60.0, 144.0], description="cycled over sessions"
    )
    pad_reset_every: int = Field(0, ge=0, description="every n-th session has a pad reset (0: never)")
    gripper: str = "tw-sim"
    session_prefix: str = Field(
        "sim", pattern=f"^{ID_PATTERN}$", description="session ids: <prefix>-<task>-<env>-<n>"
    )
    seed: int = 0
    workers: int = Field(2, ge=1)
    clocks: ClockConfig = ClockConfig()
    lead_in: LeadInConfig = LeadInConfig()
    preroll_s: float = Field(1.0, ge=0)
    gap_s_range: tuple[float, float] = (2.0, 4.0)
    postroll_s: float = Field(1.0, ge=0)
    adc_noise_counts: float = Field(1.5, ge=0)


@dataclass(frozen=True)
class SessionJob:
    session_id: str
    task: str
    environment: str
    display_refresh_hz: float
    pad_reset: bool
    seed: int


def plan_jobs(params: SimParams) -> list[SessionJob]:
    """Every session the params ask for, in a fixed order; seeds depend on the id, not the order."""
    tasks, envs = params.tasks, params.environments
    if params.sessions is None:
        picks = [(t, e, i) for t in tasks for e in envs for i in range(params.sessions_per_combination)]
    else:  # session n: every task in turn, the environment stepping on by one more each round
        rounds = [divmod(n, len(tasks)) for n in range(params.sessions)]  # (round, task index)
        pairs = [(tasks[i], envs[(i + r) % len(envs)]) for r, i in rounds]
        picks = [(t, e, pairs[:n].count((t, e))) for n, (t, e) in enumerate(pairs)]
    jobs = []
    for n, (task, env, i) in enumerate(picks):
        session_id = f"{params.session_prefix}-{task}-{env}-{i:02d}"
        seed = zlib.crc32(f"{params.seed}/{session_id}".encode())
        hz = params.display_refresh_hz[n % len(params.display_refresh_hz)]
        reset = params.pad_reset_every > 0 and n % params.pad_reset_every == params.pad_reset_every - 1
        jobs.append(SessionJob(session_id, task, env, hz, reset, seed))
    return jobs


def recorder_config(params: SimParams, job: SessionJob) -> RecorderConfig:
    clocks = params.clocks
    pad = clocks.pad.model_copy(update={"reset_probability": 1.0 if job.pad_reset else 0.0})
    display = clocks.display.model_copy(update={"refresh_hz": job.display_refresh_hz})
    return RecorderConfig(
        ClockConfig(camera=clocks.camera, display=display, pad=pad),
        params.lead_in,
        params.preroll_s,
        tuple(params.gap_s_range),
        params.postroll_s,
        params.adc_noise_counts,
    )


def _plain(config: RecorderConfig) -> dict:
    """The recorder config as JSON-ready values (its clock and lead-in sections are params models)."""
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return {k: v.model_dump() if isinstance(v, Params) else v for k, v in values.items()}


def fingerprint(params: SimParams, job: SessionJob) -> str:
    content = {
        "version": GENERATOR_VERSION,
        "code": code_fingerprint(params.source),
        "job": dataclasses.asdict(job),
        "source": params.source,
        "demos": params.demos_per_session,
        "duration_s": params.demo_duration_s,
        "gripper": params.gripper,
        "recorder": _plain(recorder_config(params, job)),
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def stored_fingerprint(session_dir: Path) -> str | None:
    """The fingerprint a generated session was made with; None for other folders."""
    path = ground_truth_dir(session_dir) / TRUTH_FILE
    if not path.is_file():
        return None
    try:
        return (yaml.safe_load(path.read_text()) or {}).get("fingerprint")
    except yaml.YAMLError:
        return None


def run_job(params: SimParams, job: SessionJob, out_dir: Path) -> Path:
    """Record one planned session (the process-pool worker)."""
    meta = SessionMeta(
        session_id=job.session_id,
        task=job.task,
        environment=job.environment,
        gripper=params.gripper,
        sensors=Sensors(left=f"pad-L{job.seed % 97:02d}", right=f"pad-R{job.seed % 89:02d}"),
        notes=f"simulated ({params.source} source), display {job.display_refresh_hz:g} Hz",
    )
    specs = [
        DemoSpec(job.task, job.environment, (job.seed + 7919 * i) % 2**31, params.demo_duration_s)
        for i in range(params.demos_per_session)
    ]
    return record_session(
        out_dir,
        meta,
        specs,
        get_source_factory(params.source),
        recorder_config(params, job),
        seed=job.seed,
        extra_truth={"fingerprint": fingerprint(params, job)},
    )


def stale_sessions(params: SimParams, out_dir: Path) -> tuple[list[SessionJob], list[Path]]:
    """(jobs to (re)generate, folders to remove: generated sessions no longer planned and the
    temp folders a killed run left behind)."""
    jobs = plan_jobs(params)
    out_dir = Path(out_dir)
    todo = [j for j in jobs if stored_fingerprint(out_dir / j.session_id) != fingerprint(params, j)]
    planned = {j.session_id for j in jobs}
    if not out_dir.is_dir():
        return todo, []
    folders = [p for p in out_dir.iterdir() if p.is_dir()]
    leftovers = [p for p in folders if _LEFTOVER.match(p.name)]
    unplanned = [
        p
        for p in folders
        if p.name not in planned and p not in leftovers and stored_fingerprint(p) is not None
    ]
    return todo, sorted(leftovers + unplanned)


def remove_session(session_dir: Path) -> None:
    shutil.rmtree(session_dir)
