"""evaluate stage: closed-loop rollouts of one policy in its simulated task (`evaluate@<evaluation>`).

An evaluation names a policy run (its folder, `--policy out/policy/<run>`), which of its weights
(the EMA policy at the end, or a kept epoch) and, for the new-sensors table, pads the world has
never used. It runs `evaluate.episodes` episodes in `touchwild.sim.make(task, seed)` on seeds
`seed_start + i`, first checking them against the seeds of every demo the policy trained or
validated on (the sessions' ground truth under `--raw`), spread over `evaluate.workers`
processes, keeping the frames of the first success and the first failure for their videos.
Writes `<out>/episodes.parquet` (one row per episode: each paper column, Whole Task, end reason,
duration, policy and simulator time), `<out>/summary.json` (each column's success rate with its
95 % Wilson interval, end-reason counts, throughput) and the videos to `--figures`.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Literal

import click
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.pipeline.stage_record import Stage, StageRun, variant_entry
from touchwild.sim.env import EnvConfig

WEIGHTS = re.compile(r"^(ema|epoch_[0-9]+)$")


class EvaluationParams(Params):
    """One `evaluate@<evaluation>`."""

    policy: str  # a policy.runs name (dvc.yaml: --policy out/policy/<it>); required by dvc.yaml
    weights: str = Field("ema", pattern=WEIGHTS.pattern)  # ema: the final EMA policy; epoch_<e>: a kept epoch
    sensor_ids: tuple[str, str] | None = None  # pads the policy never saw (the new-sensors table)
    # this evaluation's own, where it differs from the section's (None: the section's): validation
    # seeds beside the final ones in one profile, or another number of executed steps
    episodes: int | None = Field(None, ge=1)
    seed_start: int | None = Field(None, ge=0)
    execute_steps: int | None = Field(None, ge=1)
    # how the policy samples its chunks (None: DDIM at its own diffusion.inference_steps): the
    # inference lever, DDPM's ancestral steps or DDIM over more or fewer steps
    sampler: Literal["ddim", "ddpm"] | None = None
    inference_steps: int | None = Field(None, ge=1)


class EvaluateParams(Params):
    """The `evaluate:` section of params.yaml (docs/evaluation.md)."""

    episodes: int = Field(20, ge=1)  # per evaluation (the paper: 20)
    seed_start: int = Field(1_000_000, ge=0)  # episode i uses seed_start + i
    execute_steps: int = Field(8, ge=1)  # actions run from each predicted chunk of 16
    workers: int = Field(0, ge=0)  # processes; 0 = every core
    videos: bool = True  # one success and one failure, where both exist
    env: EnvConfig = EnvConfig()  # the closed-loop env; image_size_px follows the policy
    runs: dict[str, EvaluationParams] = Field(min_length=1)

    def run(self, name: str | None) -> EvaluationParams:
        """The evaluation `name` with the section's episodes, seed_start and execute_steps where it
        gives none of its own."""
        spec = variant_entry(self.runs, name, "evaluation", "evaluate.runs")
        shared = ("episodes", "seed_start", "execute_steps")
        return spec.model_copy(update={k: getattr(self, k) for k in shared if getattr(spec, k) is None})


def weights_file(policy_dir: Path, weights: str) -> Path:
    """The policy file an evaluation loads: `policy_ema.safetensors` or `epochs/epoch_<e>.safetensors`."""
    if weights == "ema":
        return Path(policy_dir) / "policy_ema.safetensors"
    return Path(policy_dir) / "epochs" / f"epoch_{int(weights.removeprefix('epoch_')):03d}.safetensors"


def training_seeds(raw: Path, keys: list[str]) -> dict[int, str]:
    """Demo seed -> episode key, for the simulated demos among `keys` ("session/demo") under `raw`
    (their ground truth says each demo's seed; real sessions have none)."""
    from touchwild.formats.ground_truth import session_truths

    wanted = {}
    for key in keys:
        session, demo = key.split("/", 1)
        wanted.setdefault(session, set()).add(demo)
    seeds = {}
    for session, (_, meta) in session_truths(Path(raw)).items():
        for demo in meta.get("demos", []):
            if demo.get("demo_id") in wanted.get(session, ()) and "seed" in demo:
                seeds[int(demo["seed"])] = f"{session}/{demo['demo_id']}"
    return seeds


def main(run: StageRun) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from touchwild.formats.atomic import atomic_path, atomic_write_text
    from touchwild.models.policy.config import read_policy_config
    from touchwild.pipeline.commands.metrics_file import write_metrics
    from touchwild.pipeline.evaluate.rollouts import RolloutJob, run_episodes
    from touchwild.pipeline.evaluate.video import write_video
    from touchwild.pipeline.tracking import stage_run

    params: EvaluateParams = run.params
    name, spec = run.variant, params.run(run.variant)
    policy_dir, out = Path(run.inputs["policy"]), Path(run.out)
    path = weights_file(policy_dir, spec.weights)
    try:
        config = read_policy_config(path)  # the header only: the workers load the weights
        data = json.loads((policy_dir / "data.json").read_text())
    except (FileNotFoundError, ValueError) as error:
        raise click.ClickException(
            f"evaluate@{name}: {error} (run `dvc repro policy@{spec.policy}`)"
        ) from error
    task = data["task"]
    seeds = [spec.seed_start + i for i in range(spec.episodes)]
    used = training_seeds(Path(run.inputs["raw"]), data["train"] + data["val"])
    if clash := sorted(set(seeds) & used.keys()):
        raise click.ClickException(
            f"evaluate@{name}: seeds {clash[:5]} are training demos' "
            f"({', '.join(used[s] for s in clash[:5])}); move evaluate.seed_start "
            f"(or evaluate.runs.{name}.seed_start)"
        )
    changes = {
        "image_size_px": config.vision_tactile.vision.image_size_px,
        "obs_horizon": config.obs_horizon,
    }
    if spec.sensor_ids is not None:
        changes["sensor_ids"] = spec.sensor_ids
    env = params.env.model_copy(update=changes)
    sampler = None
    if spec.sampler is not None or spec.inference_steps is not None:
        sampler = (spec.sampler or "ddim", spec.inference_steps or config.diffusion.inference_steps)
    job = RolloutJob(path, task, env, spec.execute_steps, sampler)
    click.echo(f"evaluate@{name}: {task}, {path}, {len(seeds)} episodes from seed {seeds[0]}")
    logged = {"evaluate": params.model_dump(exclude={"runs"}), "evaluation": spec.model_dump(), "task": task}
    with stage_run(f"evaluate@{name}", params=logged) as tracked:
        tracked.tag_input("policy", data["data_hash"])
        start = time.perf_counter()
        record = set(seeds) if params.videos and run.figures is not None else set()
        results, videos = [], {}
        for result in _with_progress(run_episodes(job, seeds, record, params.workers), len(seeds), name):
            label = "success" if result.stages["Whole Task"] else "failure"
            if result.frames and label not in videos:  # the first of each: one success, one failure
                videos[label] = (result.seed, result.frames)
            result.frames = []
            results.append(result)
        wall = time.perf_counter() - start
        columns = list(results[0].stages)
        rows = [_row(r, columns) for r in results]
        with atomic_path(out / "episodes.parquet") as tmp:
            pq.write_table(pa.Table.from_pylist(rows), tmp)
        summary = _summary(results, columns, wall, name, spec, job)
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
        tracked.log_metrics(
            {f"success/{c}": summary["columns"][c]["rate"] for c in columns}
            | {"episodes_per_min": summary["episodes_per_min"], "policy_share": summary["policy_share"]}
        )
        tracked.log_artifact(out / "summary.json")
        for label, (seed, frames) in videos.items():
            video = Path(run.figures) / f"{label}_seed{seed}.mp4"
            tracked.log_artifact(write_video(frames, video, env.control_rate_hz, f"{name} seed {seed}"))
    write_metrics(run.metrics, {c: summary["columns"][c]["rate"] for c in columns})  # counts: summary.json
    whole = summary["columns"]["Whole Task"]
    interval = f"[{whole['low']:.2f}, {whole['high']:.2f}]"
    click.echo(
        f"evaluate@{name}: Whole Task {whole['successes']}/{whole['n']} {interval}, "
        f"{summary['episodes_per_min']:.1f} episodes/min, "
        f"{100 * summary['policy_share']:.0f} % in the policy -> {out}"
    )


def _with_progress(results, total: int, name: str):
    from tqdm import tqdm

    yield from tqdm(results, total=total, desc=f"evaluate@{name}", unit="episode")


def _row(result, columns: list[str]) -> dict:
    return {
        "seed": result.seed,
        **{column: result.stages[column] for column in columns},
        "end_reason": result.end_reason,
        "duration_s": result.duration_s,
        "steps": result.steps,
        "chunks": result.chunks,
        "policy_s": result.policy_s,
        "sim_s": result.sim_s,
    }


def _summary(results, columns: list[str], wall: float, name: str, spec: EvaluationParams, job) -> dict:
    from collections import Counter

    from touchwild.pipeline.evaluate.stats import wilson

    n = len(results)
    policy_s, sim_s = sum(r.policy_s for r in results), sum(r.sim_s for r in results)
    return {
        "evaluation": name,
        "task": job.task,
        **spec.model_dump(),
        "episodes": n,
        "seeds": [r.seed for r in results],
        "columns": {c: wilson(sum(r.stages[c] for r in results), n).as_dict() for c in columns},
        "end_reasons": dict(Counter(r.end_reason for r in results)),
        "mean_duration_s": sum(r.duration_s for r in results) / n,
        "episodes_per_min": 60 * n / wall,
        "policy_share": policy_s / max(policy_s + sim_s, 1e-9),
        "rollout": job.to_dict(),  # what `touchwild view --evaluation` replays an episode with
    }


STAGE = Stage(
    name="evaluate",
    help="Closed-loop rollouts of one policy in its simulated task (params.yaml evaluate.runs).",
    main=main,
    inputs=("policy", "raw"),
    params=EvaluateParams,
    code=(
        "touchwild.pipeline.stages.evaluate",
        "touchwild.pipeline.evaluate",
        "touchwild.sim",
        "touchwild.models",
        "touchwild.formats",
    ),
    variants=True,
    figures=True,
)
