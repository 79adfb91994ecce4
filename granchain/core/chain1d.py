"""chain1d: striker, N beads and a fixed flat sensor on one vertical axis (unit-free kernel).

Bodies 0..N (0 = striker, whose coordinate is the height of its flat face; 1..N = bead
centres, top to bottom); the sensor face is fixed at height 0. Contact c joins body c to
body c+1 (c = N: the last bead to the sensor) with overlap

    d_c = L_c - (z_c - z_{c+1}),  z_{N+1} = 0,

where L_c is the sum of the radii that meet (a flat face counts 0). Forces push body c up
and body c+1 down. Velocity Verlet; the Tsuji damping force is evaluated with a
second-order predictor of the end-of-step velocity, so the scheme stays second order with
damping on and is exactly velocity Verlet (symplectic) with damping off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.contact import hertz_energy, hertz_normal

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_ENERGY_GROWTH = 2
STATUS_WALL_TIME = 3

# Columns of the energy history written by the kernels.
ENERGY_COLUMNS = ("kinetic", "contact", "gravity", "dissipated")


@njit(cache=True)
def chain1d_forces(z, v, length, a_coef, gamma_coef, force, accel, mass, gravity):
    """Contact forces into ``force`` and accelerations into ``accel``; returns damping power."""
    nb = z.shape[0]
    for i in range(nb):
        accel[i] = -gravity
    power = 0.0
    for c in range(nb):
        lower_z = z[c + 1] if c + 1 < nb else 0.0
        lower_v = v[c + 1] if c + 1 < nb else 0.0
        delta = length[c] - (z[c] - lower_z)
        if delta > 0.0:
            ddot = -(v[c] - lower_v)
            f, f_el = hertz_normal(delta, ddot, a_coef[c], gamma_coef[c])
            power += (f - f_el) * ddot
            force[c] = f
            accel[c] += f / mass[c]
            if c + 1 < nb:
                accel[c + 1] -= f / mass[c + 1]
        else:
            force[c] = 0.0
    return power


@njit(cache=True)
def chain1d_energy(z, v, length, a_coef, mass, gravity, out):
    """Kinetic, contact and gravitational energy into out[0:3]."""
    nb = z.shape[0]
    ke = 0.0
    pg = 0.0
    for i in range(nb):
        ke += 0.5 * mass[i] * v[i] * v[i]
        pg += mass[i] * gravity * z[i]
    pc = 0.0
    for c in range(nb):
        lower_z = z[c + 1] if c + 1 < nb else 0.0
        delta = length[c] - (z[c] - lower_z)
        if delta > 0.0:
            pc += hertz_energy(delta, a_coef[c])
    out[0] = ke
    out[1] = pc
    out[2] = pg


@njit(cache=True)
def integrate_chain1d(
    z,
    v,
    mass,
    length,
    a_coef,
    gamma_coef,
    gravity,
    dt,
    n_steps,
    sample_every,
    energy_scale,
    energy_tolerance,
    out_force,
    out_energy,
):
    """Advance the chain ``n_steps`` steps of ``dt`` in place.

    Samples every ``sample_every`` steps, starting with the initial state, into
    ``out_force[k, c]`` (contact forces) and ``out_energy[k, :]`` (ENERGY_COLUMNS).
    The stability guard stops the run when a value is not finite or when the energy balance
    has drifted by more than ``energy_tolerance * energy_scale``.
    Returns (status, steps taken, samples written).
    """
    nb = z.shape[0]
    force = np.zeros(nb)
    accel = np.zeros(nb)
    energy = np.zeros(3)
    vp = np.zeros(nb)
    power = chain1d_forces(z, v, length, a_coef, gamma_coef, force, accel, mass, gravity)
    chain1d_energy(z, v, length, a_coef, mass, gravity, energy)
    e0 = energy[0] + energy[1] + energy[2]
    dissipated = 0.0
    n_samples = out_force.shape[0]
    for c in range(nb):
        out_force[0, c] = force[c]
    out_energy[0, 0] = energy[0]
    out_energy[0, 1] = energy[1]
    out_energy[0, 2] = energy[2]
    out_energy[0, 3] = 0.0
    k = 1
    half = 0.5 * dt
    for step in range(1, n_steps + 1):
        for i in range(nb):
            v[i] += half * accel[i]
            z[i] += dt * v[i]
        # predictor of v(t + dt) for the velocity-dependent damping force
        for i in range(nb):
            vp[i] = v[i] + half * accel[i]
        p_new = chain1d_forces(z, vp, length, a_coef, gamma_coef, force, accel, mass, gravity)
        for i in range(nb):
            v[i] += half * accel[i]
        dissipated += half * (power + p_new)
        power = p_new
        if step % sample_every == 0:
            chain1d_energy(z, v, length, a_coef, mass, gravity, energy)
            total = energy[0] + energy[1] + energy[2] + dissipated
            if k < n_samples:
                for c in range(nb):
                    out_force[k, c] = force[c]
                out_energy[k, 0] = energy[0]
                out_energy[k, 1] = energy[1]
                out_energy[k, 2] = energy[2]
                out_energy[k, 3] = dissipated
                k += 1
            if not math.isfinite(total):
                return STATUS_NONFINITE, step, k
            if abs(total - e0) > energy_tolerance * energy_scale:
                return STATUS_ENERGY_GROWTH, step, k
    return STATUS_OK, n_steps, k
