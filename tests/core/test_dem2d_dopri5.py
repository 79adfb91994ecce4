"""The adaptive DOPRI5 reference for dem2d / dem-fe against Verlet, chain1d and itself."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.models import chain1d, dem
from granchain.models.base import SimulationError
from tests.conftest import with_solver
from tests.test_dem_levels import PAPER_DELTA, scene


def _energy_error(res):
    return np.abs(res.histories["energy_error"]).max() / res.meta["impact_energy_J"]


@pytest.fixture(scope="module")
def paper_pair():
    """The paper's curved chain (everything on: damping, friction, gravity), 2 ms."""
    sc = scene(offset=PAPER_DELTA, t_end=2e-3)
    return dem.simulate(sc, "dem-fe"), dem.simulate(with_solver(sc, integrator="dopri5"),
                                                     "dem-fe")


def test_dopri5_and_verlet_agree_on_the_curved_dem_fe_chain(paper_pair):
    verlet, dopri = paper_pair
    assert dopri.meta["integrator"] == "dopri5"
    for key in ("t", "t_guide"):  # the same time bases
        assert np.array_equal(dopri.histories[key], verlet.histories[key])
    f, fv = dopri.histories["sensor_force"], verlet.histories["sensor_force"]
    assert fv.max() > 100.0  # the wave has arrived
    assert np.abs(f - fv).max() < 1e-3 * fv.max()
    g, gv = dopri.histories["guide_deflection"], verlet.histories["guide_deflection"]
    assert np.abs(g - gv).max() < 1e-3 * np.abs(gv).max()
    assert dopri.n_steps > 0 and dopri.dt == pytest.approx(2e-3 / dopri.n_steps)


def test_dopri5_books_coulomb_sliding_and_closes_the_balance(paper_pair):
    verlet, dopri = paper_pair
    slide = dopri.histories["energy_dissipated_sliding"]
    assert np.all(np.diff(slide) >= -1e-12 * slide[-1])  # sliding only dissipates
    assert slide[-1] > 1e-2 * dopri.meta["impact_energy_J"]
    for k in ("sliding", "tangential", "normal"):
        name = f"energy_dissipated_{k}"
        assert dopri.histories[name][-1] == pytest.approx(verlet.histories[name][-1], rel=2e-2)
    assert _energy_error(dopri) < 1e-4  # everything on; Verlet: ~4e-4 at its default dt


def test_dopri5_energy_error_falls_with_rtol_when_conservative():
    sc = scene(offset=PAPER_DELTA, t_end=2e-3, conservative=True)
    errors = [_energy_error(dem.simulate(with_solver(sc, integrator="dopri5", rtol=r), "dem-fe"))
              for r in (1e-6, 1e-8, 1e-10)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-7


def test_straight_dem2d_dopri5_matches_chain1d_dopri5():
    sc = with_solver(scene(offset=0.0, t_end=1.5e-3), integrator="dopri5", rtol=1e-10)
    f2 = dem.simulate(sc, "dem2d").histories["sensor_force"]
    f1 = chain1d.simulate(sc).histories["sensor_force"]
    assert f1.max() > 100.0
    assert np.abs(f2 - f1).max() < 1e-4 * f1.max()


def test_dopri5_failure_names_the_time_and_hints_at_rtol():
    # an energy guard rtol 1e-3 cannot meet: the run stops at the first slow sample (a
    # tolerance below the round-off of the chain's potential energy, 1e-15, would be named
    # itself: issue 22 item 7, tests/test_record_end.py)
    sc = with_solver(scene(offset=0.0, t_end=5e-4), integrator="dopri5", rtol=1e-3,
                     energy_tolerance=1e-9)
    with pytest.raises(SimulationError, match=r"at t = 0\.05 ms .*try solver.rtol below 0\.001"):
        dem.simulate(sc, "dem2d")
