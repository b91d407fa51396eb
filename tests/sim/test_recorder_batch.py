"""`touchwild sim record`: plan from params.yaml, parallel generation, per-session cache."""

import yaml
from click.testing import CliRunner

from touchwild.formats.ground_truth import read_ground_truth
from touchwild.formats.session import find_sessions
from touchwild.pipeline.commands.sim import sim
from touchwild.sim.batch import SimParams, fingerprint, plan_jobs


def _params(tmp_path, **changes):
    section = {
        "tasks": ["cube_pick", "fluid_transfer"],
        "environments": ["office"],
        "demos_per_session": 1,
        "demo_duration_s": 0.5,
        "display_refresh_hz": [60.0, 144.0],
        "preroll_s": 0.2,
        "postroll_s": 0.2,
        "gap_s_range": [0.2, 0.3],
        "lead_in": {"hold_s_range": [0.2, 0.3], "remove_s": 0.1},
        "workers": 2,
        **changes,
    }
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"other_stage": {"x": 1}, "sim": section}))
    return path


def _record(params, out):
    result = CliRunner().invoke(sim, ["record", "--params", str(params), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return result.output


def test_generate_cache_and_prune(tmp_path):
    out = tmp_path / "raw"
    params = _params(tmp_path)
    _record(params, out)
    sessions = find_sessions(out)
    assert [s.name for s in sessions] == ["sim-cube_pick-office-00", "sim-fluid_transfer-office-00"]
    hz = [read_ground_truth(s).meta["display"]["refresh_hz"] for s in sessions]
    assert hz == [60.0, 144.0]  # display cases cycle over sessions
    stamps = {s.name: (s / "tactile_left.csv").stat().st_mtime_ns for s in sessions}

    real = out / "my-real-session"  # a recording without ground truth is never touched
    real.mkdir()
    (real / "session.yaml").write_text("session_id: my-real-session\n")
    assert "0 session(s) to generate" in _record(params, out)
    assert {
        s.name: (s / "tactile_left.csv").stat().st_mtime_ns for s in find_sessions(out) if s != real
    } == stamps

    killed = out / ".sim-cube_pick-office-00.abc123.tmp"  # a run killed mid-write leaves its temp folder
    (killed / "ground_truth").mkdir(parents=True)
    output = _record(_params(tmp_path, tasks=["cube_pick"]), out)
    assert "interrupted" in output and not killed.exists()
    assert "removed" in output and "sim-fluid_transfer-office-00" in output
    assert sorted(p.name for p in out.iterdir()) == ["my-real-session", "sim-cube_pick-office-00"]
    assert (out / "sim-cube_pick-office-00" / "tactile_left.csv").stat().st_mtime_ns == stamps[
        "sim-cube_pick-office-00"
    ]


def test_fingerprint_changes_with_config_only():
    params = SimParams()
    jobs = plan_jobs(params)
    again = plan_jobs(SimParams())
    assert [fingerprint(params, j) for j in jobs] == [fingerprint(params, j) for j in again]
    longer = SimParams(demo_duration_s=7.0)
    assert all(fingerprint(longer, j) != fingerprint(params, j) for j in jobs)
    # a session's seed depends on its id, not on what else is planned
    fewer = plan_jobs(SimParams(tasks=["test_tube_collection"]))
    by_id = {j.session_id: j.seed for j in jobs}
    assert all(by_id[j.session_id] == j.seed for j in fewer)


def test_bad_params_are_named(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"sim": {"demos_per_sesion": 2}}))
    result = CliRunner().invoke(sim, ["record", "--params", str(path), "--out", str(tmp_path / "raw")])
    assert result.exit_code != 0 and "demos_per_sesion" in result.output
    path.write_text(yaml.safe_dump({"dataset": {}}))
    result = CliRunner().invoke(sim, ["record", "--params", str(path), "--out", str(tmp_path / "raw")])
    assert result.exit_code != 0 and "sim:" in result.output


def test_session_count_cycles_over_combinations():
    jobs = plan_jobs(SimParams(tasks=["cube_pick"], environments=["lab", "office"], sessions=3))
    assert [j.session_id for j in jobs] == [
        "sim-cube_pick-lab-00",
        "sim-cube_pick-office-00",
        "sim-cube_pick-lab-01",
    ]
    assert [j.display_refresh_hz for j in jobs] == [60.0, 144.0, 60.0]
    jobs = plan_jobs(SimParams(tasks=["a", "b", "c"], environments=["x", "y"], sessions=7))
    assert [j.session_id for j in jobs] == [
        "sim-a-x-00",
        "sim-b-y-00",
        "sim-c-x-00",  # every task once ...
        "sim-a-y-00",
        "sim-b-x-00",
        "sim-c-y-00",  # ... then the other env
        "sim-a-x-01",
    ]


def test_code_fingerprint_covers_only_the_sources_code():
    from touchwild.sim.batch import code_fingerprint

    assert code_fingerprint("procedural") != code_fingerprint(
        "mujoco"
    )  # the world's package counts for mujoco only
    assert code_fingerprint("procedural") == code_fingerprint("procedural")
