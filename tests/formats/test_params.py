"""The one config system: typed sections, errors naming file, key, value and range; profiles."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from touchwild.formats.params import ParamsError, load_section, read_params
from touchwild.pipeline.stages.qr_decode import QrDecodeParams
from touchwild.sim.batch import SimParams

REPO = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, key, needle",
    [
        (
            "qr_decode: {scan: {decode_width_px: wide}}",
            "qr_decode.scan.decode_width_px = 'wide'",
            "valid integer",
        ),
        ("qr_decode: {scan: {roi_margin: -3}}", "qr_decode.scan.roi_margin = -3", "allowed: >= 0, <= 10"),
        ("qr_decode: {workers: many}", "qr_decode.workers = 'many'", "valid integer"),
        (
            "qr_decode: {clock: {drift_prior_ppm: .inf}}",
            "qr_decode.clock.drift_prior_ppm = inf",
            "allowed: > 0, <= 10000000.0",
        ),
    ],
)
def test_a_wrong_type_or_range_names_file_key_value_and_range(tmp_path, text, key, needle):
    path = _write(tmp_path, text)
    with pytest.raises(ParamsError) as caught:
        load_section(QrDecodeParams, path, "qr_decode")
    assert str(caught.value).startswith(f"{path}: {key}")
    assert needle in str(caught.value)


def test_every_problem_of_a_section_is_listed_at_once(tmp_path):
    path = _write(tmp_path, "qr_decode: {scan: {roi_margin: -3, decode_width_px: 1}, bogus: 1}")
    with pytest.raises(ParamsError) as caught:
        load_section(QrDecodeParams, path, "qr_decode")
    assert len(caught.value.problems) == 3
    assert any(
        "qr_decode.bogus: unknown key; known keys here: clock, frame_time_tolerance_ms" in p
        for p in caught.value.problems
    )


def test_sections_are_frozen_and_default_without_a_file():
    params = load_section(QrDecodeParams, None, "qr_decode")
    assert params == QrDecodeParams()
    with pytest.raises(ValueError):
        params.workers = 3


def test_a_profile_extends_a_base_and_overrides_key_by_key(tmp_path):
    _write(
        tmp_path,
        "sim: {seed: 1, tasks: [a, b], clocks: {camera: {fps: 30.0}}}\nqr_decode: {workers: 2}\n",
        "base.yaml",
    )
    profiles = tmp_path / "profiles"
    profiles.mkdir()
    profile = _write(profiles, "extends: ../base.yaml\nsim: {tasks: [c], clocks: {pad: {rate_hz: 10.0}}}\n")
    data = read_params(profile)
    assert data["sim"] == {
        "seed": 1,
        "tasks": ["c"],
        "clocks": {"camera": {"fps": 30.0}, "pad": {"rate_hz": 10.0}},
    }
    sim = load_section(SimParams, profile, "sim")
    assert (sim.seed, sim.tasks, sim.clocks.camera.fps, sim.clocks.pad.rate_hz) == (1, ["c"], 30.0, 10.0)
    assert load_section(QrDecodeParams, profile, "qr_decode").workers == 2


def test_an_extends_loop_is_an_error(tmp_path):
    _write(tmp_path, "extends: b.yaml\n", "a.yaml")
    _write(tmp_path, "extends: a.yaml\n", "b.yaml")
    with pytest.raises(ParamsError, match="loops back"):
        read_params(tmp_path / "a.yaml")


def test_params_check_validates_the_repository_files():
    from touchwild.pipeline.cli import main

    for path in [REPO / "params.yaml", *sorted((REPO / "profiles").rglob("*.yaml"))]:
        result = CliRunner().invoke(main, ["params", "check", "--params", str(path)])
        assert result.exit_code == 0, result.output


def test_params_check_prints_every_error_of_every_section(tmp_path):
    from touchwild.pipeline.cli import main

    path = _write(
        tmp_path,
        "qr_decode: {scan: {roi_margin: -3}}\nalign: {workers: x}\nsim: {seed: z}\n"
        "env: {control_rate_hz: 0}\nchecks: {quarantine_share_max: 2}\ntypo_section: {}\n",
    )
    result = CliRunner().invoke(main, ["params", "check", "--params", str(path)])
    assert result.exit_code == 1
    for key in (
        "qr_decode.scan.roi_margin",
        "align.workers",
        "sim.seed",
        "env.control_rate_hz",
        "checks.quarantine_share_max",
        "typo_section: unknown section",
    ):
        assert key in result.output, result.output
    assert "6 problem(s)" in result.output


def test_params_show_prints_a_profile_merged_as_dvc_would_run_it(tmp_path):
    from touchwild.pipeline.cli import main

    profile = REPO / "profiles" / "paper.yaml"
    result = CliRunner().invoke(main, ["params", "show", "--params", str(profile)])
    assert result.exit_code == 0, result.output
    shown = yaml.safe_load(result.output)
    assert shown == read_params(profile) and "extends" not in shown
    assert shown["evaluate"]["episodes"] == 20 and shown["policy"]["runs"]  # its override, the base's runs
    bad = _write(tmp_path, "align: {workers: x}\n")
    result = CliRunner().invoke(main, ["params", "show", "--params", str(bad)])
    assert result.exit_code == 1 and "1 problem(s)" in result.output
