"""A training stage resumes only what the same settings, data and code wrote."""

from __future__ import annotations

import importlib
import sys

from touchwild.pipeline.train_run import resume_only_the_same_run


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
