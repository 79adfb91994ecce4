"""The adaptive DOPRI5 reference against velocity Verlet and against itself."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.models import SimulationError, chain1d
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
