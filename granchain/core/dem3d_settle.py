"""The dem3d-fe chain's static equilibrium: the minimum of its potential energy by FIRE
(docs/model.md section 15.9; issue 26 item 2). The dem3d-fe level's settle kernel,
called by models.dem3d_setup.

The frictionless forces of core.dem3d.dem3d_forces at zero velocity (no dashpot, no Rayleigh
force, no spring advance: dt = 0) are minus the gradient of the potential (the contacts'
Hertz energy, the tubes' strain, gravity), so a state where they vanish is an equilibrium,
and FIRE, which only ever descends, finds a minimum: the settled chain, or the squeezed one
where the tubes interfere with the beads. FIRE (Bitzek, Koskinen, Gähler, Moseler and
Gumbsch, Phys. Rev. Lett. 97, 170201, 2006; the semi-implicit Euler step and the half-step
back at an uphill step of FIRE 2.0, Guénolé et al., Comput. Mater. Sci. 175, 109584, 2020):
a damped dynamics whose velocity is turned towards the force while the power F . v is
positive, with a step that grows while it stays so; at an uphill step the velocity is
zeroed and the step halved.

The unknowns are the beads' centres and the tubes' free DOF (spins stay zero: frictionless
forces through the centres exert no torque on a bead). The striker is away (its face far
above). Unit-free and pure.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.dem3d import dem3d_forces, dem3d_work
from granchain.core.structs3d import BEAD3_MASS

# FIRE's parameters (Bitzek et al. 2006, Table 1's; FIRE 2.0 keeps them)
FIRE_N_MIN = 5  # power-positive steps before the step may grow
FIRE_GROW = 1.1
FIRE_SHRINK = 0.5
FIRE_ALPHA = 0.1  # the mixing's start
FIRE_ALPHA_SHRINK = 0.99

SETTLE_OK, SETTLE_UNCONVERGED, SETTLE_NOT_FINITE = range(3)


@njit(cache=True)
def _residual(fb, fg, inv_mass, weight, moment_scale, rotation):
    """The largest out-of-balance force: each bead's over ``weight``, each free tube DOF's
    over ``weight`` (translations) or ``weight * moment_scale`` (rotations)."""
    worst = 0.0
    for i in range(fb.shape[0]):
        for a in range(3):
            worst = max(worst, abs(fb[i, a]) / weight)
    for d in range(fg.shape[0]):
        if inv_mass[d] > 0.0:
            scale = weight * moment_scale if rotation[d] else weight
            worst = max(worst, abs(fg[d]) / scale)
    return worst


@njit(cache=True)
def relax_dem3d(model, state, dt_start, dt_max, max_steps, tolerance, weight, moment_scale,
                rotation):
    """Move ``state``'s bead centres and tube DOF (structs3d.Dem3dState, in place) to a
    minimum of the frictionless potential by FIRE (module docstring), from dt_start with
    steps up to dt_max, until every out-of-balance force is below ``tolerance`` (``_residual``'s
    scales: ``weight`` a bead's weight, ``moment_scale`` a length for the tubes' moments;
    ``rotation`` marks the tubes' rotational DOF) or ``max_steps`` steps. The velocities,
    spins and tangential histories are zero on return. Returns (status, steps, residual)."""
    pos, u = state.pos, state.tube_dof
    nb = pos.shape[0]
    nd = u.shape[0]
    nt = model.tube_elems.shape[0]
    work = dem3d_work(nb, nt, nd)
    fb, fg = work.bead_force, work.tube_force
    minv = model.inverse_mass
    inv_m = np.empty(nb)
    for i in range(nb):
        inv_m[i] = 1.0 / model.beads[i, BEAD3_MASS]
    zero3 = np.zeros((nb, 3))
    zero_d = np.zeros(nd)
    vb = np.zeros((nb, 3))
    vg = np.zeros(nd)
    state.vel[:] = 0.0
    state.spin[:] = 0.0
    state.tube_vel[:] = 0.0
    state.tan_pairs[:] = 0.0
    state.tan_tubes[:] = 0.0
    away = math.inf  # the striker's face: never touching
    dt = dt_start
    alpha = FIRE_ALPHA
    positive = 0
    residual = math.inf
    for step in range(max_steps + 1):
        dem3d_forces(model, pos, zero3, zero3, zero3, zero3, away, 0.0, 0.0, u, zero_d, zero_d,
                     state, 0.0, work)
        residual = _residual(fb, fg, minv, weight, moment_scale, rotation)
        if not math.isfinite(residual):
            return SETTLE_NOT_FINITE, step, residual
        if residual < tolerance:
            return SETTLE_OK, step, residual
        if step == max_steps:
            break
        power = 0.0
        v2 = 0.0
        f2 = 0.0
        for i in range(nb):
            for a in range(3):
                power += fb[i, a] * vb[i, a]
                v2 += vb[i, a] * vb[i, a]
                f2 += fb[i, a] * fb[i, a]
        for d in range(nd):
            if minv[d] > 0.0:
                power += fg[d] * vg[d]
                v2 += vg[d] * vg[d]
                f2 += fg[d] * fg[d]
        if power > 0.0:
            mix = alpha * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
            for i in range(nb):
                for a in range(3):
                    vb[i, a] = (1.0 - alpha) * vb[i, a] + mix * fb[i, a]
            for d in range(nd):
                if minv[d] > 0.0:
                    vg[d] = (1.0 - alpha) * vg[d] + mix * fg[d]
            positive += 1
            if positive > FIRE_N_MIN:
                dt = min(dt * FIRE_GROW, dt_max)
                alpha *= FIRE_ALPHA_SHRINK
        else:  # uphill: back half a step, stop, and take smaller steps
            positive = 0
            for i in range(nb):
                for a in range(3):
                    pos[i, a] -= 0.5 * dt * vb[i, a]
                    vb[i, a] = 0.0
            for d in range(nd):
                u[d] -= 0.5 * dt * vg[d]
                vg[d] = 0.0
            dt *= FIRE_SHRINK
            alpha = FIRE_ALPHA
        # semi-implicit Euler (FIRE 2.0)
        for i in range(nb):
            for a in range(3):
                vb[i, a] += dt * fb[i, a] * inv_m[i]
                pos[i, a] += dt * vb[i, a]
        for d in range(nd):
            vg[d] += dt * fg[d] * minv[d]
            u[d] += dt * vg[d]
    return SETTLE_UNCONVERGED, max_steps, residual
