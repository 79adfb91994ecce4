"""The Takahashi-Imada scheme (processed Verlet) against Verlet and DOPRI5: order, energy,
accuracy at one step per sample, stability. (Its impulse balance and static equilibrium are
checked with Verlet's in test_chain1d.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.models import chain1d
from granchain.models.base import max_contact_frequency
from granchain.sweep import execute
from tests.conftest import CONSERVATIVE, make_scene, with_solver

TI = "takahashi_imada"


def _history_error(scene, reference, **solver) -> float:
    """max |F(t) - F_ref(t)| of the sensor force over its peak, on the common 1 MHz grid."""
    f = chain1d.simulate(with_solver(scene, **solver)).histories["sensor_force"]
    return float(np.abs(f - reference).max() / reference.max())


@pytest.fixture(scope="module")
def conservative():
    scene = make_scene(CONSERVATIVE, mass=28.2e-3)
    ref = chain1d.simulate(with_solver(scene, integrator="dopri5", rtol=1e-12))
    return scene, ref.histories["sensor_force"]


def test_higher_order_than_verlet_on_the_conservative_chain(conservative):
    # Fourth order for smooth forces; the Hertz d^(3/2) onset of each contact is not smooth,
    # which leaves about 2.7 here between 1 and 0.5 us (Verlet: 2.0).
    scene, ref = conservative
    ti = {k: _history_error(scene, ref, integrator=TI, dt=1e-6 / k) for k in (1, 2)}
    verlet = {k: _history_error(scene, ref, integrator="verlet", dt=1e-6 / k) for k in (1, 2)}
    assert math.log2(verlet[1] / verlet[2]) == pytest.approx(2.0, abs=0.15)
    assert math.log2(ti[1] / ti[2]) > 2.5
    assert ti[1] < verlet[1] / 20  # the modified force removes Verlet's phase error


def test_energy_is_conserved_better_than_by_verlet(conservative):
    scene, _ = conservative
    errs = {}
    for integrator in ("verlet", TI):
        res = chain1d.simulate(with_solver(scene, integrator=integrator, dt=1e-6))
        errs[integrator] = np.abs(res.histories["energy_error"]).max() / res.meta[
            "impact_energy_J"]
        assert res.histories["energy_dissipated"][-1] == 0.0
    assert errs[TI] < errs["verlet"] / 5
    assert errs[TI] < 1e-4


@pytest.mark.parametrize("mass", [14.1e-3, 28.2e-3, 678e-3])
def test_one_step_per_sample_holds_peak_force_to_1e_4_with_damping_and_gravity(mass):
    # the setting behind the benchmark's speed-up over solve_ivp (docs/performance.md)
    scene = make_scene({}, mass=mass)
    ref = chain1d.simulate(with_solver(scene, integrator="dopri5", rtol=1e-11))
    res = chain1d.simulate(with_solver(scene, integrator=TI, dt_safety=24))
    assert res.dt == pytest.approx(1e-6)  # one step per 1 MHz sample
    peak, peak_ref = res.histories["sensor_force"].max(), ref.histories["sensor_force"].max()
    assert abs(peak / peak_ref - 1) < 1e-4
    verlet = chain1d.simulate(with_solver(scene, integrator="verlet", dt_safety=24))
    assert abs(peak / peak_ref - 1) < abs(verlet.histories["sensor_force"].max() / peak_ref - 1)


def test_dt_past_the_stability_limit_fails_cleanly():
    # linear stability reaches omega dt = sqrt(12) (the modified stiffness k (1 - (omega
    # dt)^2 / 12) changes sign there), Verlet's 2; beyond, the energy guard stops the run
    scene = with_solver(make_scene({}, mass=678e-3), integrator=TI)
    limit = 2.0 / max_contact_frequency(scene)
    for factor in (2.0, 4.0):
        result = execute(with_solver(scene, dt=factor * limit,
                                     sample_rate=1.0 / (factor * limit)))
        assert result.status == "failed"
        assert "unstable run" in result.error and "dt: auto would use" in result.error
