"""The dataset stage's work for one session, split per demo (see session_cache.SplitWork).

`units` reads both pad logs once, fits the session's calibration and writes the calibrated pad
frames for the demos to share; `unit` writes one demo's samples; `finish` collects the episode
rows and every quarantine entry (qr_decode's, align's and its own, in that order, in its own
`quarantine.json`) and checks that each video of the session is either an episode or quarantined.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from touchwild.formats.preprocess import ImagePrep
from touchwild.formats.quarantine import QuarantineEntry, read_quarantine, write_quarantine
from touchwild.formats.session import PAD_FILES, TRAJECTORY_FILE, demo_videos, list_session, read_session_meta
from touchwild.formats.stage_files import CLOCK_SUFFIX, PADS_FILE, PAIRS_SUFFIX
from touchwild.formats.tactile_csv import read_tactile_csv
from touchwild.formats.trajectory import TrajectoryFormatError, demo_poses, read_trajectory_report
from touchwild.formats.video import VideoFormatError
from touchwild.pipeline.dataset.calibration import fit_pad, sensor_scale
from touchwild.pipeline.dataset.config import DatasetParams
from touchwild.pipeline.dataset.samples import DemoLabels, PoseTrack, write_demo_samples
from touchwild.pipeline.dataset.upstream import (
    clock_summary,
    lead_in_end_frame,
    pad_summary,
    read_json,
    read_pairs,
)
from touchwild.pipeline.session_cache import DONE_FILE

EPISODES_FILE = "episodes.json"
CALIBRATION_FILE = "calibration.json"
_PADS = {"left": "_left.npy", "right": "_right.npy"}  # calibrated (N, 12, 32) frames shared by demos


def samples_file(demo_id: str) -> str:
    return f"{demo_id}.parquet"


@dataclass(frozen=True)
class DatasetSessionWork:
    """Picklable work object; the session's outputs of qr_decode and align are read by session id."""

    raw_root: Path
    qr_dir: Path
    align_dir: Path
    params: DatasetParams

    def units(self, session_dir: Path, tmp: Path) -> list[str]:
        meta = read_session_meta(session_dir)
        records = []
        for side, sensor_id in (("left", meta.sensors.left), ("right", meta.sensors.right)):
            log = read_tactile_csv(session_dir / PAD_FILES[side])
            calibration = fit_pad(self.raw_root, sensor_id, log.values, self.params.calibration)
            np.save(tmp / _PADS[side], calibration.apply(log.values))  # (N, 12, 32) float32 in [0, 1]
            records.append(
                {
                    **calibration.to_dict(),
                    "session_id": session_dir.name,
                    "side": side,
                    "scale_source": sensor_scale(self.raw_root, sensor_id, self.params.calibration).source,
                    "rows_kept": log.report.rows_kept,
                    "rows_removed": log.report.rows_removed,
                }
            )
        (tmp / CALIBRATION_FILE).write_text(json.dumps(records))
        align = self.align_dir / session_dir.name
        return [v.stem for v in demo_videos(session_dir) if (align / f"{v.stem}{PAIRS_SUFFIX}").is_file()]

    def unit(self, session_dir: Path, tmp: Path, demo_id: str) -> dict:
        meta = read_session_meta(session_dir)
        session_id = session_dir.name
        labels = DemoLabels(session_id, demo_id, meta.task_of(demo_id), meta.environment)
        video = next(v for v in demo_videos(session_dir) if v.stem == demo_id)
        pairs = read_pairs(self.align_dir / session_id / f"{demo_id}{PAIRS_SUFFIX}")
        left, right = (np.load(tmp / _PADS[side], mmap_mode="r") for side in ("left", "right"))
        out = tmp / samples_file(demo_id)
        poses, trajectory_problem, trajectory_rows_dropped = self._poses(session_dir, demo_id)
        clock = read_json(self.qr_dir / session_id / f"{demo_id}{CLOCK_SUFFIX}")
        first_frame = (
            lead_in_end_frame(clock, self.params.lead_in_margin_s) if self.params.skip_lead_in else 0
        )
        try:
            counts = write_demo_samples(
                out,
                labels,
                video,
                pairs,
                left,
                right,
                poses,
                ImagePrep(self.params.image_size_px, self.params.crop_fraction),
                self.params.jpeg_quality,
                self.params.row_group_rows,
                first_frame,
            )
        except VideoFormatError as error:
            out.unlink(missing_ok=True)
            return {"quarantine": _entry(demo_id, "dataset", video, str(error))}
        reason = counts.video_error or (
            None if counts.samples else f"none of align's {counts.pair_rows} pair rows gave a sample"
        )
        if reason:
            out.unlink(missing_ok=True)
            return {"quarantine": _entry(demo_id, "dataset", video, reason)}
        episode = self._episode_row(labels, counts, pairs, clock)
        if trajectory_problem:
            episode["flags"].append(
                "trajectory_rows_dropped" if trajectory_rows_dropped else "trajectory_unreadable"
            )
            episode["trajectory_problem"] = trajectory_problem
        episode["trajectory_rows_dropped"] = trajectory_rows_dropped
        return {"episode": episode}

    def finish(self, session_dir: Path, tmp: Path, results: dict[str, dict], errors: dict[str, str]) -> dict:
        session_id = session_dir.name
        for path in _PADS.values():
            (tmp / path).unlink(missing_ok=True)
        quarantine = read_quarantine(self.qr_dir / session_id) + read_quarantine(self.align_dir / session_id)
        if not (self.align_dir / session_id).is_dir():
            quarantine.append(
                _entry(
                    "",
                    "align",
                    self.align_dir / session_id,
                    "align wrote no output for this session; see its log",
                )
            )
        episodes = [r["episode"] for r in results.values() if "episode" in r]
        quarantine += [r["quarantine"] for r in results.values() if "quarantine" in r]
        quarantine += [_entry(demo, "dataset", session_dir, error) for demo, error in errors.items()]
        covered = {e.demo_id for e in quarantine if e.kind == "demo"} | {e["demo_id"] for e in episodes}
        whole_session = any(e.whole_session for e in quarantine)
        for video in demo_videos(session_dir):
            if video.stem not in covered and not whole_session:
                quarantine.append(
                    _entry(
                        video.stem, "dataset", video, "align wrote no pairs for this demo and gave no reason"
                    )
                )
        (tmp / EPISODES_FILE).write_text(json.dumps(episodes))
        write_quarantine(tmp, quarantine, keep_order=True)
        demos = len(list_session(session_dir).demo_ids)  # usable videos and quarantined ones
        kept = {e["demo_id"] for e in episodes}
        quarantined = (
            demos if whole_session else len({e.demo_id for e in quarantine if e.kind == "demo"} - kept)
        )
        return {
            "demos": demos,
            "episodes": len(episodes),
            "demos_quarantined": quarantined,
            "samples": sum(e["samples"] for e in episodes),
            "rows_dropped": sum(e["rows_without_frame"] + e["rows_without_tactile"] for e in episodes),
            "qr_uncertainty_ms_max": max((e["qr_uncertainty_ms"] for e in episodes), default=None),
            "qr_residual_p99_ms_max": max((e["qr_residual_p99_ms"] for e in episodes), default=None),
            "pad_drops": sum(e["pad_drops_left"] + e["pad_drops_right"] for e in episodes),
            "tactile_gap_samples": sum(e["tactile_gap_samples"] for e in episodes),
        }

    def _poses(self, session_dir: Path, demo_id: str) -> tuple[PoseTrack | None, str | None, int]:
        """The demo's trajectory (None without one), what is wrong with trajectory.csv (unreadable, or
        malformed rows of this demo dropped) and how many of its rows were dropped."""
        path = session_dir / TRAJECTORY_FILE
        if not path.is_file():
            return None, None, 0
        try:
            table, report = read_trajectory_report(path)
        except TrajectoryFormatError as error:  # poses are optional: keep the demo, flag it
            return None, str(error), 0
        frames, pose, width, valid = demo_poses(table, demo_id)
        track = PoseTrack(frames, pose, width, valid) if len(frames) else None
        return track, report.note(demo_id), report.bad_rows.get(demo_id, 0)

    def _episode_row(self, labels: DemoLabels, counts, pairs, clock_json: dict | None) -> dict:
        clock = clock_summary(clock_json)
        pads = read_json(self.align_dir / labels.session_id / PADS_FILE)
        done = read_json(self.align_dir / labels.session_id / DONE_FILE)
        left, right = (pad_summary(pads, done, labels.demo_id, side) for side in ("left", "right"))
        flags = [
            name
            for name, on in (
                ("tactile_gap", counts.tactile_gap_samples > 0),
                ("pad_drops", left["drops"] + right["drops"] > 0),
                ("rows_dropped", counts.rows_without_frame + counts.rows_without_tactile > 0),
                ("pose_partial", 0 < counts.samples_without_pose < counts.samples),
            )
            if on
        ]
        return {
            **vars(labels),
            "samples": counts.samples,
            "video_frames": counts.video_frames,
            "qr_codes": clock["qr_codes"],
            "qr_residual_p99_ms": clock["qr_residual_p99_ms"],
            "qr_uncertainty_ms": clock["qr_uncertainty_ms"],
            "qr_drift_ppm": clock["qr_drift_ppm"],
            "pad_drops_left": left["drops"],
            "pad_drops_right": right["drops"],
            "pad_residual_p99_ms_left": left["residual_p99_ms"],
            "pad_residual_p99_ms_right": right["residual_p99_ms"],
            "tactile_gap_samples": counts.tactile_gap_samples,
            "has_pose": counts.samples_without_pose < counts.samples,
            "flags": flags,
            "pair_rows": counts.pair_rows,
            "rows_in_lead_in": counts.rows_in_lead_in,
            "rows_without_frame": counts.rows_without_frame,
            "rows_without_tactile": counts.rows_without_tactile,
            "samples_without_pose": counts.samples_without_pose,
            "duration_s": counts.duration_s,
        }


def _entry(demo_id: str, stage: str, path: Path, reason: str) -> QuarantineEntry:
    return QuarantineEntry(demo_id, stage, str(path), reason)
