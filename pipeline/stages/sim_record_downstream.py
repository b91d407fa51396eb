"""sim_record_downstream stage: the downstream tasks' demos (the `sim_downstream:` section), recorded
by the sim_record stage's code into their own folder, for the policies of stage 2."""

from __future__ import annotations

from dataclasses import replace
from functools import partial

from touchwild.pipeline.stages import sim_record

STAGE = replace(
    sim_record.STAGE,
    name="sim_record_downstream",
    help="Generate the downstream tasks' simulated sessions of the `sim_downstream:` section.",
    main=partial(sim_record.main, stage="sim_record_downstream"),
    section="sim_downstream",
)
