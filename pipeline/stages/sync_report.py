"""sync_report stage: per session figures in `reports/sync/<session>/`.

- `contact_sheet.png`: frames with their colormapped tactile beside them (this module's);
- `sync.png`: the QR clock fit residuals and the tactile clock fit, drawn by
  `pipeline.sync.figures.plot_sync` from qr_decode's and align's outputs.
Cached per session like the other stages (a session's figures are redrawn only when its
samples or sync outputs change).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from touchwild.formats.session import find_sessions
from touchwild.pipeline.dataset.contact_sheet import write_contact_sheet
from touchwild.pipeline.dataset.handle import open_dataset
from touchwild.pipeline.session_cache import StageReport, run_sessions, session_files, source_fingerprint

CONTACT_SHEET = "contact_sheet.png"
SYNC_FIGURE = "sync.png"  # QR fit per demo (sightings inside lit intervals) and both pads' clock fits
CODE = ("touchwild.pipeline.stages.sync_report", "touchwild.pipeline.sync.figures", "touchwild.pipeline.dataset.contact_sheet")  # what draws


@dataclass(frozen=True)
class SyncFigureWork:
    """Picklable per-session figure work."""

    qr_dir: Path
    align_dir: Path
    samples: dict[str, list[tuple[str, Path]]]  # session id -> [(demo id, samples file)]
    frames_per_demo: int

    def __call__(self, session_dir: Path, tmp: Path) -> dict:
        from touchwild.pipeline.sync.figures import plot_sync  # the clock-fit figure lives with the sync code

        session_id = session_dir.name
        written = [plot_sync(self.qr_dir / session_id, self.align_dir / session_id, tmp / SYNC_FIGURE)]
        demos = self.samples.get(session_id, [])
        if demos:
            write_contact_sheet(demos, self.frames_per_demo, tmp / CONTACT_SHEET)
            written = [*written, tmp / CONTACT_SHEET]
        return {"figures": sorted(Path(p).name for p in written), "demos_on_sheet": len(demos)}


def run_sync_report(raw: Path, qr: Path, align: Path, dataset: Path, out: Path, frames_per_demo: int) -> StageReport:
    raw, qr, align, out = map(Path, (raw, qr, align, out))
    handle = open_dataset(dataset)
    samples: dict[str, list[tuple[str, Path]]] = {}
    for key, path in zip(handle.keys, handle.files()):
        session_id, demo_id = key.split("/", 1)
        samples.setdefault(session_id, []).append((demo_id, path))
    jobs = {}
    for session_dir in find_sessions(raw):
        sid = session_dir.name
        inputs = [p for folder in (qr / sid, align / sid) if folder.is_dir() for p in session_files(folder)]
        jobs[sid] = (session_dir, inputs + [p for _, p in samples.get(sid, [])])
    work = SyncFigureWork(qr, align, samples, frames_per_demo)
    return run_sessions("sync_report", jobs, out, {"frames_per_demo": frames_per_demo, "code": source_fingerprint(*CODE)}, work)
