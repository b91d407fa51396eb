"""The simulated sessions that params.yaml plans, known before they are recorded.

The simulation stages (records whose params model is `SimParams`: sim_record, sim_record_downstream)
record exactly the sessions `plan_jobs` lists for their section. Dagster registers these ids as
partitions on a fresh clone, and the dataset checks read which of them carry an intended fault.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from touchwild.formats.params import read_params
from touchwild.pipeline.stage_record import stage_records

if TYPE_CHECKING:
    from touchwild.sim.batch import SessionJob


@dataclass(frozen=True)
class PlannedSession:
    stage: str  # the stage that records it
    section: str  # its params.yaml section
    job: SessionJob


def planned_sessions(params_file: Path, stages: Iterable[str] | None = None) -> dict[str, PlannedSession]:
    """Every session the simulation stages (only `stages`, where named) plan in `params_file`, by id;
    a section the file lacks plans none."""
    from touchwild.sim.batch import SimParams, plan_jobs  # the simulator loads in 0.5 s: only when asked

    if not Path(params_file).is_file():
        return {}
    sections = read_params(Path(params_file))
    wanted = None if stages is None else set(stages)
    planned = {}
    for name, record in stage_records().items():
        if record.params is not SimParams or (wanted is not None and name not in wanted):
            continue
        if record.params_section in sections:
            for job in plan_jobs(record.load_params(params_file)):
                planned[job.session_id] = PlannedSession(name, record.params_section, job)
    return planned


def intended_faults(params_file: Path) -> dict[str, str]:
    """Session id -> the fault the simulation puts in it on purpose (only pad resets so far)."""
    return {
        sid: f"simulated pad reset (params.yaml {p.section}.pad_reset_every)"
        for sid, p in planned_sessions(params_file).items()
        if p.job.pad_reset
    }
