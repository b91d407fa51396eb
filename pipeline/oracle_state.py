"""The `state` oracle's privileged observation, read from the simulated sessions' ground truth.

Every simulated downstream demo records, per video frame, the task's `oracle_*` values
(`touchwild.sim.world.downstream.base.DownstreamTask.oracle_state`: the objects' poses in the camera
frame and the decision variable) in `ground_truth/state.parquet`; the closed-loop env gives the same
at run time (`DownstreamEnv.privileged_observation`). Here they are lined up with the dataset's
rows by frame index, one (L, S) array per episode, for `EpisodeWindowDataset(state=...)`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from touchwild.formats.ground_truth import session_truths
from touchwild.sim.world.downstream.base import ORACLE_PREFIX


class OracleStateError(ValueError):
    """A demo whose ground truth cannot give the oracle its state."""


def oracle_states(raw: Path, handle, keys: list[str]) -> tuple[tuple[str, ...], dict[str, np.ndarray]]:
    """(the oracle's state keys, episode key -> (L, S) float32 in the episode's row order) for the
    episodes `keys` ("session/demo") of the dataset `handle`, from the ground truth under `raw`."""
    from touchwild.formats.ground_truth import read_state

    folders = {session: folder for session, (folder, _) in session_truths(Path(raw)).items()}
    tables: dict[str, pa.Table] = {}  # session -> its state.parquet, read once
    names: tuple[str, ...] | None = None
    states = {}
    for key in keys:
        session, demo = key.split("/", 1)
        if session not in folders:
            raise OracleStateError(
                f"{key}: no ground truth under {raw} for session {session!r}; the `state` oracle trains "
                "on simulated sessions only (touchwild sim record writes ground_truth/)"
            )
        if session not in tables:
            tables[session] = read_state(folders[session])
        table = tables[session].filter(pc.equal(tables[session].column("demo_id"), demo))
        columns = tuple(c for c in table.column_names if c.startswith(ORACLE_PREFIX))
        if not columns or any(table.column(c).null_count for c in columns):
            raise OracleStateError(
                f"{key}: {folders[session]}/ground_truth/state.parquet has no complete oracle_* columns; "
                "re-record the session with this version (touchwild sim record)"
            )
        if names is not None and columns != names:
            raise OracleStateError(f"{key}: oracle columns {columns} differ from the first demo's {names}")
        names = columns
        row_of = {int(f): i for i, f in enumerate(table.column("frame_index").to_pylist())}
        frames = handle.episode(key, ["frame_index"]).column("frame_index").to_pylist()
        missing = [f for f in frames if f not in row_of]
        if missing:
            raise OracleStateError(
                f"{key}: the ground truth lacks frames {missing[:5]} of the dataset's rows"
            )
        values = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in columns], -1)  # (F, S)
        states[key] = values[[row_of[f] for f in frames]].astype(np.float32)  # (L, S)
    return names or (), states
