"""The paper's downstream tasks: stage columns, stage logic, and the scripted experts' success."""

import numpy as np
import pytest

from touchwild.sim.source import DemoSpec
from touchwild.sim.world.downstream import STAGES, WHOLE_TASK
from touchwild.sim.world.mjcf import Part
from touchwild.sim.world.source import MujocoDemoSource
from touchwild.sim.world.tasks import REGISTRY, get_task
from touchwild.sim.world.tasks.base import Scene

PAPER_COLUMNS = {  # the results table of the paper, per task, in order
    "test_tube_collection": ("Grasp", "Reorient", "Insert", "Whole Task"),
    "pencil_insertion": ("Reorient", "Insert", "Whole Task"),
    "fluid_transfer": ("Acquire", "Transfer", "Expel", "Whole Task"),
    "whiteboard_erasing": ("First Erase", "Second Erase", "Whole Task"),
}


def test_stages_are_the_papers_columns_and_the_tasks_are_registered():
    assert STAGES == PAPER_COLUMNS
    assert set(PAPER_COLUMNS) <= set(REGISTRY)


def test_whole_task_is_every_stage_stages_latch_and_undecided_fails():
    task = get_task("fluid_transfer")
    scene = Scene(Part(), None, "pipette")
    assert task.results(scene) == dict.fromkeys(PAPER_COLUMNS["fluid_transfer"], False)
    task.decide(scene, "Acquire", True)
    task.decide(scene, "Transfer", True)
    assert task.results(scene) == {"Acquire": True, "Transfer": True, "Expel": False, WHOLE_TASK: False}
    task.decide(scene, "Expel", True)
    task.decide(scene, "Acquire", False)  # the first decision stands
    assert task.results(scene)[WHOLE_TASK] is True and task.results(scene)["Acquire"] is True
    other = Scene(Part(), None, "pipette")  # stages are scored independently, as the paper's table
    task.decide(other, "Acquire", False)
    task.decide(other, "Expel", True)
    assert task.results(other) == {"Acquire": False, "Transfer": False, "Expel": True, WHOLE_TASK: False}


def run_expert(task_name: str, seed: int, environment: str = "lab") -> dict[str, bool]:
    """Play the recorded-demo expert (plan + privileged refinement) without rendering."""
    task = get_task(task_name)
    source = MujocoDemoSource(DemoSpec(task_name, environment, seed, task.demo_duration_s))
    for t in np.arange(0.5, task.demo_duration_s + 1e-9, 0.5):
        source.advance(float(t))
        if task.end_reason(source.scene) is not None:
            break
    return task.results(source.scene)


@pytest.mark.parametrize("task", sorted(PAPER_COLUMNS))
def test_expert_succeeds_at_every_stage_on_a_seed(task):
    assert run_expert(task, 0) == dict.fromkeys(PAPER_COLUMNS[task], True)


@pytest.mark.slow
@pytest.mark.parametrize("task", sorted(PAPER_COLUMNS))
def test_expert_succeeds_on_nine_of_ten_seeds_at_every_stage(task):
    """10 seeds in different environments: each column at least 90% (one failure allowed)."""
    from touchwild.sim.world import ENVIRONMENTS

    runs = [run_expert(task, seed, ENVIRONMENTS[seed % len(ENVIRONMENTS)]) for seed in range(1, 11)]
    rates = {column: np.mean([r[column] for r in runs]) for column in PAPER_COLUMNS[task]}
    assert min(rates.values()) >= 0.9, rates


def test_a_fixed_seed_gives_the_same_demo_twice_and_seeds_differ():
    def trace(seed):
        source = MujocoDemoSource(DemoSpec("pencil_insertion", "lab", seed, 6.0))
        rows = []
        for t in (0.5, 2.0, 4.0):
            source.advance(t)
            rows.append((source.pose(), source.tactile_counts(), source.state()))
        return rows

    a, b, c = trace(3), trace(3), trace(4)
    for (pa, ta, sa), (pb, tb, sb) in zip(a, b):
        assert np.array_equal(pa, pb) and np.array_equal(ta, tb) and sa == sb
    assert not np.array_equal(a[-1][0], c[-1][0])


@pytest.mark.slow
def test_bench_probe_reads_the_hidden_variable_from_touch():
    """`touchwild bench probe --task fluid_transfer`: tactile predicts the bulb's compression."""
    from click.testing import CliRunner

    from touchwild.pipeline.cli import main

    result = CliRunner().invoke(
        main, ["bench", "probe", "--task", "fluid_transfer", "--demos", "6"], catch_exceptions=False
    )
    assert result.exit_code == 0, result.output
    (row,) = [
        line.split("bulb_compression_mm", 1)[1]
        for line in result.output.replace("\r", "\n").splitlines()
        if "bulb_compression_mm" in line
    ]
    tactile, pixels, cnn = (float(v) for v in row.split()[1:4])
    assert tactile > 0.7 and tactile > max(pixels, cnn) + 0.2, row


def test_drawn_volume_is_the_released_compression_times_the_bulb_displacement():
    """Closed form: a squeeze to c_peak under water then a release to c_hold draws
    ML_PER_M * (c_peak - c_hold) minus the meniscus dead band crossed both ways."""
    from touchwild.sim.world.downstream.fluid import MENISCUS_ML, ML_PER_M

    task = get_task("fluid_transfer")
    source = MujocoDemoSource(DemoSpec("fluid_transfer", "lab", 3, task.demo_duration_s))
    peak, t = 0.0, 0.0
    while task.decided(source.scene, "Acquire") is None:
        t += 0.01
        source.advance(t)
        peak = max(peak, source.scene.extras["compression_m"])
    drawn, held = source.scene.extras["drawn_ml"], source.scene.extras["compression_m"]
    assert drawn == pytest.approx(ML_PER_M * (peak - held) - 2 * MENISCUS_ML, abs=0.03)
    assert 1.0 <= drawn <= 2.5
