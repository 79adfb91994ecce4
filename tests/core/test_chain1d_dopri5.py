"""The adaptive DOPRI5 reference against velocity Verlet and against itself, and the shared
DOPRI5 helpers of core/dopri5.py on problems with known solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.dopri5 import (
    MIN_STEP,
    accept_step,
    dense_coefficients,
    dense_state,
    error_norm_max,
    error_norm_rms,
    next_step_size,
    stage_state,
    step_collapsed,
    trial_step,
)
from granchain.models import chain1d
from granchain.models.base import SimulationError
from tests.conftest import CONSERVATIVE, make_scene, with_solver


@pytest.mark.parametrize("mass", [14.1e-3, 678e-3])
def test_dopri5_and_verlet_agree_on_the_sensor_force(mass):
    scene = make_scene({}, mass=mass)
    verlet = chain1d.simulate(scene).histories["sensor_force"]
    dopri = chain1d.simulate(with_solver(scene, integrator="dopri5", rtol=1e-10))
    f = dopri.histories["sensor_force"]
    assert np.abs(f - verlet).max() < 1e-4 * verlet.max()
    assert dopri.meta["integrator"] == "dopri5"


def test_dopri5_error_falls_with_rtol_and_conserves_energy():
    scene = make_scene(CONSERVATIVE, mass=28.2e-3)
    ref = chain1d.simulate(with_solver(scene, integrator="dopri5", rtol=1e-12))
    f_ref = ref.histories["sensor_force"]
    errors, drifts = [], []
    for rtol in (1e-6, 1e-8, 1e-10):
        res = chain1d.simulate(with_solver(scene, integrator="dopri5", rtol=rtol))
        errors.append(np.abs(res.histories["sensor_force"] - f_ref).max() / f_ref.max())
        drifts.append(np.abs(res.histories["energy_error"]).max() / res.meta["impact_energy_J"])
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-6
    assert drifts[2] < 1e-7


def test_dopri5_too_loose_fails_cleanly_with_a_hint():
    scene = with_solver(make_scene({}, mass=14.1e-3), integrator="dopri5", rtol=1e-1,
                        atol=1e-3, sample_rate=2e4)
    with pytest.raises(SimulationError, match="solver.rtol below"):
        chain1d.simulate(scene)


def _exponential_step(h: float):
    """One DOPRI5 step of y' = y from y = 1 with the shared helpers: (y, y_new, k, rc)."""
    y, y_new, k, rc = np.ones(1), np.zeros(1), np.zeros((7, 1)), np.zeros((5, 1))
    k[0] = y
    for stage in range(1, 7):
        stage_state(y, k, stage, h, y_new)
        k[stage] = y_new
    dense_coefficients(y, y_new, k, h, rc)
    return y, y_new, k, rc


def test_step_dense_output_and_error_estimate_have_their_orders():
    # local error of the 5th-order solution ~ h^6, of the 4th-order dense output ~ h^5, and
    # the embedded estimate (the 4th-order solution's error) ~ h^5
    sol, mid, est = [], [], []
    for h in (0.1, 0.05):
        y, y_new, k, rc = _exponential_step(h)
        sol.append(abs(y_new[0] - math.exp(h)))
        out = np.zeros(1)
        dense_state(rc, 0.5, out)
        mid.append(abs(out[0] - math.exp(0.5 * h)))
        est.append(error_norm_rms(y, y_new, k, h, 1.0, 0.0) * max(1.0, y_new[0]))
        dense_state(rc, 0.0, out)
        assert out[0] == 1.0  # the dense output starts at y
        dense_state(rc, 1.0, out)
        assert out[0] == pytest.approx(y_new[0], rel=1e-15)  # and ends at y_new
        accept_step(y, y_new, k)
        assert y[0] == y_new[0] and k[0, 0] == k[6, 0]  # FSAL
    assert math.log2(sol[0] / sol[1]) == pytest.approx(6.0, abs=0.3)
    assert math.log2(mid[0] / mid[1]) == pytest.approx(5.0, abs=0.3)
    assert math.log2(est[0] / est[1]) == pytest.approx(5.0, abs=0.3)


def test_error_norms_rms_over_all_and_max_outside_the_skipped_range():
    y, y_new = np.ones(3), np.ones(3)
    k = np.zeros((7, 3))
    k[6] = [1.0, 4.0, 2.0]  # E[6] = -1/40: the estimate is -h k[6] / 40
    scaled = 0.1 * np.array([1.0, 4.0, 2.0]) / 40 / 2.0  # atol 1 + rtol 1 x |y| = 2
    assert error_norm_rms(y, y_new, k, 0.1, 1.0, 1.0) == pytest.approx(
        math.sqrt(np.mean(scaled**2)), rel=1e-14)
    assert error_norm_max(y, y_new, k, 0.1, 1.0, 1.0, 1, 2) == pytest.approx(scaled[2],
                                                                              rel=1e-14)
    assert error_norm_max(y, y_new, k, 0.1, 1.0, 1.0, 3, 3) == pytest.approx(scaled[1],
                                                                              rel=1e-14)


def test_step_size_control():
    assert next_step_size(1.0, 2.0, 2.0, False) == (True, pytest.approx(1.8))  # safety 0.9
    assert next_step_size(1.0 + 1e-12, 2.0, 2.0, False) == (False, pytest.approx(1.8))
    assert next_step_size(0.0, 2.0, 2.0, False) == (True, 10.0)  # grows at most 5x
    assert next_step_size(1e6, 2.0, 2.0, False) == (False, pytest.approx(0.4))  # shrinks <= 5x
    # a step cut short to land on t_end keeps the step size it came with
    assert next_step_size(1.0, 0.5, 2.0, True) == (True, 2.0)
    assert trial_step(0.0, 2.0, 1.5) == (True, 1.5)
    assert trial_step(0.0, 1.0, 1.5) == (False, 1.0)
    assert step_collapsed(0.5 * MIN_STEP) and not step_collapsed(MIN_STEP)


def test_golden_section_peak_search_over_two_pieces():
    """issue 13 item 1: core.dopri5's peak search finds the maximum of a function over two
    adjacent steps (the pieces) to rounding in value and ~1e-8 in position, and reports a
    point it evaluated."""
    from granchain.core.dopri5 import (
        PEAK_SEARCH_EVALUATIONS,
        SEARCH_ENTRIES,
        golden_best,
        golden_next,
        golden_start,
    )

    for peak in (0.05, 0.26, 0.49):  # in the first piece, the second, near the end
        start = np.array([0.0, 0.25])
        step = np.array([0.25, 0.25])
        search = np.zeros(SEARCH_ENTRIES)
        t = golden_start(start, step, search)
        seen = {}
        for _ in range(PEAK_SEARCH_EVALUATIONS):
            seen[t] = 1.0 - (t - peak) ** 2
            t = golden_next(search, seen[t])
        best, where = golden_best(search)
        assert where in seen and best == seen[where]
        # a maximum is flat: below sqrt(eps) ~ 1e-8 from it its values are equal in floats
        assert best == pytest.approx(1.0, abs=1e-15)
        assert abs(where - peak) < 2e-8
