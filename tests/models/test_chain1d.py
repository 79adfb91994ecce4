"""chain1d level (models/chain1d.py): the straight chain at the extremes of its inputs, its
stability limit, and its default dt converged.

At the extremes a run gives a physically sane result: the energy balance closes, no contact
pulls, and no contact holds more force than the energy bound allows (a bead passing through a
neighbour or the sensor would break it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granchain.config import load_config
from granchain.models.base import max_contact_frequency, peak_force_bound
from granchain.sweep import execute
from tests.scenes import make_scene, with_solver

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


def _at_fraction_of_the_verlet_limit(integrator: str, factor: float):
    scene = make_scene({"solver.integrator": integrator}, mass=678e-3)
    limit = 2.0 / max_contact_frequency(scene)  # omega dt = 2 for the stiffest oscillator
    dt = factor * limit
    return scene, dt, execute(with_solver(scene, dt=dt, sample_rate=1.0 / dt))


@pytest.mark.parametrize("integrator", ["verlet", "takahashi_imada"])
def test_below_the_verlet_limit_the_run_is_stable_and_second_order(integrator):
    # omega_max is an upper bound of the stiffest frequency: at a quarter and half of its
    # limit the step is stable, and the energy balance (0.15-0.19 % and 0.66-0.76 % of the
    # impact energy) falls at second order with dt
    errors = []
    for factor in (0.25, 0.5):
        scene, _, result = _at_fraction_of_the_verlet_limit(integrator, factor)
        assert result.status == "ok", result.error
        errors.append(result.derived["energy_error_rel"])
    assert errors[1] < scene.solver.energy_tolerance
    assert errors[1] / errors[0] == pytest.approx(4.0, rel=0.15)


@pytest.mark.parametrize("integrator", ["verlet", "takahashi_imada"])
@pytest.mark.parametrize("factor", [1.5, 4.0])
def test_dt_past_the_verlet_limit_fails_cleanly(integrator, factor):
    scene, dt, result = _at_fraction_of_the_verlet_limit(integrator, factor)
    assert result.status == "failed" and result.n_steps == 0
    assert result.error.startswith("unstable run: the energy balance drifted by more than "
                                   f"{scene.solver.energy_tolerance:g} of the impact energy")
    assert f"with dt = {dt:.3g} s; dt: auto would use" in result.error


def test_straight_sweep_defaults_are_converged_in_dt():
    # halving dt moves no straight-chain result by 1e-3
    cfg = load_config("configs/straight.yaml")
    worst = {"peak_force_N": 0.0, "energy_J": 0.0, "impulse_Ns": 0.0}
    for scene in cfg.scenes:
        base = execute(scene)
        half = execute(with_solver(scene, dt=0.5 * base.dt))
        assert base.status == half.status == "ok"
        for key in worst:
            change = abs(half.derived[key] / base.derived[key] - 1)
            worst[key] = max(worst[key], change)
    assert max(worst.values()) < 1e-3, worst


FIRST_RUN_PROGRAM = """
import json
from tests.scenes import reduced_scene
from granchain.models.base import simulate
scene = reduced_scene("chain1d")
runs = [simulate(scene) for _ in range(2)]
print(json.dumps([[r.wall_time, r.meta["kernel_load_time_s"]] for r in runs]))
"""


def test_wall_time_leaves_the_kernel_load_out():
    """issue 13 item 11: in a fresh process the first run's wall_time is its second
    identical run's, not the kernel's load from the cache (~0.4 s) or its compilation
    (~10 s) on top; that load is meta kernel_load_time_s (> 0 the first time, ~0 after)."""
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, "-c", FIRST_RUN_PROGRAM], cwd=root, env=env,
                         capture_output=True, text=True, check=True, timeout=300)
    (first_wall, first_load), (second_wall, second_load) = json.loads(out.stdout)
    assert first_load > 0.01 and second_load < first_load
    assert first_wall < second_wall + 0.02  # s: the run is ~0.5 ms
