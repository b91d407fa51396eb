"""The dataset card (`README.md` in the dataset folder) and the stage's metrics, from one summary."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass
class DatasetSummary:
    """Counts that add up: `demos = episodes + demos_quarantined + demos_unaccounted` (the last must be 0)."""

    sessions: int
    demos: int
    episodes: int
    demos_quarantined: int
    demos_unaccounted: int
    samples: int
    rows_dropped: int
    rows_in_lead_in: int
    by_task: dict[str, dict] = field(default_factory=dict)
    by_environment: dict[str, dict] = field(default_factory=dict)
    sync: dict[str, float] = field(default_factory=dict)
    quarantine_by_stage: dict[str, int] = field(default_factory=dict)
    quarantine_reasons: list[tuple[str, str, int]] = field(default_factory=list)  # (stage, reason, count)
    flags: dict[str, int] = field(default_factory=dict)  # episodes per flag
    notes: list[str] = field(default_factory=list)  # problems of kept episodes, e.g. an unreadable trajectory
    skipped_files: int = 0  # files and folders under the raw root that are no demo and were not read
    skipped: list[str] = field(default_factory=list)  # their reasons (each names the path)
    input_fingerprint: str = (
        ""  # sha256 over every session's inputs (raw bytes, upstream outputs, params, code)
    )

    def metrics(self) -> dict:
        data = asdict(self)
        for name in ("quarantine_reasons", "notes", "skipped", "input_fingerprint"):
            data.pop(name)
        return data


def summarize(
    episodes: list[dict], quarantine: list[dict], demos_per_session: dict[str, int]
) -> DatasetSummary:
    in_dataset = {(e["session_id"], e["demo_id"]) for e in episodes}
    skipped = [q for q in quarantine if q.get("kind") == "skipped"]
    quarantine = [q for q in quarantine if q.get("kind") != "skipped"]
    whole = {q["session_id"] for q in quarantine if not q["demo_id"]}
    quarantined = {
        (q["session_id"], q["demo_id"]) for q in quarantine if q["demo_id"] and q["session_id"] not in whole
    } - in_dataset
    demos_quarantined = len(quarantined) + sum(demos_per_session.get(s, 0) for s in whole)
    demos = sum(demos_per_session.values())
    return DatasetSummary(
        sessions=len(demos_per_session),
        demos=demos,
        episodes=len(episodes),
        demos_quarantined=demos_quarantined,
        demos_unaccounted=demos - len(episodes) - demos_quarantined,
        samples=sum(e["samples"] for e in episodes),
        rows_dropped=sum(e["rows_without_frame"] + e["rows_without_tactile"] for e in episodes),
        rows_in_lead_in=sum(e["rows_in_lead_in"] for e in episodes),
        by_task=_group(episodes, "task"),
        by_environment=_group(episodes, "environment"),
        sync=_sync(episodes),
        quarantine_by_stage=dict(Counter(q["stage"] for q in quarantine)),
        quarantine_reasons=[
            (stage, reason, n)
            for (stage, reason), n in Counter(
                (q["stage"], _short(q["reason"])) for q in quarantine
            ).most_common(20)
        ],
        flags=dict(sorted(Counter(flag for e in episodes for flag in e["flags"]).items())),
        notes=[
            f"{e['session_id']}/{e['demo_id']}: {e['trajectory_problem']}"
            for e in episodes
            if e.get("trajectory_problem")
        ],
        skipped_files=len(skipped),
        skipped=sorted(q["reason"] for q in skipped),
    )


def _group(episodes: list[dict], key: str) -> dict[str, dict]:
    groups: dict[str, dict] = defaultdict(lambda: {"episodes": 0, "samples": 0, "duration_s": 0.0})
    for e in episodes:
        group = groups[e[key]]
        group["episodes"] += 1
        group["samples"] += e["samples"]
        group["duration_s"] = round(group["duration_s"] + e["duration_s"], 3)
    return dict(sorted(groups.items()))


def _sync(episodes: list[dict]) -> dict[str, float]:
    """Median and worst of the per-demo sync figures (NaN-free: demos without a figure are skipped)."""
    out: dict[str, float] = {}
    for name in (
        "qr_residual_p99_ms",
        "qr_uncertainty_ms",
        "pad_residual_p99_ms_left",
        "pad_residual_p99_ms_right",
    ):
        values = np.array([e[name] for e in episodes if e.get(name) is not None], float)
        values = values[np.isfinite(values)]
        if len(values):
            out[f"{name}_median"] = round(float(np.median(values)), 4)
            out[f"{name}_max"] = round(float(values.max()), 4)
    out["pad_drops"] = int(sum(e["pad_drops_left"] + e["pad_drops_right"] for e in episodes))
    out["tactile_gap_samples"] = int(sum(e["tactile_gap_samples"] for e in episodes))
    return out


def _short(reason: str) -> str:
    return reason if len(reason) <= 160 else reason[:157] + "..."


def render_card(summary: DatasetSummary) -> str:
    """Markdown dataset card."""
    lines = [
        "# touchwild dataset",
        "",
        "Aligned visuo-tactile samples (224x224 JPEG + calibrated 24x32 tactile, "
        "left pad rows 0-11, right 12-23), "
        "hive-partitioned by task under `samples/`; one row per demo in `episodes.parquet`; "
        "every quarantined demo "
        "with its stage and reason in `quarantine.parquet`; per-sensor calibration in `calibration/`. "
        "Read it with `touchwild.formats.dataset.open_dataset` (training: `touchwild.models.reader`).",
        "",
        "## Counts",
        "",
        f"- sessions: {summary.sessions}",
        f"- demos: {summary.demos} = {summary.episodes} in the dataset "
        f"+ {summary.demos_quarantined} quarantined"
        + (f" + {summary.demos_unaccounted} UNACCOUNTED" if summary.demos_unaccounted else ""),
        f"- samples: {summary.samples} "
        f"(pair rows left out of kept demos: {summary.rows_in_lead_in} in the QR lead-in, "
        f"{summary.rows_dropped} without a frame or tactile row)",
        "",
    ]
    for title, groups in (("task", summary.by_task), ("environment", summary.by_environment)):
        lines += [
            f"### Per {title}",
            "",
            f"| {title} | episodes | samples | duration (s) |",
            "| --- | ---: | ---: | ---: |",
        ]
        lines += [
            f"| {name} | {g['episodes']} | {g['samples']} | {g['duration_s']:.1f} |"
            for name, g in groups.items()
        ]
        lines.append("")
    if summary.flags:
        lines += [
            "### Flags on kept episodes",
            "",
            *[f"- {flag}: {n}" for flag, n in summary.flags.items()],
            "",
        ]
    lines += [f"- {note}" for note in summary.notes] + ([""] if summary.notes else [])
    lines += ["## Sync quality", "", "| figure | value |", "| --- | ---: |"]
    lines += [f"| {name} | {value} |" for name, value in summary.sync.items()]
    lines += ["", "## Quarantine", ""]
    if not summary.quarantine_reasons:
        lines.append("Nothing quarantined.")
    else:
        lines += [
            "- by stage: "
            + ", ".join(f"{stage}: {n}" for stage, n in sorted(summary.quarantine_by_stage.items())),
            "",
            "| stage | reason | entries |",
            "| --- | --- | ---: |",
        ]
        lines += [
            f"| {stage} | {reason.replace('|', '/')} | {n} |"
            for stage, reason, n in summary.quarantine_reasons
        ]
    if summary.input_fingerprint:
        lines += ["", "## Inputs", ""]
        lines.append(
            f"- input fingerprint: `{summary.input_fingerprint}` (sha256 of every session's inputs, params "
            "and code; also in `episodes.parquet`'s metadata)"
        )
    lines += ["", "## Skipped (not read)", ""]
    if not summary.skipped:
        lines.append("Nothing skipped: every file under the raw root is a demo video or a session file.")
    lines += [f"- {reason}" for reason in summary.skipped]
    return "\n".join(lines) + "\n"
