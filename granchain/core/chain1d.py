"""chain1d: striker, N beads and a fixed flat sensor on one vertical axis (unit-free kernel).

Bodies 0..N (0 = striker, whose coordinate is the height of its flat face; 1..N = bead
centres, top to bottom); the sensor face is fixed at height 0. Contact c joins body c to
body c+1 (c = N: the last bead to the sensor) with overlap

    d_c = L_c - (z_c - z_{c+1}),  z_{N+1} = 0,

where L_c is the sum of the radii that meet (a flat face counts 0). Forces push body c up
and body c+1 down. Velocity Verlet; the Tsuji damping force is evaluated with a
second-order predictor of the end-of-step velocity, so the scheme stays second order with
damping on and is exactly velocity Verlet (symplectic) with damping off.

The three kernels (Verlet, Takahashi-Imada, DOPRI5) take the same four structures of
core/structs.py: the chain (``Chain1d``), its state (``Chain1dState``, advanced in place),
the run's settings (``Chain1dFixedSteps`` or ``Chain1dAdaptiveSteps``) and the output
(``Chain1dSamples``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.by_contact import chain1d_by_contact
from granchain.core.contact import (
    HERTZ_ENERGY_FRACTION,
    hertz_energy,
    hertz_normal,
    hertz_normal_root,
    hertz_stiffness_of_root,
)
from granchain.core.dopri5 import (
    PEAK_SEARCH_EVALUATIONS,
    SEARCH_ENTRIES,
    accept_step,
    dense_coefficients,
    dense_piece,
    dense_state,
    golden_best,
    golden_next,
    golden_start,
    next_step_size,
    peak_pieces,
    scaled_error,
    stage_state,
    step_collapsed,
    trial_step,
)
from granchain.core.extrema import parabolic_peak
from granchain.core.normal_law import (
    LAW_STATE,
    STATE_MAX_OVERLAP,
    normal_force,
    plastic_total,
    plastic_total_of,
)
from granchain.core.sensor import (
    cap_acceleration,
    cap_energies,
    cap_kick_drift,
    cap_signal,
    chain1d_cap_contact,
)
from granchain.core.status import STATUS_NONFINITE, STATUS_OK, energy_guard
from granchain.core.structs import (
    CAP_DISPLACEMENT,
    CAP_ENTRIES,
    CAP_VELOCITY,
    CHAIN1D_CONTACT_ENERGY,
    CHAIN1D_DISSIPATED_ENERGY,
    CHAIN1D_GRAVITY_ENERGY,
    CHAIN1D_KINETIC_ENERGY,
    EXTREMA_MAX_DEFLECTION,
    EXTREMA_PEAK_FORCE,
    EXTREMA_PEAK_TIME,
    OVERLAP_BEAD_BEAD,
    OVERLAP_BEAD_GUIDE,
    OVERLAP_BEAD_SENSOR,
    OVERLAP_STRIKER_BEAD,
)


@njit(cache=True, inline="always")
def _contact_terms(d, d_dot, a_coef, gamma_coef):
    """(force, damping power, d * elastic force) of one contact; d = 0 (open) gives zeros."""
    f, f_el = hertz_normal(d, d_dot, a_coef, gamma_coef)
    return f, (f - f_el) * d_dot, d * f_el


@njit(cache=True, inline="always")
def _elastic_terms(d, d_dot, a_coef):
    """``_contact_terms`` where gamma is 0, bit for bit (f_el + 0 is f_el, f_el >= 0)
    without the damping's square root."""
    f_el = a_coef * d * math.sqrt(d)
    return f_el, (f_el - f_el) * d_dot, d * f_el


@njit(cache=True, inline="always")
def chain1d_contacts(z, v, chain, force, power, overlap_force):
    """Per contact of ``chain`` (structs.Chain1d) at heights z, velocities v: force, damping
    power and overlap * elastic force.

    The contact energy is 2/5 of ``overlap_force`` (Hertz: (2/5) A d^(5/2) = (2/5) d f_el),
    so a sample needs no extra square root. Branch-free (an open contact is evaluated at d = 0)
    and without sums, so the loop vectorizes.
    """
    length, a_coef, gamma_coef = chain.contact_length, chain.hertz_coef, chain.tsuji_coef
    nb = z.shape[0]
    if chain.damped:
        for c in range(nb - 1):
            d = max(length[c] - (z[c] - z[c + 1]), 0.0)
            force[c], power[c], overlap_force[c] = _contact_terms(d, v[c + 1] - v[c],
                                                                  a_coef[c], gamma_coef[c])
    else:
        for c in range(nb - 1):
            d = max(length[c] - (z[c] - z[c + 1]), 0.0)
            force[c], power[c], overlap_force[c] = _elastic_terms(d, v[c + 1] - v[c],
                                                                  a_coef[c])
    c = nb - 1  # the last bead on the fixed sensor
    d = max(length[c] - z[c], 0.0)
    force[c], power[c], overlap_force[c] = _contact_terms(d, -v[c], a_coef[c], gamma_coef[c])


@njit(cache=True, inline="always")
def _elastic_contacts(z, chain, force, overlap_force):
    """``chain1d_contacts`` of an undamped chain (every tsuji_coef 0) for a Verlet step that
    books no damping power: the forces and overlap x elastic force alone, bit for bit the
    same (f_el + 0 is f_el), the sensor contact's too."""
    length, a_coef = chain.contact_length, chain.hertz_coef
    nb = z.shape[0]
    for c in range(nb):
        lower = z[c + 1] if c + 1 < nb else 0.0  # the last bead on the fixed sensor
        d = max(length[c] - (z[c] - lower), 0.0)
        force[c], _, overlap_force[c] = _elastic_terms(d, 0.0, a_coef[c])


@njit(cache=True, inline="always")
def chain1d_contacts_laws(z, v, chain, laws, law_state, force, power, energy, with_cap):
    """chain1d_contacts for a chain with per-contact laws (structs.Chain1dLaws,
    core/normal_law.py): force, damping power and stored energy per contact; advances each
    contact's law state in ``law_state`` (laws.state, or DOPRI5's working copy of it; its
    largest overlap, kept for every law: the max_overlap history). ``with_cap``: the last
    contact is left to ``_law_cap_contact`` (its state advances once, on the cap)."""
    length, law, params = chain.contact_length, laws.law, laws.params
    nb = z.shape[0]
    for c in range(nb - 1 if with_cap else nb):
        if c < nb - 1:
            d = max(length[c] - (z[c] - z[c + 1]), 0.0)
            d_dot = v[c + 1] - v[c]
        else:  # the last bead on the fixed sensor
            d = max(length[c] - z[c], 0.0)
            d_dot = -v[c]
        f, f_el, _k, e = normal_force(law[c], params[c], law_state[c], d, d_dot)
        law_state[c, STATE_MAX_OVERLAP] = max(law_state[c, STATE_MAX_OVERLAP], d)
        force[c] = f
        power[c] = (f - f_el) * d_dot
        energy[c] = e


@njit(cache=True, inline="always")
def _law_cap_contact(z, v, chain, laws, law_state, cap_at, force, power, energy):
    """The last contact by its law (its state in ``law_state``), the bead on the sensor cap
    at ``cap_at`` (position and the velocity its dashpot sees; core/sensor.py); returns its
    force."""
    c = z.shape[0] - 1
    d = max(chain.contact_length[c] - (z[c] - cap_at[CAP_DISPLACEMENT]), 0.0)
    d_dot = cap_at[CAP_VELOCITY] - v[c]
    f, f_el, _k, e = normal_force(laws.law[c], laws.params[c], law_state[c], d, d_dot)
    law_state[c, STATE_MAX_OVERLAP] = max(law_state[c, STATE_MAX_OVERLAP], d)
    force[c] = f
    power[c] = (f - f_el) * d_dot
    energy[c] = e
    return f


@njit(cache=True, inline="always")
def _accel(i, force, inv_mass, gravity, held):
    """Acceleration of body i: contact i pushes it up, contact i - 1 down, and bead 1 (body
    1) also the force ``held`` on it towards the far end (the precompression; 0: exactly the
    chain without it). Takes 1 / mass, as the divider is shared with the two square roots
    per contact."""
    if i == 0:
        return force[0] * inv_mass[0] - gravity
    if i == 1:
        return (force[1] - force[0] - held) * inv_mass[1] - gravity
    return (force[i] - force[i - 1]) * inv_mass[i] - gravity


@njit(cache=True, inline="always")
def chain1d_forces(z, v, chain, inv_mass, force, power, overlap_force, accel):
    """chain1d_contacts, then the accelerations into ``accel``."""
    chain1d_contacts(z, v, chain, force, power, overlap_force)
    accel[0] = _accel(0, force, inv_mass, chain.gravity, chain.precompression)
    for i in range(1, z.shape[0]):
        accel[i] = _accel(i, force, inv_mass, chain.gravity, chain.precompression)


@njit(cache=True, inline="always")
def _energies(z, v, half_mass, weight, overlap_force):
    """(kinetic, contact, gravitational) energy; half_mass = m / 2, weight = m g."""
    kinetic = 0.0
    contact = 0.0
    gravity_pe = 0.0
    for i in range(z.shape[0]):
        kinetic += half_mass[i] * v[i] * v[i]
        contact += overlap_force[i]
        gravity_pe += weight[i] * z[i]
    return kinetic, HERTZ_ENERGY_FRACTION * contact, gravity_pe


@njit(cache=True)
def chain1d_energy(z, v, length, a_coef, mass, gravity, out):
    """Kinetic, contact and gravitational energy into out (CHAIN1D_*_ENERGY but the
    last), the contact energy by the direct Hertz formula (the kernels take it from
    chain1d_contacts; tests compare the two)."""
    kinetic = 0.0
    gravity_pe = 0.0
    contact = 0.0
    nb = z.shape[0]
    for c in range(nb):
        kinetic += 0.5 * mass[c] * v[c] * v[c]
        gravity_pe += mass[c] * gravity * z[c]
        lower_z = z[c + 1] if c + 1 < nb else 0.0
        delta = length[c] - (z[c] - lower_z)
        if delta > 0.0:
            contact += hertz_energy(delta, a_coef[c])
    out[CHAIN1D_KINETIC_ENERGY] = kinetic
    out[CHAIN1D_CONTACT_ENERGY] = contact
    out[CHAIN1D_GRAVITY_ENERGY] = gravity_pe


@njit(cache=True, inline="always")
def _workspace(chain):
    """Per-contact force, damping power and overlap x elastic force, accelerations, and the
    mass factors."""
    mass = chain.mass
    nb = mass.shape[0]
    weight = mass * chain.gravity
    weight[1] += chain.precompression  # its potential: the held force times bead 1's height
    return (np.zeros(nb), np.zeros(nb), np.zeros(nb), np.zeros(nb), 1.0 / mass, 0.5 * mass,
            weight)


@njit(cache=True, inline="always")
def _total(x):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
    return s


@njit(cache=True, inline="always")
def _record(row, force, kinetic, contact, gravity_pe, dissipated, samples):
    """Write sample row: contact forces and the CHAIN1D_*_ENERGY columns."""
    for c in range(force.shape[0]):
        samples.contact_force[row, c] = force[c]
    _record_energy(row, kinetic, contact, gravity_pe, dissipated, samples)


@njit(cache=True, inline="always")
def _record_state(row, z, v, force, states):
    """State row ``row`` (structs.Chain1dStates): beads 1..N, every contact's force."""
    nb = z.shape[0]
    for i in range(1, nb):
        states.bead_position[row, i - 1] = z[i]
        states.bead_velocity[row, i - 1] = v[i]
    for c in range(nb):
        states.contact_normal_force[row, c] = force[c]


@njit(cache=True, inline="always")
def _record_energy(row, kinetic, contact, gravity_pe, dissipated, samples):
    energy = samples.energy
    energy[row, CHAIN1D_KINETIC_ENERGY] = kinetic
    energy[row, CHAIN1D_CONTACT_ENERGY] = contact
    energy[row, CHAIN1D_GRAVITY_ENERGY] = gravity_pe
    energy[row, CHAIN1D_DISSIPATED_ENERGY] = dissipated


@njit(cache=True, inline="always")
def _record_extrema(peak_force, peak_time, contact_overlap, samples):
    """Write the extrema over every step (structs.EXTREMA_*: the largest sensor force and
    its time; a chain has no guide deflection) and the largest overlap of each contact type
    (structs.OVERLAP_*) from the largest of each contact c, ``contact_overlap``."""
    samples.extrema[EXTREMA_PEAK_FORCE] = peak_force
    samples.extrema[EXTREMA_PEAK_TIME] = peak_time
    samples.extrema[EXTREMA_MAX_DEFLECTION] = 0.0
    nb = contact_overlap.shape[0]
    bead_bead = math.nan if nb < 3 else 0.0  # a single bead has no bead-bead contact
    for c in range(1, nb - 1):
        bead_bead = max(bead_bead, contact_overlap[c])
    max_overlap = samples.max_overlap
    max_overlap[OVERLAP_STRIKER_BEAD] = contact_overlap[0]
    max_overlap[OVERLAP_BEAD_BEAD] = bead_bead
    max_overlap[OVERLAP_BEAD_SENSOR] = contact_overlap[nb - 1]
    max_overlap[OVERLAP_BEAD_GUIDE] = math.nan


@njit(cache=True, inline="always")
def _overlaps_of_overlap_force(overlap_force, a_coef):
    """The overlaps d whose overlap x elastic force is ``overlap_force`` (A d^(5/2))."""
    out = np.empty(overlap_force.shape[0])
    for c in range(out.shape[0]):
        out[c] = (overlap_force[c] / a_coef[c]) ** 0.4
    return out


@njit(cache=True, inline="always")
def _drift(v, z, accel, half_dt, dt):
    """``_kick_drift`` of an undamped chain: no predictor, no damping power to book."""
    for i in range(v.shape[0]):
        v[i] += half_dt * accel[i]
        z[i] += dt * v[i]


@njit(cache=True, inline="always")
def _closing_kick(i, force, inv_mass, gravity, held, half_dt, accel, v, overlap_force,
                  overlap_force_max):
    """Body i's new acceleration and closing half kick; its contact's largest overlap x
    elastic force so far (the dissipation, where booked, is the caller's)."""
    accel[i] = _accel(i, force, inv_mass, gravity, held)
    v[i] += half_dt * accel[i]
    overlap_force_max[i] = max(overlap_force_max[i], overlap_force[i])


@njit(cache=True, inline="always")
def _kick_drift(v, z, v_predicted, dissipated, accel, power, half_dt, dt):
    """The opening half kick and the drift of a Verlet step; ``v_predicted`` gets the
    predictor of v(t + dt) for the velocity-dependent damping force, ``dissipated`` the
    step's first half of the trapezoid rule."""
    for i in range(v.shape[0]):
        v[i] += half_dt * accel[i]
        z[i] += dt * v[i]
        v_predicted[i] = v[i] + half_dt * accel[i]
        dissipated[i] += half_dt * power[i]


def runs_undamped(chain, laws) -> bool:
    """Whether ``integrate_chain1d_undamped`` runs ``chain``: all Hertz (``laws`` None),
    undamped (every tsuji_coef 0) and on a rigid sensor."""
    return laws is None and not chain.damped and chain.sensor_cap_mass <= 0.0


@njit(cache=True)
def integrate_chain1d(chain, state, run, samples, laws=None, states=None):
    """Advance ``state`` (structs.Chain1dState) of ``chain`` (structs.Chain1d) by velocity
    Verlet, ``run.n_steps`` steps of ``run.dt`` (structs.Chain1dFixedSteps), in place.

    Samples every ``run.sample_every`` steps, starting with the initial state, into
    ``samples`` (structs.Chain1dSamples) while rows remain. The stability guard stops the
    run when a value is not finite or when the energy balance has drifted by more than
    ``run.energy_tolerance * run.energy_scale``. A run that returns STATUS_OK also writes
    ``samples.extrema`` and ``samples.max_overlap``: the largest sensor force (and its time)
    and overlaps over every step, not only the sampled ones. ``laws`` (structs.Chain1dLaws)
    for a chain whose normal laws are not all Hertz (core/normal_law.py), advanced in place;
    None (an all-Hertz chain) compiles the Hertz loop alone: numba prunes the ``laws is
    None`` branches, so that kernel is the one before the law interface. ``states``
    (structs.Chain1dStates) records the state at every ``states.every``-th sample; None
    (state sampling off) is pruned the same way.
    Returns (status, steps taken, samples written).
    """
    return _verlet(chain, state, run, samples, laws, states, False)


@njit(cache=True)
def integrate_chain1d_undamped(chain, state, run, samples, states=None):
    """``integrate_chain1d`` of a chain that ``runs_undamped``, bit for bit: its step takes
    no velocity predictor and books no damping power (exactly 0). Any other chain raises
    ValueError: its damping or its sensor cap would be left out."""
    if chain.damped or chain.sensor_cap_mass > 0.0:
        raise ValueError("integrate_chain1d_undamped: a damped chain or one on a sensor cap "
                         "(expected runs_undamped(chain, None))")
    return _verlet(chain, state, run, samples, None, states, True)


@njit(cache=True)
def _verlet(chain, state, run, samples, laws, states, undamped):
    """``integrate_chain1d`` (``undamped``: ``integrate_chain1d_undamped``). Each of the two
    is this function's only caller in its machine code, so LLVM inlines it there and folds
    the constant ``undamped``: the step loop keeps one path's branches."""
    z, v = state.height, state.velocity
    gravity, held = chain.gravity, chain.precompression
    dt, n_steps, sample_every = run.dt, run.n_steps, run.sample_every
    allowed_drift = run.energy_tolerance * run.energy_scale
    nb = z.shape[0]
    force, power, overlap_force, accel, inv_mass, half_mass, weight = _workspace(chain)
    v_predicted = np.zeros(nb)
    # dissipated energy per contact (trapezoid rule in time), summed only at samples
    dissipated = np.zeros(nb)
    # per-contact laws (core/normal_law.py): overlap_force then holds each contact's stored
    # energy, so the sum's factor is 1; the Hertz loop gives d F_el (energy: 2/5 of it)
    fraction = HERTZ_ENERGY_FRACTION
    plastic = 0.0
    # the sensor cap on its spring (core.sensor), if the chain has one
    sensor = chain.sensor_cap_mass > 0.0
    k_s, m_c = chain.sensor_stiffness, chain.sensor_cap_mass
    inv_cap_mass = 1.0 / m_c if sensor else 0.0
    cap = state.cap
    cap_predicted = np.zeros(CAP_ENTRIES)
    cap_accel = 0.0
    if laws is None:
        chain1d_forces(z, v, chain, inv_mass, force, power, overlap_force, accel)
        kinetic, contact, gravity_pe = _energies(z, v, half_mass, weight, overlap_force)
    else:
        fraction = 1.0
        chain1d_contacts_laws(z, v, chain, laws, laws.state, force, power, overlap_force,
                              sensor)
        if sensor:
            _law_cap_contact(z, v, chain, laws, laws.state, cap, force, power, overlap_force)
        for i in range(nb):
            accel[i] = _accel(i, force, inv_mass, gravity, held)
        kinetic, _, gravity_pe = _energies(z, v, half_mass, weight, overlap_force)
        contact = _total(overlap_force)  # overlap_force holds the energies
        plastic = plastic_total(laws)
    if sensor:
        if laws is None:
            chain1d_cap_contact(z, v, chain, cap, force, power, overlap_force)
            accel[nb - 1] = _accel(nb - 1, force, inv_mass, gravity, held)
        cap_accel = cap_acceleration(force[nb - 1], cap, k_s, inv_cap_mass)
        if laws is None:
            kinetic, contact, gravity_pe = _energies(z, v, half_mass, weight, overlap_force)
        cap_kinetic, cap_spring = cap_energies(cap, k_s, m_c)
        kinetic += cap_kinetic
        contact += cap_spring
        samples.sensor_signal[0] = cap_signal(cap, k_s)
    energy_start = kinetic + contact + gravity_pe + plastic
    n_samples = samples.energy.shape[0]
    _record(0, force, kinetic, contact, gravity_pe, 0.0, samples)
    if laws is not None:
        laws.dissipated_plastic[0] = plastic
    if states is not None:
        _record_state(0, z, v, force, states)
    # extrema over every step: the sensor force, and each contact's largest overlap x
    # elastic force (monotonic in the overlap; turned into overlaps once, at the end)
    peak_force = force[nb - 1]
    peak_step = 0
    # the sensor force one step before and after the peak (core.extrema.parabolic_peak)
    previous = peak_before = peak_after = peak_force
    after_pending = False
    overlap_force_max = overlap_force.copy()
    row = 1
    half_dt = 0.5 * dt
    until_sample = sample_every  # a countdown, not step % sample_every: a division a step
    # an undamped chain books no damping power: its dissipation stays exactly 0 (the sum
    # of +0 and the -0 of (f_el - f_el) d' is +0)
    for step in range(1, n_steps + 1):
        if undamped:
            _drift(v, z, accel, half_dt, dt)
            _elastic_contacts(z, chain, force, overlap_force)
        else:
            _kick_drift(v, z, v_predicted, dissipated, accel, power, half_dt, dt)
            if laws is None:
                chain1d_contacts(z, v_predicted, chain, force, power, overlap_force)
            else:
                chain1d_contacts_laws(z, v_predicted, chain, laws, laws.state, force, power,
                                      overlap_force, sensor)
        if sensor:
            cap_kick_drift(cap, cap_predicted, cap_accel, half_dt, dt)
            if laws is None:
                cap_accel = cap_acceleration(
                    chain1d_cap_contact(z, v_predicted, chain, cap_predicted, force, power,
                                        overlap_force), cap, k_s, inv_cap_mass)
            else:
                cap_accel = cap_acceleration(
                    _law_cap_contact(z, v_predicted, chain, laws, laws.state, cap_predicted,
                                     force, power, overlap_force), cap, k_s, inv_cap_mass)
            cap[CAP_VELOCITY] += half_dt * cap_accel
        # one pass: new accelerations, closing kick, dissipation; the striker and bead 1
        # (_accel's two branches) apart, so that the rest is one loop without a branch
        for i in range(min(2, nb)):
            _closing_kick(i, force, inv_mass, gravity, held, half_dt, accel, v,
                          overlap_force, overlap_force_max)
            if not undamped:
                dissipated[i] += half_dt * power[i]
        for i in range(2, nb):  # i > 1: LLVM folds _accel's two branches away
            _closing_kick(i, force, inv_mass, gravity, held, half_dt, accel, v,
                          overlap_force, overlap_force_max)
            if not undamped:
                dissipated[i] += half_dt * power[i]
        sensor_force = force[nb - 1]
        if sensor_force > peak_force:
            peak_before, peak_force, peak_step, after_pending = previous, sensor_force, step, True
        elif after_pending:
            peak_after, after_pending = sensor_force, False
        previous = sensor_force
        until_sample -= 1
        if until_sample == 0:
            until_sample = sample_every
            kinetic = 0.0
            contact = 0.0
            gravity_pe = 0.0
            dissipated_sum = 0.0
            for i in range(nb):  # _energies and the dissipation in one pass
                kinetic += half_mass[i] * v[i] * v[i]
                contact += overlap_force[i]
                gravity_pe += weight[i] * z[i]
                dissipated_sum += dissipated[i]
            contact *= fraction
            if sensor:
                cap_kinetic, cap_spring = cap_energies(cap, k_s, m_c)
                kinetic += cap_kinetic
                contact += cap_spring
            total = kinetic + contact + gravity_pe + dissipated_sum
            if laws is not None:
                plastic = plastic_total(laws)
                total += plastic
            if row < n_samples:
                _record(row, force, kinetic, contact, gravity_pe, dissipated_sum, samples)
                if sensor:
                    samples.sensor_signal[row] = cap_signal(cap, k_s)
                if laws is not None:
                    laws.dissipated_plastic[row] = plastic
                if states is not None:
                    if row % states.every == 0:
                        _record_state(row // states.every, z, v, force, states)
                row += 1
            status = energy_guard(total, energy_start, allowed_drift)
            if status != STATUS_OK:
                return status, step, row
    peak_force, peak_time = parabolic_peak(peak_before, peak_force, peak_after,
                                           not after_pending, peak_step, dt)
    if laws is None:
        _record_extrema(peak_force, peak_time,
                        _overlaps_of_overlap_force(overlap_force_max, chain.hertz_coef), samples)
    else:
        _record_extrema(peak_force, peak_time, laws.state[:, STATE_MAX_OVERLAP].copy(), samples)
    chain1d_by_contact(dissipated, samples.dissipated_by_contact)  # the last step: a sample
    return STATUS_OK, n_steps, row


# --- Takahashi-Imada: processed Verlet, fourth order for smooth forces ---------------------
#
# Velocity Verlet on the modified force F - (dt^2 / 12) K M^-1 F (K: the contact stiffness
# matrix), with the output processor z^ = z + (dt^2 / 12) a, v^ = v + (dt^2 / 12) M^-1 K v
# applied to every sample (Takahashi & Imada, J. Phys. Soc. Jpn. 53, 3765 (1984)). Both
# need K times a vector, which on a chain is one pass over the contacts with the law's
# stiffness k_c = (3/2) A sqrt(d_c) (contact.hertz_stiffness_of_root), whose square root the
# force already took: a step costs no square root more than Verlet. The processor's effect
# on the forces and the contact energy is taken to first order in dt^2 (an O(dt^4)
# remainder). The Tsuji damping force enters the dynamics fully but not the correction
# terms, and its d^(1/4) onset is not smooth, so with damping on the scheme is fourth order
# only in its elastic part.


@njit(cache=True, inline="always")
def _contact_terms_with_stiffness(d, d_dot, a_coef, gamma_coef):
    """(force, damping power, elastic stiffness) of one contact."""
    f, f_el, root = hertz_normal_root(d, d_dot, a_coef, gamma_coef)
    return f, (f - f_el) * d_dot, hertz_stiffness_of_root(a_coef, root)


@njit(cache=True, inline="always")
def _contacts_with_stiffness(z, v, chain, force, power, overlap, stiff):
    """Per contact: force, damping power, overlap and elastic stiffness; branch-free like
    chain1d_contacts."""
    length, a_coef, gamma_coef = chain.contact_length, chain.hertz_coef, chain.tsuji_coef
    nb = z.shape[0]
    for c in range(nb - 1):
        d = max(length[c] - (z[c] - z[c + 1]), 0.0)
        overlap[c] = d
        force[c], power[c], stiff[c] = _contact_terms_with_stiffness(
            d, v[c + 1] - v[c], a_coef[c], gamma_coef[c])
    c = nb - 1
    d = max(length[c] - z[c], 0.0)
    overlap[c] = d
    force[c], power[c], stiff[c] = _contact_terms_with_stiffness(d, -v[c], a_coef[c],
                                                                 gamma_coef[c])


@njit(cache=True, inline="always")
def _stiffness_times(x, stiff, out):
    """out[c] = k_c (x_{c+1} - x_c): the change of contact force c when the bodies move by
    x (the sensor, body N + 1, stays)."""
    nb = x.shape[0]
    for c in range(nb - 1):
        out[c] = stiff[c] * (x[c + 1] - x[c])
    out[nb - 1] = -stiff[nb - 1] * x[nb - 1]


@njit(cache=True, inline="always")
def _kick_modified(force, power, stiff, inv_mass, gravity, held, eps, half_dt, accel,
                   accel_mod, corr, v, dissipated):
    """New accelerations from the contact forces (``accel``) and from the modified force
    F + eps J a (``accel_mod``, ``corr`` = J a per contact), then the closing half kick."""
    nb = force.shape[0]
    for i in range(nb):
        accel[i] = _accel(i, force, inv_mass, gravity, held)
    _stiffness_times(accel, stiff, corr)
    accel_mod[0] = accel[0] + eps * corr[0] * inv_mass[0]
    for i in range(1, nb):
        accel_mod[i] = accel[i] + eps * (corr[i] - corr[i - 1]) * inv_mass[i]
    for i in range(nb):
        v[i] += half_dt * accel_mod[i]
        dissipated[i] += half_dt * power[i]


@njit(cache=True, inline="always")
def _processed_terms(i, dv, v, z, overlap, stiff, corr, accel, half_mass, weight, eps):
    """Body i's kinetic and gravitational energy and contact i's energy at the processed
    state, to first order in eps. Kinetic: (1/2) v^T M v + eps v^T K v, with contact i's
    share k_i dv^2 (dv: its closing speed). Contact: its overlap moves by corr / k, so its
    energy by f_el corr / k = (2/3) d corr, written as (2/3) of the bracket below."""
    d = overlap[i]
    return (half_mass[i] * v[i] * v[i] + eps * stiff[i] * dv * dv,
            d * (HERTZ_ENERGY_FRACTION * stiff[i] * d + eps * corr[i]),
            weight[i] * (z[i] + eps * accel[i]))


@njit(cache=True, inline="always")
def _processed_sample(row, z, v, force, overlap, stiff, corr, accel, half_mass, weight, eps,
                      dissipated, samples):
    """Record sample row at the processed state z + eps a, v + eps M^-1 K v (one pass; the
    processed force of contact c is f_c + eps corr_c); return its total energy."""
    nb = z.shape[0]
    kinetic = 0.0
    contact = 0.0
    gravity_pe = 0.0
    dissipated_sum = 0.0
    for i in range(nb - 1):
        kinetic_i, contact_i, gravity_pe_i = _processed_terms(
            i, v[i + 1] - v[i], v, z, overlap, stiff, corr, accel, half_mass, weight, eps)
        kinetic += kinetic_i
        contact += contact_i
        gravity_pe += gravity_pe_i
        dissipated_sum += dissipated[i]
        samples.contact_force[row, i] = force[i] + eps * corr[i]
    i = nb - 1  # the last contact: the sensor does not move
    kinetic_i, contact_i, gravity_pe_i = _processed_terms(
        i, -v[i], v, z, overlap, stiff, corr, accel, half_mass, weight, eps)
    kinetic += kinetic_i
    contact = (contact + contact_i) * (2.0 / 3.0)
    gravity_pe += gravity_pe_i
    dissipated_sum += dissipated[i]
    samples.contact_force[row, i] = force[i] + eps * corr[i]
    _record_energy(row, kinetic, contact, gravity_pe, dissipated_sum, samples)
    return kinetic + contact + gravity_pe + dissipated_sum


# reassoc lets LLVM vectorise the sample's energy sums: 147 -> 114 ns a step at one sample
# per step (21 beads); the forces come out bit-identical, the energies differ at 1e-16
@njit(cache=True, fastmath={"reassoc"})
def integrate_chain1d_ti(chain, state, run, samples):
    """``integrate_chain1d`` with the Takahashi-Imada scheme; same arguments and returns.

    z and v hold the kernel's (unprocessed) state at the end; the samples are processed,
    and so is the peak sensor force over every step (f + eps corr, as the samples). The
    largest overlaps are those of the unprocessed state: the processor moves an overlap by
    eps (a_{c+1} - a_c), ~1e-8 of it at dt: auto, and tracking it cost 25 % of a step.
    The initial state is taken as processed already: at t = 0 the striker's contact is
    unloaded (zero stiffness) and the chain rests, so the inverse processor is the identity
    up to the static preload's O(dt^2 g) shift.
    """
    z, v = state.height, state.velocity
    gravity, held = chain.gravity, chain.precompression
    dt, n_steps, sample_every = run.dt, run.n_steps, run.sample_every
    allowed_drift = run.energy_tolerance * run.energy_scale
    nb = z.shape[0]
    force, power, overlap, accel, inv_mass, half_mass, weight = _workspace(chain)
    stiff = np.zeros(nb)
    corr = np.zeros(nb)
    accel_mod = np.zeros(nb)
    v_predicted = np.zeros(nb)
    dissipated = np.zeros(nb)
    eps = dt * dt / 12.0
    _contacts_with_stiffness(z, v, chain, force, power, overlap, stiff)
    _kick_modified(force, power, stiff, inv_mass, gravity, held, eps, 0.0, accel, accel_mod, corr,
                   v, dissipated)
    energy_start = _processed_sample(0, z, v, force, overlap, stiff, corr, accel, half_mass,
                                     weight, eps, dissipated, samples)
    peak_force = force[nb - 1] + eps * corr[nb - 1]
    peak_step = 0
    previous = peak_before = peak_after = peak_force
    after_pending = False
    overlap_max = overlap.copy()
    n_samples = samples.energy.shape[0]
    row = 1
    half_dt = 0.5 * dt
    until_sample = sample_every  # a countdown (integrate_chain1d)
    for step in range(1, n_steps + 1):
        _kick_drift(v, z, v_predicted, dissipated, accel_mod, power, half_dt, dt)
        _contacts_with_stiffness(z, v_predicted, chain, force, power, overlap, stiff)
        _kick_modified(force, power, stiff, inv_mass, gravity, held, eps, half_dt, accel, accel_mod,
                       corr, v, dissipated)
        for c in range(nb):
            overlap_max[c] = max(overlap_max[c], overlap[c])
        sensor_force = force[nb - 1] + eps * corr[nb - 1]
        if sensor_force > peak_force:
            peak_before, peak_force, peak_step, after_pending = previous, sensor_force, step, True
        elif after_pending:
            peak_after, after_pending = sensor_force, False
        previous = sensor_force
        until_sample -= 1
        if until_sample == 0 and row < n_samples:
            until_sample = sample_every
            total = _processed_sample(row, z, v, force, overlap, stiff, corr, accel, half_mass,
                                      weight, eps, dissipated, samples)
            row += 1
            status = energy_guard(total, energy_start, allowed_drift)
            if status != STATUS_OK:
                return status, step, row
    peak_force, peak_time = parabolic_peak(peak_before, peak_force, peak_after,
                                           not after_pending, peak_step, dt)
    _record_extrema(peak_force, peak_time, overlap_max, samples)
    chain1d_by_contact(dissipated, samples.dissipated_by_contact)  # the last step: a sample
    return STATUS_OK, n_steps, row


# --- Dormand-Prince 5(4), the adaptive accuracy reference ---------------------------------

# the dashpot work by contact type as extra states: striker_bead, bead_bead, bead_sensor
BY_CONTACT_STATES = 3


@njit(cache=True, inline="always")
def _by_contact_rates(power, dy, o):
    nb = power.shape[0]
    bead_bead = 0.0
    for c in range(1, nb - 1):
        bead_bead += power[c]
    dy[o] = power[0]
    dy[o + 1] = bead_bead
    dy[o + 2] = power[nb - 1]


@njit(cache=True, inline="always")
def _record_by_contact_states(y, o, n_contacts, out):
    """The split (as core.by_contact.chain1d_by_contact) from the extra states at ``y``."""
    out[OVERLAP_STRIKER_BEAD] = y[o]
    out[OVERLAP_BEAD_BEAD] = y[o + 1] if n_contacts >= 3 else math.nan
    out[OVERLAP_BEAD_SENSOR] = y[o + 2]
    out[OVERLAP_BEAD_GUIDE] = math.nan


@njit(cache=True, inline="always")
def _error_norm_rms_of_first(y, y_new, k, h, rtol, atol, n):
    """core.dopri5.error_norm_rms over the first n components (the dynamics and the total
    dissipation; the split by contact type is not controlled)."""
    err = 0.0
    for j in range(n):
        err += scaled_error(y, y_new, k, j, h, rtol, atol) ** 2
    return math.sqrt(err / n)


@njit(cache=True)
def _error_norm_rms_with_cap(y, y_new, k, h, rtol, atol, n, cap_offset):
    """_error_norm_rms_of_first over the first n components and the cap's two states at
    ``cap_offset`` (its displacement and velocity are dynamics, so they are controlled)."""
    err = 0.0
    for j in range(n):
        err += scaled_error(y, y_new, k, j, h, rtol, atol) ** 2
    for j in range(cap_offset, cap_offset + CAP_ENTRIES):
        err += scaled_error(y, y_new, k, j, h, rtol, atol) ** 2
    return math.sqrt(err / (n + CAP_ENTRIES))


@njit(cache=True, inline="always")
def _cap_offset(nb):
    """Where the cap's (w, w') sit in the DOPRI5 state: after the by-contact states."""
    return 2 * nb + 1 + BY_CONTACT_STATES


@njit(cache=True)
def _cap_sample(y, chain, kinetic, contact, row, samples):
    """Sample ``row``'s sensor_signal from the cap's state in ``y``; returns (kinetic,
    contact) with the cap's kinetic and spring energy added."""
    nb = chain.mass.shape[0]
    o = _cap_offset(nb)
    cap = y[o:o + CAP_ENTRIES]
    samples.sensor_signal[row] = cap_signal(cap, chain.sensor_stiffness)
    cap_kinetic, cap_spring = cap_energies(cap, chain.sensor_stiffness, chain.sensor_cap_mass)
    return kinetic + cap_kinetic, contact + cap_spring


@njit(cache=True)
def _chain1d_rhs(y, z_ref, chain, inv_mass, force, power, overlap_force, accel, z, v, dy):
    """dy/dt for y = [u (displacement from z_ref), v, dissipated energy, and that of the
    striker's, the bead-bead and the sensor's dashpots (out of the error norm)]; with the
    sensor cap, ``_cap_rhs`` after it."""
    nb = z_ref.shape[0]
    for i in range(nb):
        z[i] = z_ref[i] + y[i]
        v[i] = y[nb + i]
    chain1d_forces(z, v, chain, inv_mass, force, power, overlap_force, accel)
    for i in range(nb):
        dy[i] = v[i]
        dy[nb + i] = accel[i]
    dy[2 * nb] = _total(power)
    _by_contact_rates(power, dy, 2 * nb + 1)


@njit(cache=True)
def _cap_rhs(y, chain, inv_mass, force, power, overlap_force, accel, z, v, dy):
    """After ``_chain1d_rhs`` at y: the last contact again, on the sensor cap whose (w, w')
    end the state (core.sensor; in the error norm), and the rates it changes. Called on a
    flag taken once per run, so the rigid sensor's right-hand side stays as lean as before."""
    nb = z.shape[0]
    o = _cap_offset(nb)
    cap = y[o:o + CAP_ENTRIES]
    contact_force = chain1d_cap_contact(z, v, chain, cap, force, power, overlap_force)
    accel[nb - 1] = _accel(nb - 1, force, inv_mass, chain.gravity, chain.precompression)
    dy[2 * nb - 1] = accel[nb - 1]
    dy[2 * nb] = _total(power)
    _by_contact_rates(power, dy, 2 * nb + 1)
    dy[o + CAP_DISPLACEMENT] = cap[CAP_VELOCITY]
    dy[o + CAP_VELOCITY] = cap_acceleration(contact_force, cap, chain.sensor_stiffness,
                                            1.0 / chain.sensor_cap_mass)


@njit(cache=True)
def _law_rhs(y, z_ref, chain, laws, law_state, inv_mass, force, power, energy, z, v, dy):
    """``_chain1d_rhs`` and ``_cap_rhs`` for a chain with per-contact laws
    (structs.Chain1dLaws): every contact, the cap's too, by its law, with its state in
    ``law_state``, a working copy of the committed rows advanced in place
    (contact_laws.STAGE_COPY); ``energy`` gets each contact's stored energy."""
    nb = z_ref.shape[0]
    for i in range(nb):
        z[i] = z_ref[i] + y[i]
        v[i] = y[nb + i]
    sensor = chain.sensor_cap_mass > 0.0
    chain1d_contacts_laws(z, v, chain, laws, law_state, force, power, energy, sensor)
    if sensor:
        o = _cap_offset(nb)
        cap = y[o:o + CAP_ENTRIES]
        contact_force = _law_cap_contact(z, v, chain, laws, law_state, cap, force, power,
                                         energy)
        dy[o + CAP_DISPLACEMENT] = cap[CAP_VELOCITY]
        dy[o + CAP_VELOCITY] = cap_acceleration(contact_force, cap, chain.sensor_stiffness,
                                                1.0 / chain.sensor_cap_mass)
    for i in range(nb):
        dy[i] = v[i]
        dy[nb + i] = _accel(i, force, inv_mass, chain.gravity, chain.precompression)
    dy[2 * nb] = _total(power)
    _by_contact_rates(power, dy, 2 * nb + 1)


@njit(cache=True, inline="always")
def _copy_rows(source, target):
    """target[:] = source, for the law state rows (contact_laws.STAGE_COPY)."""
    for c in range(source.shape[0]):
        for j in range(source.shape[1]):
            target[c, j] = source[c, j]


@njit(cache=True, inline="always")
def _contact_overlap(z, cap_w, chain, c):
    """Contact c's overlap at heights z, the cap (if any) at displacement ``cap_w``, as
    ``chain1d_contacts_laws`` and ``_law_cap_contact`` take it."""
    nb = z.shape[0]
    if c < nb - 1:
        return max(chain.contact_length[c] - (z[c] - z[c + 1]), 0.0)
    return max(chain.contact_length[c] - (z[c] - cap_w), 0.0)


@njit(cache=True)
def _turned_overlap(dense, z_ref, chain, c, z, search, unit_start, unit_step):
    """The largest overlap of contact c over the step whose dense coefficients are ``dense``
    (core.dopri5's golden search over theta in 0..1; ``z`` a work array)."""
    nb = z_ref.shape[0]
    o = _cap_offset(nb) + CAP_DISPLACEMENT
    sensor = chain.sensor_cap_mass > 0.0
    theta = golden_start(unit_start, unit_step, search)
    for _ in range(PEAK_SEARCH_EVALUATIONS):
        th1 = 1.0 - theta
        for i in range(c, min(c + 2, nb)):
            z[i] = z_ref[i] + (dense[0, i] + theta * (dense[1, i] + th1 * (dense[2, i] + theta * (
                dense[3, i] + th1 * dense[4, i]))))
        cap_w = 0.0
        if sensor:
            cap_w = dense[0, o] + theta * (dense[1, o] + th1 * (dense[2, o] + theta * (
                dense[3, o] + th1 * dense[4, o])))
        theta = golden_next(search, _contact_overlap(z, cap_w, chain, c))
    return golden_best(search)[0]


@njit(cache=True)
def _commit_laws(dense, y, z_ref, z_end, chain, laws, law_start, law_stage, z, search,
                 unit_start, unit_step):
    """Commit an accepted step's law rows into ``laws.state`` (contact_laws.STAGE_COPY):
    the stages' copy ``law_stage``, unless a contact's largest stage overlap is not its
    overlap at the step's end ``z_end`` (it turned within the step, or a stage overshot):
    then the rows at the step's start ``law_start``, each contact loaded to its largest
    overlap on the dense output (order 4; a stage's own state is of order 1 only). Returns
    whether it took the second way (the FSAL stage is then evaluated again on them)."""
    nb = z_ref.shape[0]
    cap_w = y[_cap_offset(nb) + CAP_DISPLACEMENT] if chain.sensor_cap_mass > 0.0 else 0.0
    turned = False
    for c in range(nb):
        top = law_stage[c, STATE_MAX_OVERLAP]
        if top > law_start[c, STATE_MAX_OVERLAP] and _contact_overlap(z_end, cap_w, chain,
                                                                       c) < top:
            turned = True
    if not turned:
        _copy_rows(law_stage, laws.state)
        return False
    _copy_rows(law_start, laws.state)
    for c in range(nb):
        if law_stage[c, STATE_MAX_OVERLAP] > law_start[c, STATE_MAX_OVERLAP]:
            d = max(_turned_overlap(dense, z_ref, chain, c, z, search, unit_start, unit_step),
                    _contact_overlap(z_end, cap_w, chain, c))
            if d > laws.state[c, STATE_MAX_OVERLAP]:
                normal_force(laws.law[c], laws.params[c], laws.state[c], d, 0.0)
                laws.state[c, STATE_MAX_OVERLAP] = d
    return True


@njit(cache=True)
def _dense_peak(pieces, piece_start, piece_step, y_sample, z_ref, chain, inv_mass, force,
                power, overlap_force, accel, z_eval, v_eval, dy, laws, law_pieces, law_scratch):
    """(largest sensor force, its time) on the continuous extension over the steps
    ``pieces`` describe (core.dopri5, "the peak of a continuous extension"). With ``laws``,
    each evaluation starts from a copy of its piece's state at the piece's start
    (``law_pieces``) in ``law_scratch``: the committed state never moves."""
    search = np.zeros(SEARCH_ENTRIES)
    t = golden_start(piece_start, piece_step, search)
    for _ in range(PEAK_SEARCH_EVALUATIONS):
        k, theta = dense_piece(t, piece_start, piece_step)
        dense_state(pieces[k], theta, y_sample)
        if laws is None:
            _chain1d_rhs(y_sample, z_ref, chain, inv_mass, force, power, overlap_force, accel,
                         z_eval, v_eval, dy)
            if chain.sensor_cap_mass > 0.0:
                _cap_rhs(y_sample, chain, inv_mass, force, power, overlap_force, accel, z_eval,
                         v_eval, dy)
        else:
            _copy_rows(law_pieces[k], law_scratch)
            _law_rhs(y_sample, z_ref, chain, laws, law_scratch, inv_mass, force, power,
                     overlap_force, z_eval, v_eval, dy)
        t = golden_next(search, force[force.shape[0] - 1])
    return golden_best(search)


@njit(cache=True, inline="always")
def _keep_piece(pieces, piece_start, piece_step, k, dense, t_old, hs):
    """Keep the dense coefficients of the step from t_old over hs as piece k."""
    for q in range(dense.shape[0]):
        for j in range(dense.shape[1]):
            pieces[k, q, j] = dense[q, j]
    piece_start[k] = t_old
    piece_step[k] = hs


@njit(cache=True)
def integrate_chain1d_dopri5(chain, state, run, samples, laws=None, states=None):
    """Adaptive DOPRI5 on the chain1d equations, ``run`` a structs.Chain1dAdaptiveSteps;
    samples from its continuous extension at multiples of ``run.sample_interval``.

    The state is the displacement from the initial positions (not the positions), so the
    error control sees overlaps of micrometres, not heights of decimetres. Error norm: RMS of
    err_i / (atol + rtol max(|y_i|, |y_new_i|)); step control and dense output: core.dopri5.
    The extrema (``samples.extrema``, ``samples.max_overlap``, written by a run that returns
    STATUS_OK) are taken at every accepted step's end and every sample; the peak sensor
    force is then refined inside the steps around the largest of them, on the continuous
    extension (``_dense_peak``). ``laws`` as in ``integrate_chain1d`` (None: the Hertz
    loop alone); their state rows are not in the ODE vector (contact_laws.STAGE_COPY):
    ``laws.state`` holds the committed rows, the stages, samples and peak search copies.
    ``states`` as in ``integrate_chain1d``, each row from the dense output at its sample.
    Returns (status, accepted steps, samples written); ``state`` holds the final state.
    """
    z, v = state.height, state.velocity
    sample_interval, n_samples = run.sample_interval, run.n_samples
    rtol, atol = run.rtol, run.atol
    allowed_drift = run.energy_tolerance * run.energy_scale
    nb = z.shape[0]
    n = 2 * nb + 1 + BY_CONTACT_STATES  # the error norm: the first 2 nb + 1 (and the cap's)
    sensor = chain.sensor_cap_mass > 0.0
    cap_offset = _cap_offset(nb)
    if sensor:
        n += CAP_ENTRIES
    z_ref = z.copy()
    y = np.zeros(n)
    for i in range(nb):
        y[nb + i] = v[i]
    if sensor:
        for j in range(CAP_ENTRIES):
            y[cap_offset + j] = state.cap[j]
    stages = np.zeros((7, n))
    y_stage = np.zeros(n)
    force, power, overlap_force, accel, inv_mass, half_mass, weight = _workspace(chain)
    z_eval = np.zeros(nb)
    v_eval = np.zeros(nb)
    # per-contact laws: the stages' (then the step's samples') copy of the state rows, the
    # rows at the accepted step's start, and at the peak pieces' starts
    law_stage = np.zeros((nb, LAW_STATE))
    law_start = np.zeros((nb, LAW_STATE))
    law_pieces = np.zeros((2, nb, LAW_STATE))
    plastic = 0.0
    # _commit_laws's search over a step (theta in 0..1) and its work array
    search = np.zeros(SEARCH_ENTRIES)
    unit_start, unit_step = np.zeros(2), np.array([1.0, 0.0])
    z_turn = np.zeros(nb)
    if laws is None:
        _chain1d_rhs(y, z_ref, chain, inv_mass, force, power, overlap_force, accel, z_eval,
                     v_eval, stages[0])
        if sensor:
            _cap_rhs(y, chain, inv_mass, force, power, overlap_force, accel, z_eval, v_eval,
                     stages[0])
        kinetic, contact, gravity_pe = _energies(z_eval, v_eval, half_mass, weight,
                                                 overlap_force)
    else:  # t = 0 loads the committed rows (the preloads), as Verlet's first evaluation
        _law_rhs(y, z_ref, chain, laws, laws.state, inv_mass, force, power, overlap_force,
                 z_eval, v_eval, stages[0])
        kinetic, _, gravity_pe = _energies(z_eval, v_eval, half_mass, weight, overlap_force)
        contact = _total(overlap_force)  # overlap_force holds the energies
        plastic = plastic_total(laws)
        laws.dissipated_plastic[0] = plastic
    if sensor:
        kinetic, contact = _cap_sample(y, chain, kinetic, contact, 0, samples)
    energy_start = kinetic + contact + gravity_pe
    if laws is not None:
        energy_start += plastic
    _record(0, force, kinetic, contact, gravity_pe, 0.0, samples)
    if states is not None:
        _record_state(0, z_eval, v_eval, force, states)
    peak_force = force[nb - 1]
    peak_time = 0.0
    overlap_force_max = overlap_force.copy()
    # the steps around the largest force so far: the one that holds it (piece 0) and the
    # next (piece 1, kept once accepted: ``next_piece``); a step of 0 marks none
    pieces, piece_start, piece_step = peak_pieces(n)
    next_piece = True
    t = 0.0
    h = run.first_step
    steps = 0
    t_final = (n_samples - 1) * sample_interval
    dense = np.zeros((5, n))  # dense-output coefficients of the last accepted step
    y_sample = np.zeros(n)
    y_last_sample = np.zeros(n)
    dy_sample = np.zeros(n)
    row = 1
    while row < n_samples:
        last, hs = trial_step(t, h, t_final)
        if laws is not None:  # every trial starts from the committed rows
            _copy_rows(laws.state, law_stage)
        for stage in range(1, 7):
            stage_state(y, stages, stage, hs, y_stage)
            if laws is None:
                _chain1d_rhs(y_stage, z_ref, chain, inv_mass, force, power, overlap_force,
                             accel, z_eval, v_eval, stages[stage])
                if sensor:
                    _cap_rhs(y_stage, chain, inv_mass, force, power, overlap_force, accel,
                             z_eval, v_eval, stages[stage])
            else:
                _law_rhs(y_stage, z_ref, chain, laws, law_stage, inv_mass, force, power,
                         overlap_force, z_eval, v_eval, stages[stage])
        if sensor:
            err = _error_norm_rms_with_cap(y, y_stage, stages, hs, rtol, atol, 2 * nb + 1,
                                           cap_offset)
        else:
            err = _error_norm_rms_of_first(y, y_stage, stages, hs, rtol, atol, 2 * nb + 1)
        if not math.isfinite(err):
            return STATUS_NONFINITE, steps, row
        accepted, h = next_step_size(err, hs, h, last)
        if accepted:
            dense_coefficients(y, y_stage, stages, hs, dense)
            accept_step(y, y_stage, stages)
            if laws is not None:  # commit the rows (after the FSAL stage at the new y);
                # this step's samples advance a copy of the rows at its start
                _copy_rows(laws.state, law_start)
                if _commit_laws(dense, y, z_ref, z_eval, chain, laws, law_start, law_stage,
                                z_turn, search, unit_start, unit_step):
                    _law_rhs(y, z_ref, chain, laws, laws.state, inv_mass, force, power,
                             overlap_force, z_eval, v_eval, stages[0])
                _copy_rows(law_start, law_stage)
            t_old = t
            t = t_final if last else t + hs
            steps += 1
            if next_piece:
                _keep_piece(pieces, piece_start, piece_step, 1, dense, t_old, hs)
                if laws is not None:
                    _copy_rows(law_start, law_pieces[1])
                next_piece = False
            # the last stage's forces are those at the step's end (FSAL)
            end_force = force[nb - 1]
            for c in range(nb):
                overlap_force_max[c] = max(overlap_force_max[c], overlap_force[c])
            # every sample inside this step, from the dense output
            while row < n_samples and row * sample_interval <= t * (1 + 1e-14):
                dense_state(dense, (row * sample_interval - t_old) / hs, y_sample)
                if laws is None:
                    _chain1d_rhs(y_sample, z_ref, chain, inv_mass, force, power, overlap_force,
                                 accel, z_eval, v_eval, dy_sample)
                    if sensor:
                        _cap_rhs(y_sample, chain, inv_mass, force, power, overlap_force, accel,
                                 z_eval, v_eval, dy_sample)
                    kinetic, contact, gravity_pe = _energies(z_eval, v_eval, half_mass, weight,
                                                             overlap_force)
                else:
                    _law_rhs(y_sample, z_ref, chain, laws, law_stage, inv_mass, force, power,
                             overlap_force, z_eval, v_eval, dy_sample)
                    kinetic, _, gravity_pe = _energies(z_eval, v_eval, half_mass, weight,
                                                       overlap_force)
                    contact = _total(overlap_force)
                if sensor:
                    kinetic, contact = _cap_sample(y_sample, chain, kinetic, contact, row,
                                                   samples)
                _record(row, force, kinetic, contact, gravity_pe, y_sample[2 * nb], samples)
                y_last_sample[:] = y_sample
                total = kinetic + contact + gravity_pe + y_sample[2 * nb]
                if laws is not None:
                    plastic = plastic_total_of(laws, law_stage)
                    laws.dissipated_plastic[row] = plastic
                    total += plastic
                for c in range(nb):
                    overlap_force_max[c] = max(overlap_force_max[c], overlap_force[c])
                if states is not None:  # the sample's state, from the dense output
                    if row % states.every == 0:
                        _record_state(row // states.every, z_eval, v_eval, force, states)
                if force[nb - 1] > peak_force:
                    peak_force = force[nb - 1]
                    peak_time = row * sample_interval
                    _keep_piece(pieces, piece_start, piece_step, 0, dense, t_old, hs)
                    if laws is not None:
                        _copy_rows(law_start, law_pieces[0])
                    next_piece = True
                    piece_step[1] = 0.0
                row += 1
                status = energy_guard(total, energy_start, allowed_drift)
                if status != STATUS_OK:
                    return status, steps, row
            if end_force > peak_force:
                peak_force = end_force
                peak_time = t
                _keep_piece(pieces, piece_start, piece_step, 0, dense, t_old, hs)
                if laws is not None:
                    _copy_rows(law_start, law_pieces[0])
                next_piece = True
                piece_step[1] = 0.0
        if step_collapsed(h):
            return STATUS_NONFINITE, steps, row
    if piece_step[0] > 0.0 or piece_step[1] > 0.0:
        refined_force, refined_time = _dense_peak(
            pieces, piece_start, piece_step, y_sample, z_ref, chain, inv_mass, force, power,
            overlap_force, accel, z_eval, v_eval, dy_sample, laws, law_pieces, law_stage)
        if refined_force > peak_force:
            peak_force, peak_time = refined_force, refined_time
    if laws is None:
        _record_extrema(peak_force, peak_time,
                        _overlaps_of_overlap_force(overlap_force_max, chain.hertz_coef), samples)
    else:
        _record_extrema(peak_force, peak_time, laws.state[:, STATE_MAX_OVERLAP].copy(), samples)
    _record_by_contact_states(y_last_sample, 2 * nb + 1, nb, samples.dissipated_by_contact)
    for i in range(nb):
        z[i] = z_ref[i] + y[i]
        v[i] = y[nb + i]
    if sensor:
        for j in range(CAP_ENTRIES):
            state.cap[j] = y[cap_offset + j]
    return STATUS_OK, steps, n_samples
