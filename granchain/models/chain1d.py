"""chain1d level: a straight chain in rigid guides, one axis, normal contacts only.

Builds the kernel arrays from a scene, places the chain in static equilibrium under its
own weight (exact for a 1-D chain: contact c carries the weight of the c beads above it),
runs ``core.chain1d`` and packs a RunResult.
"""

from __future__ import annotations

import time

import numpy as np

from granchain.core.chain1d import (
    integrate_chain1d,
    integrate_chain1d_dopri5,
    integrate_chain1d_ti,
)
from granchain.core.status import STATUS_OK, status_text
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_dt,
    check_step_budget,
    force_window_end,
    normal_contacts,
    sampling,
)
from granchain.scene import (
    Scene,
    impact_energy,
)

# dt: auto for chain1d, as a fraction of the stiffest contact period (models.base). A step
# costs ~0.1 us here, so the level affords the accuracy that keeps the undamped energy
# error below 1e-6 of the impact energy and moves no peak force by 1e-4 when dt halves
# (tests/core/test_chain1d.py, tests/test_convergence.py).
PERIOD_FRACTION = 1.0 / 1000.0


# solver.integrator for the Takahashi-Imada scheme (core.chain1d.integrate_chain1d_ti)
TI = "takahashi_imada"


def chain1d_dt(scene: Scene) -> float:
    return auto_dt(scene, PERIOD_FRACTION)


def chain_arrays(scene: Scene) -> dict[str, np.ndarray]:
    """Masses, contact lengths and Hertz/Tsuji coefficients for bodies 0..N, contacts 0..N."""
    n, r = scene.beads.count, scene.beads.radius
    mass = np.full(n + 1, scene.beads.mass)
    mass[0] = scene.striker.mass
    length = np.full(n + 1, 2 * r)
    length[0] = r  # striker face on the top bead
    length[n] = r  # last bead on the sensor face
    a, gamma = normal_contacts(scene)
    return {"mass": mass, "length": length, "a_coef": a, "gamma_coef": gamma}


def initial_state(scene: Scene, arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities at t = 0: chain settled (if asked), striker face just touching."""
    n = scene.beads.count
    length, a = arrays["length"].tolist(), arrays["a_coef"].tolist()  # floats: fast scalars
    g = scene.gravity if scene.solver.settle else 0.0
    m = scene.beads.mass
    z = [0.0] * (n + 1)
    below = 0.0
    for c in range(n, 0, -1):  # from the sensor up; contact c carries beads 1..c
        delta = (c * m * g / a[c]) ** (2.0 / 3.0)
        z[c] = below + length[c] - delta
        below = z[c]
    z[0] = z[1] + length[0]
    v = np.zeros(n + 1)
    v[0] = -scene.striker.impact_velocity
    return np.array(z), v


def t_end(scene: Scene) -> float:
    return scene.solver.t_end if scene.solver.t_end is not None else force_window_end(scene)


_UNITS = {"t": "s", "sensor_force": "N", "striker_force": "N", "contact_forces": "N",
          **{k: "J" for k in ("energy_kinetic", "energy_contact", "energy_gravity",
                              "energy_dissipated", "energy_error")}}
_TIME_BASES = {k: "t" for k in _UNITS if k != "t"}


def simulate(scene: Scene) -> RunResult:
    arrays = chain_arrays(scene)
    z, v = initial_state(scene, arrays)
    dt, every, n_steps, n_samples = sampling(scene, t_end(scene), chain1d_dt(scene))
    if scene.solver.integrator != "dopri5":
        check_step_budget(scene, n_steps, dt, t_end(scene),
                          "set a shorter solver.t_end or a larger solver.dt_safety")
    nc = scene.beads.count + 1
    # every row is written by a run that returns STATUS_OK
    forces = np.empty((n_samples, nc))
    energy = np.empty((n_samples, 4))
    e_in = impact_energy(scene)
    start = time.perf_counter()
    if scene.solver.integrator == "dopri5":
        status, steps, k = integrate_chain1d_dopri5(
            z, v, arrays["mass"], arrays["length"], arrays["a_coef"], arrays["gamma_coef"],
            scene.gravity, dt * every, n_samples, scene.solver.rtol, scene.solver.atol, dt,
            e_in, scene.solver.energy_tolerance, forces, energy,
        )
        t_reached = (k - 1) * dt * every
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        fixed_step = integrate_chain1d_ti if scene.solver.integrator == TI else integrate_chain1d
        status, steps, k = fixed_step(
            z, v, arrays["mass"], arrays["length"], arrays["a_coef"], arrays["gamma_coef"],
            scene.gravity, dt, n_steps, every, e_in, scene.solver.energy_tolerance, forces,
            energy,
        )
        t_reached, dt_used = steps * dt, dt
    wall = time.perf_counter() - start
    if status != STATUS_OK:
        raise SimulationError(_failure_message(status, t_reached, dt_used, scene))
    # in place, bit for bit as np.arange(n) * dt * every and energy.sum(axis=1) (numpy's
    # 4-wide row reduction is slow): at 0.4 ms a run, each temporary array shows
    t = np.arange(n_samples, dtype=np.float64)
    t *= dt
    t *= every
    error = energy[:, 0] + energy[:, 1]
    error += energy[:, 2]
    error += energy[:, 3]
    error -= error[0]
    gravity_pe = energy[:, 2] - energy[0, 2]
    histories = {
        "t": t,
        "sensor_force": forces[:, -1].copy(),
        "striker_force": forces[:, 0].copy(),
        "contact_forces": forces,
        "energy_kinetic": energy[:, 0].copy(),
        "energy_contact": energy[:, 1].copy(),
        "energy_gravity": gravity_pe,
        "energy_dissipated": energy[:, 3].copy(),
        "energy_error": error,
    }
    return RunResult(
        run_id=scene.run_id, model="chain1d", status="ok", dt=dt_used, n_steps=steps,
        wall_time=wall, histories=histories, units=dict(_UNITS), time_bases=dict(_TIME_BASES),
        meta={"sample_every": every, "impact_energy_J": e_in,
              "integrator": scene.solver.integrator},
    )


def _failure_message(status: int, t_fail: float, dt: float, scene: Scene) -> str:
    """What went wrong, when, and which setting would be stable."""
    what = status_text(status, scene.solver.energy_tolerance)
    if scene.solver.integrator == "dopri5":
        hint = f"try solver.rtol below {scene.solver.rtol:g}"
    elif scene.solver.dt is not None:
        hint = f"dt: auto would use {chain1d_dt(scene):.3g} s"
    else:
        hint = "try solver.dt_safety below 1"
    return f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; {hint}"
