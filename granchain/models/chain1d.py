"""chain1d level: a straight chain in rigid guides, one axis, normal contacts only.

Builds the kernel arrays from a scene, places the chain in static equilibrium under its
own weight (exact for a 1-D chain: contact c carries the weight of the c beads above it),
runs ``core.chain1d`` and packs a RunResult.
"""

from __future__ import annotations

import time

import numpy as np

from granchain.assembly import assemble
from granchain.core import load_kernel
from granchain.core.chain1d import (
    integrate_chain1d,
    integrate_chain1d_dopri5,
    integrate_chain1d_ti,
)
from granchain.core.status import STATUS_ENERGY_GROWTH, STATUS_OK, status_text
from granchain.core.structs import (
    CHAIN1D_CONTACT_ENERGY,
    CHAIN1D_DISSIPATED_ENERGY,
    CHAIN1D_GRAVITY_ENERGY,
    CHAIN1D_KINETIC_ENERGY,
    CHAIN1D_SENSOR_CONTACT,
    CHAIN1D_STRIKER_CONTACT,
    EXTREMA_PEAK_FORCE,
    EXTREMA_PEAK_TIME,
    Chain1d,
    Chain1dAdaptiveSteps,
    Chain1dFixedSteps,
    Chain1dState,
    chain1d_samples,
)
from granchain.energy import by_contact_meta
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_dt,
    auto_t_end,
    auto_t_end_cause,
    check_step_budget,
    normal_contacts,
    sampling,
    step_key,
    weak_impact_hint,
)
from granchain.scene import (
    Scene,
    impact_energy,
)

# dt: auto for chain1d, as a fraction of the stiffest contact period (models.base). A step
# costs ~0.1 us here, so the level affords the accuracy that keeps the undamped energy
# error below 1e-6 of the impact energy and moves no peak force by 1e-4 when dt halves
# (tests/core/test_chain1d.py, tests/models/test_chain1d.py).
PERIOD_FRACTION = 1.0 / 1000.0


# solver.integrator for the Takahashi-Imada scheme (core.chain1d.integrate_chain1d_ti)
TI = "takahashi_imada"


def chain1d_dt(scene: Scene) -> float:
    return auto_dt(scene, PERIOD_FRACTION)


def build_chain(scene: Scene) -> Chain1d:
    """Masses, contact lengths and Hertz/Tsuji coefficients for bodies 0..N, contacts 0..N."""
    x = assemble(scene)
    n = x.count
    mass = x.mass.copy()
    length = np.empty(n + 1)
    length[1:n] = x.radius[1:n] + x.radius[2:]  # R_i + R_i+1 (2R: exact for equal beads)
    length[0] = x.radius[1]  # striker face on the top bead
    length[n] = x.radius[n]  # last bead on the sensor face
    a, gamma = normal_contacts(scene)
    if scene.sensor_spring:  # the sensor cap on its spring (docs/model.md section 2.6)
        return Chain1d(mass=mass, contact_length=length, hertz_coef=a, tsuji_coef=gamma,
                       gravity=scene.gravity, sensor_stiffness=float(scene.sensor_stiffness),
                       sensor_cap_mass=float(scene.sensor_cap_mass))
    return Chain1d(mass=mass, contact_length=length, hertz_coef=a, tsuji_coef=gamma,
                   gravity=scene.gravity)


def initial_state(scene: Scene, chain: Chain1d) -> Chain1dState:
    """Positions and velocities at t = 0: chain settled (if asked), striker face just touching."""
    n = scene.beads.count
    length, a = chain.contact_length.tolist(), chain.hertz_coef.tolist()  # floats: fast scalars
    g = scene.gravity if scene.solver.settle else 0.0
    x = assemble(scene)
    # kg above each contact c: beads 1..c (c m for equal beads, as it always was computed)
    above = ([c * float(x.mass[1]) for c in range(n + 1)] if x.uniform
             else [0.0, *np.cumsum(x.mass[1:]).tolist()])
    z = [0.0] * (n + 1)
    # the sensor face: fixed at 0, or the cap compressed by the chain's weight
    cap_displacement = -above[n] * g / scene.sensor_stiffness if scene.sensor_spring else 0.0
    below = cap_displacement
    for c in range(n, 0, -1):  # from the sensor up; contact c carries beads 1..c
        delta = (above[c] * g / a[c]) ** (2.0 / 3.0)
        z[c] = below + length[c] - delta
        below = z[c]
    z[0] = z[1] + length[0]
    v = np.zeros(n + 1)
    v[0] = -scene.striker.impact_velocity
    if scene.sensor_spring:
        return Chain1dState(height=np.array(z), velocity=v, cap=np.array([cap_displacement, 0.0]))
    return Chain1dState(height=np.array(z), velocity=v)


def t_end(scene: Scene) -> float:
    """solver.t_end, or t_end: auto (models.base.auto_t_end: the force window, or a heavy
    striker's loading term where that is later)."""
    return scene.solver.t_end if scene.solver.t_end is not None else auto_t_end(scene)


# the extrema over every step: one value each (max_overlap: one per contact type, in the
# order of structs.OVERLAP_CONTACT_TYPES), on no time base
STEP_EXTREMA_UNITS = {"step_peak_force": "N", "step_peak_time": "s", "max_overlap": "m"}
_SAMPLED_UNITS = {"t": "s", "sensor_force": "N", "striker_force": "N", "contact_forces": "N",
                  **{k: "J" for k in ("energy_kinetic", "energy_contact", "energy_gravity",
                                      "energy_dissipated", "energy_error")}}
_UNITS = {**_SAMPLED_UNITS, **STEP_EXTREMA_UNITS}
_TIME_BASES = {k: "t" for k in _SAMPLED_UNITS if k != "t"}


def simulate(scene: Scene) -> RunResult:
    if scene.sensor_spring and scene.solver.integrator == TI:  # config.SENSOR_REFUSED
        raise SimulationError(f"the sensor cap (sensor.stiffness, sensor.cap_mass) runs on "
                              f"verlet and dopri5 only, not {scene.solver.integrator}")
    chain = build_chain(scene)
    state = initial_state(scene, chain)
    dt, every, n_steps, n_samples = sampling(scene, t_end(scene), chain1d_dt(scene))
    if scene.solver.integrator != "dopri5":
        hint = (auto_t_end_cause(scene) if scene.solver.t_end is None
                else f"set a shorter solver.t_end or a larger {step_key(scene)}")
        check_step_budget(scene, n_steps, dt, t_end(scene), hint)
    samples = chain1d_samples(n_samples, scene.beads.count + 1)
    e_in = impact_energy(scene)
    tolerance = scene.solver.energy_tolerance
    if scene.solver.integrator == "dopri5":
        run = Chain1dAdaptiveSteps(
            sample_interval=dt * every, n_samples=n_samples, rtol=scene.solver.rtol,
            atol=scene.solver.atol, first_step=dt, energy_scale=e_in,
            energy_tolerance=tolerance)
        kernel_load = load_kernel(integrate_chain1d_dopri5, chain, state, run, samples)
        start = time.perf_counter()
        status, steps, rows = integrate_chain1d_dopri5(chain, state, run, samples)
        wall = time.perf_counter() - start
        t_reached = (rows - 1) * dt * every
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        fixed_step = integrate_chain1d_ti if scene.solver.integrator == TI else integrate_chain1d
        run = Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=every, energy_scale=e_in,
                                energy_tolerance=tolerance)
        kernel_load = load_kernel(fixed_step, chain, state, run, samples)
        start = time.perf_counter()
        status, steps, _rows = fixed_step(chain, state, run, samples)
        wall = time.perf_counter() - start
        t_reached, dt_used = steps * dt, dt
    if status != STATUS_OK:
        raise SimulationError(_failure_message(status, t_reached, dt_used, scene))
    # in place, bit for bit as np.arange(n) * dt * every and energy.sum(axis=1) (numpy's
    # 4-wide row reduction is slow): at 0.4 ms a run, each temporary array shows
    t = np.arange(n_samples, dtype=np.float64)
    t *= dt
    t *= every
    forces, energy = samples.contact_force, samples.energy
    kinetic, contact = energy[:, CHAIN1D_KINETIC_ENERGY], energy[:, CHAIN1D_CONTACT_ENERGY]
    gravity_pe = energy[:, CHAIN1D_GRAVITY_ENERGY]
    dissipated = energy[:, CHAIN1D_DISSIPATED_ENERGY]
    error = kinetic + contact
    error += gravity_pe
    error += dissipated
    error -= error[0]
    histories = {
        "t": t,
        "sensor_force": forces[:, CHAIN1D_SENSOR_CONTACT].copy(),
        "striker_force": forces[:, CHAIN1D_STRIKER_CONTACT].copy(),
        "contact_forces": forces,
        "energy_kinetic": kinetic.copy(),
        "energy_contact": contact.copy(),
        "energy_gravity": gravity_pe - gravity_pe[0],
        "energy_dissipated": dissipated.copy(),
        "energy_error": error,
        "step_peak_force": samples.extrema[EXTREMA_PEAK_FORCE:EXTREMA_PEAK_FORCE + 1].copy(),
        "step_peak_time": samples.extrema[EXTREMA_PEAK_TIME:EXTREMA_PEAK_TIME + 1].copy(),
        "max_overlap": samples.max_overlap.copy(),
    }
    units, time_bases = dict(_UNITS), dict(_TIME_BASES)
    if scene.sensor_spring:
        histories["sensor_signal"] = samples.sensor_signal.copy()
        units["sensor_signal"], time_bases["sensor_signal"] = "N", "t"
    return RunResult(
        run_id=scene.run_id, model="chain1d", status="ok", dt=dt_used, n_steps=steps,
        wall_time=wall, histories=histories, units=units, time_bases=time_bases,
        meta={"sample_every": every, "impact_energy_J": e_in,
              "integrator": scene.solver.integrator, "kernel_load_time_s": kernel_load,
              **by_contact_meta(samples.dissipated_by_contact, ("normal",))},
    )


def _failure_message(status: int, t_fail: float, dt: float, scene: Scene) -> str:
    """What went wrong, when, and which setting would be stable."""
    what = status_text(status, scene.solver.energy_tolerance)
    weak = weak_impact_hint(scene) if status == STATUS_ENERGY_GROWTH else None
    if weak:
        hint = weak
    elif scene.solver.integrator == "dopri5":
        hint = f"try solver.rtol below {scene.solver.rtol:g}"
    elif scene.solver.dt is not None:
        hint = f"dt: auto would use {chain1d_dt(scene):.3g} s"
    else:
        hint = "try solver.dt_safety below 1"
    return f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; {hint}"
