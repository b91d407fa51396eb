"""The loop's budget per cycle, summarised: p50 / p99 of observation age, inference time and slack."""

from __future__ import annotations

import numpy as np

KEYS = ("obs_age_ms", "inference_ms", "slack_ms")


def summarise(budget: list[dict]) -> dict:
    """Per key its p50 and p99 (slack: the p1, its worst side, as `slack_ms_p01`), the cycles over
    budget (slack < 0) and the rows dropped per chunk, over `budget` (the loop's per-chunk records)."""
    if not budget:
        return {"chunks": 0}
    out: dict = {"chunks": len(budget)}
    for key in KEYS:
        values = np.array([b[key] for b in budget], float)
        out[f"{key}_p50"] = float(np.percentile(values, 50))
        worst = 1 if key == "slack_ms" else 99
        out[f"{key}_p{worst:02d}"] = float(np.percentile(values, worst))
    out["over_budget"] = int(sum(b["slack_ms"] < 0 for b in budget))
    out["dropped_mean"] = float(np.mean([b["dropped"] for b in budget]))
    return out


def format_budget(summary: dict, rate_hz: float) -> str:
    if not summary.get("chunks"):
        return "budget: no chunk ran"
    return (
        f"budget at {rate_hz:g} Hz over {summary['chunks']} chunks: observation age p50 "
        f"{summary['obs_age_ms_p50']:.0f} / p99 {summary['obs_age_ms_p99']:.0f} ms, inference p50 "
        f"{summary['inference_ms_p50']:.0f} / p99 {summary['inference_ms_p99']:.0f} ms, slack p50 "
        f"{summary['slack_ms_p50']:.0f} / p1 {summary['slack_ms_p01']:.0f} ms, {summary['over_budget']} over "
        f"budget, {summary['dropped_mean']:.1f} rows dropped per chunk"
    )
