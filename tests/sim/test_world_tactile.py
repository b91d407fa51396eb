"""The pad model on its own: footprint, response, sensor identity, baseline (no MuJoCo)."""

import numpy as np
import pytest

from touchwild.sim.world.tactile import (
    ADC_MAX,
    TactileConfig,
    TactileSensor,
    force_map,
    sensor_seed,
    taxel_centres_m,
)


def test_footprint_conserves_force_and_halves_on_the_edge():
    rows, cols = taxel_centres_m()
    centre = force_map(np.array([[0.0, 0.0]]), np.array([2.0]))  # (12, 32)
    assert centre.sum() == pytest.approx(2.0, rel=1e-6)
    # a contact exactly on the pad's long edge: half of its Gaussian lies off the pad
    edge_y = rows[-1] + 0.001
    edge = force_map(np.array([[edge_y, 0.0]]), np.array([2.0]))
    assert edge.sum() == pytest.approx(1.0, rel=1e-3)
    # the force lands under the contact: taxel (row 9, col 24) for a contact on its centre
    spot = force_map(np.array([[rows[9], cols[24]]]), np.array([1.0]))
    assert np.unravel_index(spot.argmax(), spot.shape) == (9, 24)


def test_flat_contact_fills_its_rectangle_evenly():
    corners = np.array([[-0.004, -0.010], [0.004, -0.010], [0.004, 0.010], [-0.004, 0.010]])
    forces = force_map(corners, np.full(4, 1.5), np.zeros(4, int))  # (12, 32), 6 N in all
    assert forces.sum() == pytest.approx(6.0, rel=1e-6)
    # inside, away from the blurred rim: 6 N over 8 x 20 mm, so 6 / 40 N on each 2 x 2 mm taxel
    np.testing.assert_allclose(forces[5:7, 13:19], 6.0 / 40, rtol=0.02)
    assert forces[0].max() < 1e-3 and forces[:, 0].max() < 1e-3  # nothing far outside
    # a tilted contact (more force at +z) puts more of it there, and keeps the total
    tilted = force_map(corners, np.array([0.5, 0.5, 2.5, 2.5]), np.zeros(4, int))
    assert tilted.sum() == pytest.approx(6.0, rel=1e-6) and tilted[:, 16:].sum() > 1.5 * tilted[:, :16].sum()


def test_line_contact_lies_along_its_segment():
    ends = np.array([[0.0, -0.02], [0.0, 0.02]])
    forces = force_map(ends, np.array([2.0, 2.0]), np.zeros(2, int))
    assert forces.sum() == pytest.approx(4.0, rel=1e-6)
    column = forces[:, 16]
    assert column.argmax() in (5, 6) and column[[0, 11]].max() < 0.02 * column.max()


def test_hill_response_closed_form():
    cfg = TactileConfig(neighbour_crosstalk=0.0, electrode_crosstalk=0.0)
    sensor = TactileSensor("pad-X", cfg)
    forces = np.full((12, 32), cfg.half_response_n)
    expected = 0.5 * sensor.gain * cfg.span_fraction * (ADC_MAX - sensor.baseline)
    np.testing.assert_allclose(sensor.response(forces), expected, rtol=1e-9)


def test_response_rises_and_saturates():
    sensor = TactileSensor("pad-L0")
    levels = []
    for f in (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0):
        forces = np.zeros((12, 32))
        forces[6, 16] = f
        levels.append(float(sensor.response(forces)[6, 16]))
    steps = np.diff(levels)  # each doubling adds counts; past half response fewer and fewer
    assert np.all(steps > 0) and np.all(np.diff(steps[2:]) < 0)
    cap = sensor.gain[6, 16] * sensor.cfg.span_fraction * (ADC_MAX - sensor.baseline[6, 16])
    assert levels[-1] < cap and levels[-1] > 0.9 * cap
    assert sensor.read(np.full((12, 32), 50.0), None).max() <= ADC_MAX


def test_unloaded_pad_reads_its_baseline_within_noise():
    sensor = TactileSensor("pad-L0")
    rng = np.random.default_rng(0)
    frames = np.stack([sensor.read(np.zeros((12, 32)), rng) for _ in range(200)]).astype(
        float
    )  # (200, 12, 32)
    bound = 6 * sensor.cfg.noise_counts + 0.5
    assert np.all(np.abs(frames - sensor.baseline) <= bound)
    assert frames.dtype == float and frames.max() <= ADC_MAX
    noiseless = sensor.read(np.zeros((12, 32)), None)
    assert noiseless.dtype == np.uint16
    np.testing.assert_array_equal(noiseless, np.rint(sensor.baseline))


def test_sensor_ids_fix_gain_maps():
    a, a_again, b = TactileSensor("pad-L0"), TactileSensor("pad-L0"), TactileSensor("pad-L1")
    np.testing.assert_array_equal(a.gain, a_again.gain)
    np.testing.assert_array_equal(a.baseline, a_again.baseline)
    assert np.abs(a.gain - b.gain).mean() > 0.05
    assert sensor_seed("pad-L0") == sensor_seed("pad-L0") != sensor_seed("pad-L1")
