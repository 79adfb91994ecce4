"""Numerical stability at the extremes: a converged, physically sane result or a clean failure.

Sane means: the energy balance closes, no contact pulls, and no contact holds more force than
the energy bound allows (a bead passing through a neighbour or the sensor would break it).
"""

from __future__ import annotations

import numpy as np
import pytest

from granchain.models.base import max_contact_frequency, peak_force_bound
from granchain.sweep import execute
from tests.conftest import make_scene, with_solver

CASES = {
    "striker 0.1 g": ({}, 1e-4),
    "striker 10 kg": ({}, 10.0),
    "drop 1 mm": ({"striker.drop_height": "1 mm"}, 28.2e-3),
    "drop 1 m": ({"striker.drop_height": "1 m"}, 28.2e-3),
    "2 beads": ({"beads.count": 2}, 28.2e-3),
    "alpha_n 0": ({"contact.alpha_n": 0.0}, 28.2e-3),
    "alpha_n 0.5": ({"contact.alpha_n": 0.5}, 28.2e-3),
    "2000 beads": ({"beads.count": 2000, "solver.dt_safety": 8, "solver.sample_rate": "100 kHz"},
                   28.2e-3),
}


@pytest.mark.parametrize("integrator", ["verlet", "takahashi_imada"])
@pytest.mark.parametrize("name", list(CASES))
def test_chain1d_extremes_are_sane(name, integrator):
    overrides, mass = CASES[name]
    scene = make_scene({**overrides, "solver.integrator": integrator}, mass=mass)
    result = execute(scene)
    assert result.status == "ok", result.error
    forces = result.histories["contact_forces"]
    assert np.all(np.isfinite(forces))
    assert forces.min() >= 0.0  # no tension, ever
    assert forces.max() <= peak_force_bound(scene)
    assert result.derived["energy_error_rel"] < 1e-4
    # what went in is accounted for: impact energy + gravity work = the energy terms
    h = result.histories
    account = h["energy_kinetic"] + h["energy_contact"] + h["energy_gravity"] + h[
        "energy_dissipated"]
    assert abs(account[-1] - account[0]) < 1e-4 * result.meta["impact_energy_J"]


@pytest.mark.parametrize("factor", [0.5, 1.5, 4.0])
def test_dt_past_the_verlet_limit_fails_cleanly(factor):
    scene = make_scene({}, mass=678e-3)
    limit = 2.0 / max_contact_frequency(scene)  # omega dt = 2 for the stiffest oscillator
    result = execute(with_solver(scene, dt=factor * limit, sample_rate=1.0 / (factor * limit)))
    if factor < 1 and result.status == "ok":
        # below the limit the step is stable: it must then still balance its energy
        assert result.derived["energy_error_rel"] < scene.solver.energy_tolerance
    else:
        assert result.status == "failed"
        assert "unstable run" in result.error and "dt: auto would use" in result.error

