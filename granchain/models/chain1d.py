"""chain1d level: a straight chain in rigid guides, one axis, normal contacts only.

Builds the kernel arrays from a scene, places the chain in static equilibrium under its
own weight (exact for a 1-D chain: contact c carries the weight of the c beads above it,
gravity's component along the chain, and the precompression held on bead 1),
runs ``core.chain1d`` and packs a RunResult.
"""

from __future__ import annotations

import math
import time

import numpy as np

from granchain import probes
from granchain.assembly import assemble
from granchain.contact_laws import BY_ID, HERTZ_LAW
from granchain.core import load_kernel
from granchain.core.chain1d import (
    integrate_chain1d,
    integrate_chain1d_dopri5,
    integrate_chain1d_ti,
    integrate_chain1d_undamped,
    runs_undamped,
)
from granchain.core.status import STATUS_ENERGY_GROWTH, STATUS_OK, status_text
from granchain.core.structs import (
    Chain1d,
    Chain1dAdaptiveSteps,
    Chain1dFixedSteps,
    Chain1dLaws,
    Chain1dState,
    chain1d_samples,
    chain1d_states,
    chain_laws_state,
)
from granchain.energy import by_contact_meta
from granchain.histories import CHAIN1D, channel_totals, pack
from granchain.models import registry
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_t_end_cause,
    chain_laws,
    check_step_budget,
    normal_contacts,
    step_key,
    weak_impact_hint,
)
from granchain.models.chain1d_plan import dt_max
from granchain.models.registry import LEVELS
from granchain.scene import (
    Scene,
    impact_energy,
)

NAME = "chain1d"  # its name in models.registry.LEVELS
# solver.integrator for the Takahashi-Imada scheme (core.chain1d.integrate_chain1d_ti)
TI = "takahashi_imada"


def build_chain(scene: Scene) -> Chain1d:
    """Masses, contact lengths and Hertz/Tsuji coefficients for bodies 0..N, contacts 0..N."""
    x = assemble(scene)
    n = x.count
    mass = x.mass.copy()
    length = np.empty(n + 1)
    length[1:n] = x.radius[1:n] + x.radius[2:]  # R_i + R_i+1 (2R: exact for equal beads)
    length[0] = x.radius[1]  # striker face on the top bead
    # last bead on the sensor face; a free end (far_end: free) has none: a face infinitely
    # far below never closes, so the kernels are the wall's, unchanged
    length[n] = -math.inf if scene.free_end else x.radius[n]
    a, gamma = normal_contacts(scene)
    # one axis: only gravity's component along the chain acts (docs/model.md section 22)
    loads = {"gravity": scene.gravity_along, "precompression": scene.striker.precompression,
             "damped": bool(np.any(gamma != 0.0))}
    if scene.sensor_spring:  # the sensor cap on its spring (docs/model.md section 2.6)
        return Chain1d(mass=mass, contact_length=length, hertz_coef=a, tsuji_coef=gamma,
                       sensor_stiffness=float(scene.sensor_stiffness),
                       sensor_cap_mass=float(scene.sensor_cap_mass), **loads)
    return Chain1d(mass=mass, contact_length=length, hertz_coef=a, tsuji_coef=gamma, **loads)


def build_laws(scene: Scene) -> Chain1dLaws | None:
    """The contacts' normal laws (models.base.chain_laws) with a zero state, or None for an
    all-Hertz chain (the kernels' Hertz loop)."""
    return chain_laws_state(chain_laws(scene))


def initial_state(scene: Scene, chain: Chain1d,
                  laws: Chain1dLaws | None = None) -> Chain1dState:
    """Positions and velocities at t = 0: chain settled (if asked), striker face just touching.
    With ``laws``, each contact's preload follows its own loading curve; its state stays
    zero, so the kernel's first evaluation loads it there (a largest overlap set here, a
    rounding above the kernel's own, sent a preload past yield onto an unloading curve not
    yet found: a division by zero)."""
    n = scene.beads.count
    length, a = chain.contact_length.tolist(), chain.hertz_coef.tolist()  # floats: fast scalars
    g = scene.gravity_along if scene.solver.settle else 0.0
    held = scene.striker.precompression if scene.solver.settle else 0.0  # on bead 1
    x = assemble(scene)
    # kg above each contact c: beads 1..c (c m for equal beads, as it always was computed)
    above = ([c * float(x.mass[1]) for c in range(n + 1)] if x.uniform
             else [0.0, *np.cumsum(x.mass[1:]).tolist()])
    z = [0.0] * (n + 1)
    # the sensor face: fixed at 0, or the cap compressed by the chain's weight
    cap_displacement = (-(above[n] * g + held) / scene.sensor_stiffness
                        if scene.sensor_spring else 0.0)
    below = cap_displacement
    for c in range(n, 0, -1):  # from the sensor up; contact c carries beads 1..c and held
        weight = above[c] * g + held
        if laws is not None:  # the law's own loading curve (contact_laws)
            delta = BY_ID[int(laws.law[c])].overlap_at_force(laws.params[c], weight)
        else:
            delta = HERTZ_LAW.overlap_at_force(HERTZ_LAW.coefficient_row(a[c]), weight)
        # a free end: the last bead where the face would be, at rest (the config refuses a
        # settle under gravity there: nothing holds the chain)
        z[c] = below + (x.radius[n] if c == n and scene.free_end else length[c]) - delta
        below = z[c]
    z[0] = z[1] + length[0]
    v = np.zeros(n + 1)
    v[0] = -scene.striker.impact_velocity
    if scene.sensor_spring:
        return Chain1dState(height=np.array(z), velocity=v, cap=np.array([cap_displacement, 0.0]))
    return Chain1dState(height=np.array(z), velocity=v)




def simulate(scene: Scene) -> RunResult:
    chain = build_chain(scene)
    # verlet and dopri5 (config refuses takahashi_imada: the contact_laws twins)
    laws = build_laws(scene)
    state = initial_state(scene, chain, laws)
    plan = registry.LEVELS[NAME].plan(scene)  # chain1d_plan.plan: dt, t_end, samples
    dt, every, n_steps, n_samples = plan.dt, plan.strides["t"], plan.steps, plan.samples["t"]
    if plan.budgeted:
        hint = (auto_t_end_cause(scene) if scene.solver.t_end is None
                else f"set a shorter solver.t_end or a larger {step_key(scene)}")
        check_step_budget(scene, n_steps, dt, plan.t_end, hint)
    samples = chain1d_samples(n_samples, scene.beads.count + 1)
    state_every = plan.strides["t_state"] // every if "t_state" in plan.strides else None
    states = (None if state_every is None else  # state sampling (solver.state_sample_rate)
              chain1d_states(state_every, plan.samples["t_state"], scene.beads.count))
    if laws is not None:  # the plastic work's record, a row per sample
        laws = laws._replace(dissipated_plastic=np.zeros(n_samples))
    e_in = impact_energy(scene)
    tolerance = scene.solver.energy_tolerance
    if scene.solver.integrator == "dopri5":
        run = Chain1dAdaptiveSteps(
            sample_interval=dt * every, n_samples=n_samples, rtol=scene.solver.rtol,
            atol=scene.solver.atol, first_step=dt, energy_scale=e_in,
            energy_tolerance=tolerance)
        kernel_load = load_kernel(integrate_chain1d_dopri5, chain, state, run, samples, laws,
                                  states)
        start = time.perf_counter()
        status, steps, rows = integrate_chain1d_dopri5(chain, state, run, samples, laws, states)
        wall = time.perf_counter() - start
        t_reached = (rows - 1) * dt * every
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        fixed_step = integrate_chain1d_ti if scene.solver.integrator == TI else integrate_chain1d
        if fixed_step is integrate_chain1d_ti and states is not None:  # config refuses it
            raise SimulationError("solver.state_sample_rate: takahashi_imada records no "
                                  "state (verlet or dopri5 do)")
        run = Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=every, energy_scale=e_in,
                                energy_tolerance=tolerance)
        # verlet takes the laws (None: its Hertz loop alone) and the state record (None:
        # off); takahashi_imada runs Hertz only, unsampled (config refuses its state)
        args = (chain, state, run, samples) if fixed_step is integrate_chain1d_ti else (
            chain, state, run, samples, laws, states)
        if fixed_step is integrate_chain1d and runs_undamped(chain, laws):
            fixed_step, args = integrate_chain1d_undamped, (chain, state, run, samples, states)
        kernel_load = load_kernel(fixed_step, *args)
        start = time.perf_counter()
        status, steps, _rows = fixed_step(*args)
        wall = time.perf_counter() - start
        t_reached, dt_used = steps * dt, dt
    if status != STATUS_OK:
        raise SimulationError(_failure_message(status, t_reached, dt_used, scene))
    # in place, bit for bit as np.arange(n) * dt * every (and histories.energy_error sums
    # in place too): at 0.4 ms a run, each temporary array shows
    t = np.arange(n_samples, dtype=np.float64)
    t *= dt
    t *= every
    output = {"contact_force": samples.contact_force, "energy": samples.energy,
              "extrema": samples.extrema, "max_overlap": samples.max_overlap,
              "sensor_signal": samples.sensor_signal}
    probes.add_probe_history(scene, output, samples.contact_force)
    if laws is not None:  # the work of yielding (core/normal_law.py)
        output["dissipated_plastic"] = laws.dissipated_plastic
    times = {"t": t}
    if states is not None:  # on t, every state_every-th sample
        output.update(states._asdict())
        times["t_state"] = t[::state_every].copy()
    histories, units, time_bases = pack(scene, LEVELS["chain1d"], output, times,
                                        raw_energy_terms=True)
    return RunResult(
        run_id=scene.run_id, model=NAME, status="ok", dt=dt_used, n_steps=steps,
        wall_time=wall, histories=histories, units=units, time_bases=time_bases,
        meta={"sample_every": every, "impact_energy_J": e_in,
              "integrator": scene.solver.integrator, "kernel_load_time_s": kernel_load,
              **by_contact_meta(samples.dissipated_by_contact, tuple(channel_totals(CHAIN1D)))},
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
        hint = f"dt: auto would use {dt_max(scene):.3g} s"
    else:
        hint = "try solver.dt_safety below 1"
    return f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; {hint}"
