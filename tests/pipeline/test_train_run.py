"""A training stage resumes only what the same settings, data and code wrote, and draws its steps."""

from __future__ import annotations

import importlib
import sys

from touchwild.pipeline.train_run import StepProgress, resume_only_the_same_run


def test_changed_code_starts_afresh_and_the_same_code_resumes(tmp_path, monkeypatch):
    package = tmp_path / "src" / "toy_training_code"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("LR = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    importlib.invalidate_caches()
    out, identity, code = (
        tmp_path / "out",
        {"train": {"epochs": 2}, "data_hash": "abc"},
        ("toy_training_code",),
    )

    resume_only_the_same_run(out, identity, code)
    (out / "checkpoint").write_text("step 7")
    resume_only_the_same_run(out, identity, code)
    assert (out / "checkpoint").is_file()  # the same run: its checkpoints stay for the resume

    (package / "__init__.py").write_text("LR = 2\n")
    resume_only_the_same_run(out, identity, code)
    assert not (out / "checkpoint").exists()  # other code: afresh
    sys.modules.pop("toy_training_code", None)


class _Recorder:
    def __init__(self):
        self.calls = []

    def log_metrics(self, metrics, step):
        self.calls.append((step, metrics))


def test_step_progress_forwards_every_call_and_draws_the_steps(capsys):
    recorder = _Recorder()
    with StepProgress(recorder, total_steps=40, desc="policy@tube") as progress:
        progress.log_metrics({"loss": 0.5, "lr": 1e-3}, step=10)
        progress.log_metrics({"val_loss": 0.4}, step=10)
        progress.log_metrics({"loss": 0.25}, step=30)  # a resumed run's first log jumps ahead too
        assert progress.bar.n == 30
    assert recorder.calls == [(10, {"loss": 0.5, "lr": 1e-3}), (10, {"val_loss": 0.4}), (30, {"loss": 0.25})]
    drawn = capsys.readouterr().err
    assert "policy@tube" in drawn and "30/40" in drawn and "loss=0.2500" in drawn
