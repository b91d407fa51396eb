"""Quality checks on the processed dataset: schema, per-session sync quality, quarantine budget.

Thresholds live in `params.yaml` under `checks:`. Each check returns an outcome whose failures name
the session (and demo) and the reason, so an orchestrator can show them as they are. A failure that
a fault the simulation puts in on purpose explains (a planned pad reset, `sim_plan.intended_faults`)
is kept apart as expected, with that reason. Tables are found by their columns, not by file names:
samples, episodes and quarantine tables (DESIGN.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
from pydantic import Field

from touchwild.formats.params import Params, load_section
from touchwild.formats.schema import (
    EPISODES_SCHEMA,
    QUARANTINE_SCHEMA,
    SAMPLES_SCHEMA,
    SchemaError,
    check_schema,
)
from touchwild.pipeline.sim_plan import intended_faults
from touchwild.pipeline.stage_outputs import TableFile, table_files

TABLES = {"samples": SAMPLES_SCHEMA, "episodes": EPISODES_SCHEMA, "quarantine": QUARANTINE_SCHEMA}
_SIGNATURE = {"samples": "image_jpeg", "episodes": "qr_residual_p99_ms", "quarantine": "reason"}
MAX_LISTED = 20


class SyncThresholds(Params):
    min_qr_codes: int = Field(3, ge=0, description="fewest QR codes decoded per demo")
    qr_residual_p99_ms_max: float = Field(5.0, gt=0, description="largest p99 residual of the QR clock fit")
    qr_uncertainty_ms_max: float = Field(
        10.0, gt=0, description="largest uncertainty of a demo's frame times"
    )
    tactile_gap_share_max: float = Field(
        0.25, ge=0, le=1, description="largest share of samples near a missing pad frame"
    )


class CheckParams(Params):
    """The `checks:` section of params.yaml: thresholds of the dataset's asset checks."""

    sync: SyncThresholds = SyncThresholds()
    quarantine_share_max: float = Field(0.2, ge=0, le=1, description="largest share of demos quarantined")


CHECKS = {  # name -> (description, severity of an unexpected failure: "error" or "warn")
    "schema_valid": ("samples, episodes and quarantine tables match touchwild.formats.schema", "error"),
    "sync_quality": ("each demo's QR clock fit and tactile gaps within params.yaml checks.sync", "error"),
    "quarantine_budget": (
        "share of quarantined demos within params.yaml checks.quarantine_share_max",
        "error",
    ),
}


def run_dataset_checks(
    folders: list[Path], sessions: set[str] | None, params_file: Path
) -> dict[str, CheckOutcome]:
    """Every check of CHECKS on the tables under `folders` (only `sessions`' rows, where given)."""
    params = load_section(CheckParams, params_file if Path(params_file).is_file() else None, "checks")
    tables = find_tables(folders, sessions)
    return {
        "schema_valid": check_tables_schema(tables, sessions),
        "sync_quality": check_sync_quality(
            tables["episodes"], params.sync, sessions, intended_faults(params_file)
        ),
        "quarantine_budget": check_quarantine_share(
            tables["episodes"], tables["quarantine"], params.quarantine_share_max, sessions
        ),
    }


@dataclass
class CheckOutcome:
    failures: list[str] = field(default_factory=list)  # "session s1, demo d2: reason"
    expected: list[str] = field(default_factory=list)  # failures an intended simulated fault explains
    failed_sessions: set[str] = field(default_factory=set)  # sessions named by either
    stats: dict[str, float | int] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not self.failures and not self.expected

    @property
    def description(self) -> str:
        if self.passed:
            return "passed"
        every = self.failures + [f"expected: {e}" for e in self.expected]
        listed = every[:MAX_LISTED]
        more = len(every) - len(listed)
        return "; ".join(listed) + (f"; and {more} more" if more > 0 else "")


def find_tables(folders: list[Path], sessions: set[str] | None = None) -> dict[str, list[TableFile]]:
    """The Parquet files under `folders`, sorted by their columns into samples, episodes, quarantine."""
    import pyarrow.parquet as pq

    found: dict[str, list[TableFile]] = {name: [] for name in TABLES}
    for file in table_files(folders, sessions):
        names = pq.read_schema(file.path).names
        kind = next((k for k, column in _SIGNATURE.items() if column in names), None)
        if kind is not None:
            found[kind].append(file)
    return found


def _file_sessions(file: TableFile) -> set[str]:
    """The sessions whose rows a file holds (its cache folder's, else its session_id column's)."""
    import pyarrow.parquet as pq

    if file.session is not None:
        return {file.session}
    if "session_id" not in pq.read_schema(file.path).names:
        return set()
    return set(pq.read_table(file.path, columns=["session_id"]).column("session_id").to_pylist())


def check_tables_schema(tables: dict[str, list[TableFile]], sessions: set[str] | None = None) -> CheckOutcome:
    """Each file of each table (samples: only `sessions`' files) matches its schema in
    `touchwild.formats.schema`; a missing table fails too."""
    import pyarrow.parquet as pq

    outcome = CheckOutcome()
    for kind, expected in TABLES.items():
        if not tables[kind]:
            outcome.failures.append(f"no {kind} table found")
        files = [
            f for f in tables[kind] if sessions is None or kind != "samples" or _file_sessions(f) & sessions
        ]
        for file in files:
            schema = pq.read_schema(file.path)
            for key in (k for k in file.partition if k not in schema.names):  # hive keys are columns too
                schema = schema.append(
                    expected.field(key) if key in expected.names else pa.field(key, pa.string())
                )
            try:
                check_schema(schema.empty_table(), expected, file.path)
            except SchemaError as error:
                file_sessions = _file_sessions(file)
                outcome.failed_sessions |= file_sessions
                outcome.failures.append(f"session {', '.join(sorted(file_sessions)) or '?'}: {error}")
        outcome.stats[f"{kind}_files"] = len(files)
    return outcome


def _rows(files: list[TableFile], columns: list[str], sessions: set[str] | None) -> list[dict]:
    return [row for file in files for row in file.read(columns, sessions).to_pylist()]


def _sync_problems(row: dict, limits: SyncThresholds) -> list[tuple[str, str]]:
    """What is out of `limits` in one episode row: ("qr" or "tactile_gap", reason) each."""
    gap_share = row["tactile_gap_samples"] / max(row["samples"], 1)
    tests = [
        ("qr", row["qr_codes"] >= limits.min_qr_codes, f"{row['qr_codes']} QR codes < {limits.min_qr_codes}"),
        (
            "qr",
            row["qr_residual_p99_ms"] <= limits.qr_residual_p99_ms_max,
            f"QR residual p99 {row['qr_residual_p99_ms']:.2f} ms > {limits.qr_residual_p99_ms_max} ms",
        ),
        (
            "qr",
            row["qr_uncertainty_ms"] <= limits.qr_uncertainty_ms_max,
            f"QR uncertainty {row['qr_uncertainty_ms']:.2f} ms > {limits.qr_uncertainty_ms_max} ms",
        ),
        (
            "tactile_gap",
            gap_share <= limits.tactile_gap_share_max,
            f"tactile gap share {gap_share:.3f} > {limits.tactile_gap_share_max}",
        ),
    ]
    return [(kind, reason) for kind, ok, reason in tests if not ok]


def check_sync_quality(
    episodes: list[TableFile],
    limits: SyncThresholds,
    sessions: set[str] | None = None,
    faults: dict[str, str] | None = None,
) -> CheckOutcome:
    """Every demo's QR clock fit and tactile gaps are within `limits`; failures name session and demo.
    A tactile gap in a session of `faults` (id -> its intended pad reset) is expected, with that reason."""
    columns = ["session_id", "demo_id", "samples", "qr_codes", "qr_residual_p99_ms", "qr_uncertainty_ms"]
    rows = _rows(episodes, [*columns, "tactile_gap_samples"], sessions)
    outcome = CheckOutcome(stats={"demos": len(rows), "sessions": len({r["session_id"] for r in rows})})
    for row in rows:
        sid, where = row["session_id"], f"session {row['session_id']}, demo {row['demo_id']}"
        for kind, reason in _sync_problems(row, limits):
            fault = (faults or {}).get(sid) if kind == "tactile_gap" else None
            if fault:
                outcome.expected.append(f"{where}: {reason} ({fault})")
            else:
                outcome.failures.append(f"{where}: {reason}")
            outcome.failed_sessions.add(sid)
    if rows:
        outcome.stats["qr_residual_p99_ms_worst"] = max(r["qr_residual_p99_ms"] for r in rows)
    return outcome


def check_quarantine_share(
    episodes: list[TableFile], quarantine: list[TableFile], share_max: float, sessions: set[str] | None = None
) -> CheckOutcome:
    """Quarantined demos / all demos <= `share_max`; a failure lists each quarantined demo's reason."""
    kept = {(r["session_id"], r["demo_id"]) for r in _rows(episodes, ["session_id", "demo_id"], sessions)}
    reasons: dict[tuple[str, str], str] = {}
    for row in _rows(quarantine, ["session_id", "demo_id", "stage", "reason", "kind"], sessions):
        if row["kind"] != "skipped":  # a file that is no demo: reported, not a quarantined demo
            reasons.setdefault((row["session_id"], row["demo_id"]), f"{row['stage']}: {row['reason']}")
    total = len(kept | set(reasons))
    share = len(reasons) / total if total else 0.0
    outcome = CheckOutcome(stats={"demos": total, "quarantined": len(reasons), "quarantined_share": share})
    if share > share_max:
        outcome.failed_sessions = {s for s, _ in reasons}
        outcome.failures.append(f"{share:.1%} of demos quarantined > budget {share_max:.1%}")
        outcome.failures += [
            f"session {s}" + (f", demo {d}" if d else " (whole session)") + f": {reason}"
            for (s, d), reason in sorted(reasons.items())
        ]
    return outcome
