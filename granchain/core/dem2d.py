"""dem2d / dem-fe forces and stepper: beads with spin between a flat striker, a flat sensor and
FE guides.

Unit-free numba kernels (MODEL.md sections 2-5). Bodies and conventions:

* beads 0..nb-1, top to bottom: centre ``pos[i]`` (x, y), velocity ``vel[i]``, spin ``omg[i]``
  (counter-clockwise positive);
* the striker: flat face at height ``st[0]`` moving vertically at ``st[1]`` (it is guided:
  the horizontal reaction of its contact goes into its guide and does no work);
* the sensor: flat face fixed at y = 0;
* guides: a ``beam.Frame`` (nodal-frame DOF ``u``, velocities ``gv``), one or more lines of
  elements; with ``integrate_beam = 0`` (rigid guides) ``u`` stays zero and only the
  contacts with the reference centre line are evaluated.

Contact c = 0 is striker / bead 0, c = 1..nb-1 joins bead c-1 (i, above) and bead c (j),
c = nb is bead nb-1 / sensor. Only these neighbours can touch in a guided chain. The unit
normal n points from j to i (flat faces: the face normal), t = (-n_y, n_x). Relative
tangential velocity xi_dot = (v_i - v_j).t - (R_i w_i + R_j w_j); the force on i is
f_n n + f_t t and the torque on each body is r_c x f_t = -R f_t (r_c = -R_i n for i and
+R_j n for j, both give the same sign). Bead-guide contacts (geometry in
``core.guide_contact``): closest point c(xi) on the deformed Hermite centre line of the
guide (local Newton search from the bead's previous element), normal from c to the bead,
the guide's surface point moving with the interpolated velocity and rotation rate; the
reaction -F goes to the element's nodes with the shape functions and the tangential force
adds a moment -R_G f_t on the beam.

Open bead-guide pairs are skipped while a bound on the speeds of beads and guide points
says their gap cannot have closed (``bg_state``); the tangential laws and their energy
account are in ``contact.mindlin_coulomb``. Choices are documented in docs/model.md.

Integration: velocity Verlet; the velocity-dependent forces (Tsuji and tangential dashpots,
Rayleigh damping) see the second-order predictor v + dt/2 a of the end-of-step velocity
(as in chain1d), so damping-free runs are plain symplectic velocity Verlet. The adaptive
DOPRI5 reference on the same forces is ``core.dem2d_dopri5``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.beam import (
    element_local_dofs,
    internal_force,
    mass_solve,
    quadratic_energy,
    subtract_matrix_product,
)
from granchain.core.contact import hertz_energy, hertz_normal, mindlin_coulomb
from granchain.core.guide_contact import (
    closest_point,
    curve_position,
    curve_velocity,
    spread_point_load,
)
from granchain.core.status import STATUS_OK, energy_guard

__all__ = ["SLOW_COLUMNS",
           "FLAG_BEAM", "FLAG_INCREMENTAL", "FLAG_FRICTION", "FLAG_LUMPED", "FLAG_RAYLEIGH",
           "TANGENTIAL_COLUMNS", "dem2d_forces", "dem2d_energy", "integrate_dem2d",
           "guide_acceleration", "first_samples"]

# Columns of a tangential history: xi, spring force, K, and the rates xi' and K'/K that the
# DOPRI5 driver reads (Verlet writes them too: cheaper than a branch in the inner loop).
TANGENTIAL_COLUMNS = 5

# ``flags`` entries
FLAG_BEAM, FLAG_INCREMENTAL, FLAG_FRICTION, FLAG_LUMPED, FLAG_RAYLEIGH = range(5)
# ``cc`` columns (per bead-bead / bead-flat contact) and ``gp`` entries (bead-guide)
C_A, C_GN, C_KT, C_GT, C_MU = range(5)
G_B, G_GN, G_KT, G_GT, G_MU, G_RG, G_LMAX = range(7)
# ``pw`` entries: powers of the damping forces; the step's sliding and tangential-stiffness
# dissipation (energies, not powers)
P_NORMAL, P_TANG, P_STRUCT, P_SLIDE, P_TSTIFF = range(5)
# columns of the slow history
SLOW_COLUMNS = ("guide_deflection", "kinetic", "contact", "guide_strain", "gravity",
                "dissipated_normal", "dissipated_tangential", "dissipated_sliding",
                "dissipated_structural")


@njit(cache=True, inline="always")
def _pair_contact(i, delta, nx, ny, rvx, rvy, spin, hvx, hvy, half_spin, dt, radius, a_coef,
                  gamma_n, k_t, gamma_t, mu, friction, incremental, tan, k, fb, tb, pw):
    """One closed contact (overlap ``delta`` > 0) of bead i with another body j: the normal
    (Hertz + Tsuji) and tangential (Mindlin-Coulomb) forces. Returns (f_n, f_x, f_y, f_t):
    the force (f_x, f_y) on i (already added to fb[i], with the torque -R f_t to tb[i]);
    the caller applies the reaction on j.

    Unit normal (nx, ny) from j to i; (rvx, rvy) = v_i - v_j and ``spin`` = R_i w_i + R_j w_j
    at the velocities the forces see, (hvx, hvy) and ``half_spin`` the same at the velocities
    that advance the tangential spring over dt (only their tangential part enters). Books
    the powers in ``pw`` and advances the tangential history ``tan[k]`` = (xi, spring, K,
    xi', K'/K = delta' / (2 delta)), the last two for the DOPRI5 driver's ODE form
    (TANGENTIAL_COLUMNS); a frictionless contact keeps its history.

    Speed: numba increfs every array argument of an inlined function and prunes the pair
    only when nothing else is released in between, so the arrays here are written after
    the law, unconditionally (an array used inside a branch kept its pair: ~30 % of a dem2d
    step), and callers read what they need before the call (an array whose last use fell
    inside it would be released there).
    """
    ddot = -(rvx * nx + rvy * ny)
    fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
    fx = fn * nx
    fy = fn * ny
    xi = tan[k, 0]
    spring = tan[k, 1]
    k_spring = tan[k, 2]
    xidot = tan[k, 3]
    log_rate = tan[k, 4]
    ft = 0.0
    damp_power = 0.0
    sliding_loss = 0.0
    stiffness_loss = 0.0
    if friction and mu > 0.0:
        xidot = -rvx * ny + rvy * nx - spin
        step = (-hvx * ny + hvy * nx - half_spin) * dt
        ft, xi, spring, k_spring, sliding_loss, stiffness_loss, damp = mindlin_coulomb(
            xi, xidot, step, delta, k_t, gamma_t, mu, fn, incremental, spring, k_spring)
        log_rate = 0.5 * ddot / delta
        damp_power = damp * xidot
        fx -= ft * ny
        fy += ft * nx
    tan[k, 0] = xi
    tan[k, 1] = spring
    tan[k, 2] = k_spring
    tan[k, 3] = xidot
    tan[k, 4] = log_rate
    pw[P_NORMAL] += (fn - fel) * ddot
    pw[P_TANG] -= damp_power
    pw[P_SLIDE] += sliding_loss
    pw[P_TSTIFF] += stiffness_loss
    fb[i, 0] += fx
    fb[i, 1] += fy
    tb[i] -= radius * ft
    return fn, fx, fy, ft


@njit(cache=True, inline="always")
def _open(tan, k):
    for j in range(tan.shape[1]):
        tan[k, j] = 0.0


@njit(cache=True, inline="always")
def _spring_energy(tan, k, incremental):
    if tan[k, 2] <= 0.0:
        return 0.0
    if incremental:
        return 0.5 * tan[k, 1] ** 2 / tan[k, 2]
    return 0.5 * tan[k, 2] * tan[k, 0] ** 2


@njit(cache=True)
def dem2d_forces(pos, vel, omg, st, u, gv, vel_h, omg_h, gv_h, dt, radius, mass, striker_mass,
                 gravity, cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tan_bb,
                 tan_bg, flags, ray, mdiag, m_el, fb, tb, fg, fn_out, q, qv, pw):
    """All forces at one state; the tangential histories advance by dt (0: no advance).

    ``vel``, ``omg``, ``st``, ``gv`` are the velocities the forces see (a Verlet step: the
    predicted end-of-step ones); ``vel_h``, ``omg_h``, ``gv_h`` the velocities that advance
    the tangential springs over dt (a Verlet step: the half-step ones, the midpoint rule).
    With dt = 0 pass the same arrays twice.

    Guide mass (Rayleigh alpha M v): ``mdiag`` the diagonal of M (lumped), ``m_el`` the
    element mass matrices (consistent, applied element by element).

    Bead-guide search state: ``bg_elem[i, g]`` the element, ``bg_state[i * ng + g]`` =
    (xi, travel at which an open pair is looked at again), ``bg_state[nb * ng, 0]`` the
    travel so far. dt = 0 evaluates every pair (initial state, static solves).

    Writes bead forces ``fb`` (nb, 2, gravity included), torques ``tb``, guide nodal forces
    ``fg`` (contact reactions minus K u and Rayleigh damping when the beam is integrated),
    normal contact forces ``fn_out`` (nb + 1); returns the vertical force on the striker
    (gravity included). ``pw`` receives the damping powers and the sliding dissipation.
    """
    # numba does not check bounds: a narrower history would be written past its end
    if tan_bb.shape[1] < TANGENTIAL_COLUMNS or tan_bg.shape[1] < TANGENTIAL_COLUMNS:
        raise ValueError("tangential histories need TANGENTIAL_COLUMNS columns")
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    friction = flags[FLAG_FRICTION] != 0
    for k in range(5):
        pw[k] = 0.0
    for i in range(nb):
        fb[i, 0] = 0.0
        fb[i, 1] = -mass * gravity
        tb[i] = 0.0
    if ray[2] > 0.0:  # viscous drag on the beads (used only to settle, as a relaxation)
        for i in range(nb):
            fb[i, 0] -= ray[2] * mass * vel[i, 0]
            fb[i, 1] -= ray[2] * mass * vel[i, 1]
            pw[P_STRUCT] += ray[2] * mass * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
    for k in range(fg.shape[0]):
        fg[k] = 0.0
    f_striker = -striker_mass * gravity
    # striker / bead 0: n = (0, -1), t = (1, 0); the striker neither moves sideways nor spins
    delta = radius - (st[0] - pos[0, 1])
    closing = vel[0, 1] - st[1]  # st's last use, before the helper (see _pair_contact)
    fn_out[0] = 0.0
    if delta > 0.0:
        fn, _fx, fy, _ft = _pair_contact(
            0, delta, 0.0, -1.0, vel[0, 0], closing, radius * omg[0],
            vel_h[0, 0], 0.0, radius * omg_h[0], dt, radius, cc[0, C_A], cc[0, C_GN],
            cc[0, C_KT], cc[0, C_GT], cc[0, C_MU], friction, incremental, tan_bb, 0, fb, tb, pw)
        fn_out[0] = fn
        f_striker -= fy
    else:
        _open(tan_bb, 0)
    # bead / bead
    for c in range(1, nb):
        i = c - 1
        j = c
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        d = math.sqrt(dx * dx + dy * dy)
        delta = 2.0 * radius - d
        fn_out[c] = 0.0
        if delta > 0.0:
            fn, fx, fy, ft = _pair_contact(
                i, delta, dx / d, dy / d, vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1],
                radius * (omg[i] + omg[j]), vel_h[i, 0] - vel_h[j, 0], vel_h[i, 1] - vel_h[j, 1],
                radius * (omg_h[i] + omg_h[j]), dt, radius, cc[c, C_A], cc[c, C_GN],
                cc[c, C_KT], cc[c, C_GT], cc[c, C_MU], friction, incremental, tan_bb, c, fb, tb,
                pw)
            fn_out[c] = fn
            fb[j, 0] -= fx
            fb[j, 1] -= fy
            tb[j] -= radius * ft
        else:
            _open(tan_bb, c)
    # last bead / sensor: n = (0, 1), t = (-1, 0)
    i = nb - 1
    delta = radius - pos[i, 1]
    fn_out[nb] = 0.0
    # cc's last use, before the helper (see _pair_contact)
    a_coef, gamma_n, k_t, gamma_t, mu = (cc[nb, C_A], cc[nb, C_GN], cc[nb, C_KT], cc[nb, C_GT],
                                         cc[nb, C_MU])
    if delta > 0.0:
        fn, _fx, _fy, _ft = _pair_contact(
            i, delta, 0.0, 1.0, vel[i, 0], vel[i, 1], radius * omg[i], vel_h[i, 0],
            vel_h[i, 1], radius * omg_h[i], dt, radius, a_coef, gamma_n, k_t, gamma_t, mu,
            friction, incremental, tan_bb, nb, fb, tb, pw)
        fn_out[nb] = fn
    else:
        _open(tan_bb, nb)
    # beads / guides
    ng = guide_elems.shape[0]
    rg = gp[G_RG]
    reach = radius + rg
    guide_friction = friction and gp[G_MU] > 0.0
    # Skip open pairs that cannot have closed yet: ``travel`` accumulates twice a bound on
    # how fast any bead and any point of a guide move (Hermite: |v| <= max nodal |v| +
    # 0.3 L max |theta'|), and a pair found open by a gap h is looked at again once the
    # travel has grown by h. Only while integrating (dt > 0): a static solve jumps.
    skip = dt > 0.0
    nk = nb * ng
    travel = bg_state[nk, 0]
    if skip:
        vmax = 0.0
        for i in range(nb):
            vmax = max(vmax, abs(vel[i, 0]) + abs(vel[i, 1]))
        if beam:
            vg = 0.0
            wg = 0.0
            for a in range(gv.shape[0] // 3):
                vg = max(vg, abs(gv[3 * a]) + abs(gv[3 * a + 1]))
                wg = max(wg, abs(gv[3 * a + 2]))
            vmax += vg + 0.3 * gp[G_LMAX] * wg
        travel += 2.0 * vmax * dt
        bg_state[nk, 0] = travel
    for i in range(nb):
        for g in range(ng):
            k = i * ng + g
            if skip and travel < bg_state[k, 1]:
                continue
            e, xi = closest_point(bg_elem[i, g], bg_state[k, 0], guide_elems[g, 0],
                                  guide_elems[g, 1], pos[i, 0], pos[i, 1], u, beam,
                                  elem_nodes, elem, q)
            bg_elem[i, g] = e
            bg_state[k, 0] = xi
            cx, cy = curve_position(e, xi, elem, q)
            dx = pos[i, 0] - cx
            dy = pos[i, 1] - cy
            d = math.sqrt(dx * dx + dy * dy)
            delta = reach - d
            if delta <= 0.0:
                _open(tan_bg, k)
                bg_state[k, 1] = travel - delta
                continue
            bg_state[k, 1] = -1.0  # in contact: look every step
            # the guide's surface point: its velocity and rotation rate, seen and half-step
            cvx = 0.0
            cvy = 0.0
            rate = 0.0
            if beam:
                element_local_dofs(e, gv, elem_nodes, elem, qv)
                cvx, cvy, rate = curve_velocity(e, xi, elem, qv)
            hvx = 0.0
            hvy = 0.0
            hrate = 0.0
            if guide_friction and beam and dt > 0.0:
                element_local_dofs(e, gv_h, elem_nodes, elem, qv)
                hvx, hvy, hrate = curve_velocity(e, xi, elem, qv)
            _fn, fx, fy, ft = _pair_contact(
                i, delta, dx / d, dy / d, vel[i, 0] - cvx, vel[i, 1] - cvy,
                radius * omg[i] + rg * rate, vel_h[i, 0] - hvx, vel_h[i, 1] - hvy,
                radius * omg_h[i] + rg * hrate, dt, radius, gp[G_B], gp[G_GN], gp[G_KT],
                gp[G_GT], gp[G_MU], friction, incremental, tan_bg, k, fb, tb, pw)
            if beam:  # the reaction, and the tangential force's moment -R_G f_t on the beam
                m = -rg * ft if guide_friction else 0.0
                spread_point_load(e, xi, -fx, -fy, m, elem_nodes, elem, fg)
    if beam:
        internal_force(u, elem_nodes, elem, fg)
        if flags[FLAG_RAYLEIGH] != 0:
            pw[P_STRUCT] += _rayleigh(gv, ray, k_el, elem_nodes, mdiag, m_el,
                                      flags[FLAG_LUMPED] != 0, fg)
    return f_striker


@njit(cache=True)
def _rayleigh(gv, ray, k_el, elem_nodes, mdiag, m_el, lumped, fg):
    """fg -= (alpha M + beta K) v, ray = (alpha, beta, bead drag); returns the power dissipated.

    M: the diagonal ``mdiag`` if lumped, else element by element from ``m_el``.
    """
    power = 0.0
    if ray[0] > 0.0:
        if lumped:
            for a in range(gv.shape[0]):
                f = ray[0] * mdiag[a] * gv[a]
                fg[a] -= f
                power += f * gv[a]
        else:
            power += subtract_matrix_product(gv, m_el, elem_nodes, ray[0], fg)
    if ray[1] > 0.0:
        power += subtract_matrix_product(gv, k_el, elem_nodes, ray[1], fg)
    return power


@njit(cache=True)
def dem2d_energy(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass, gravity, cc,
                 gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tan_bb, tan_bg,
                 flags, mdiag, m_el, q, out):
    """out[0:4] = kinetic (beads, striker, guides), contact (Hertz + tangential springs),
    guide strain, gravity (beads and striker, zero at y = 0).

    Guide kinetic energy (1/2) v^T M v from ``mdiag`` (lumped) or ``m_el`` (consistent)."""
    nb = pos.shape[0]
    incremental = flags[FLAG_INCREMENTAL] != 0
    kinetic = 0.5 * striker_mass * st[1] * st[1]
    pg = striker_mass * gravity * st[0]
    for i in range(nb):
        kinetic += 0.5 * mass * (vel[i, 0] ** 2 + vel[i, 1] ** 2) + 0.5 * inertia * omg[i] ** 2
        pg += mass * gravity * pos[i, 1]
    beam = flags[FLAG_BEAM] != 0
    if beam:
        if flags[FLAG_LUMPED] != 0:
            for a in range(gv.shape[0]):
                kinetic += 0.5 * mdiag[a] * gv[a] * gv[a]
        else:  # the same element-by-element quadratic form as the strain energy
            kinetic += quadratic_energy(gv, m_el, elem_nodes)
    pc = 0.0
    for c in range(nb + 1):
        if c == 0:
            delta = radius - (st[0] - pos[0, 1])
        elif c == nb:
            delta = radius - pos[nb - 1, 1]
        else:
            delta = 2.0 * radius - math.sqrt((pos[c - 1, 0] - pos[c, 0]) ** 2
                                             + (pos[c - 1, 1] - pos[c, 1]) ** 2)
        if delta > 0.0:
            pc += hertz_energy(delta, cc[c, C_A]) + _spring_energy(tan_bb, c, incremental)
    ng = guide_elems.shape[0]
    reach = radius + gp[G_RG]
    for i in range(nb):
        for g in range(ng):
            e, xi = closest_point(bg_elem[i, g], bg_state[i * ng + g, 0],
                                  guide_elems[g, 0], guide_elems[g, 1], pos[i, 0], pos[i, 1],
                                  u, beam,
                                  elem_nodes, elem, q)
            cx, cy = curve_position(e, xi, elem, q)
            delta = reach - math.sqrt((pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2)
            if delta > 0.0:
                pc += hertz_energy(delta, gp[G_B]) + _spring_energy(tan_bg, i * ng + g,
                                                                     incremental)
    out[0] = kinetic
    out[1] = pc
    out[2] = quadratic_energy(u, k_el, elem_nodes) if beam else 0.0
    out[3] = pg


@njit(cache=True)
def guide_acceleration(fg, minv_diag, mchol, lumped, ga):
    """ga = M^-1 fg on the free DOF, 0 on fixed DOF (where ``minv_diag`` is 0).

    Lumped: the diagonal ``minv_diag``. Consistent: a banded solve with the Cholesky factor
    ``mchol`` (``beam.Frame.mass_cholesky_banded``: fixed DOF decoupled, so their zeroed
    load gives zero acceleration).
    """
    nd = fg.shape[0]
    if lumped:
        for a in range(nd):
            ga[a] = minv_diag[a] * fg[a]
        return
    for a in range(nd):
        ga[a] = fg[a] if minv_diag[a] != 0.0 else 0.0
    mass_solve(mchol, ga)


@njit(cache=True, inline="always")
def first_samples(fn_out, en, out_fast, out_slow):
    """Row 0 of both histories, the state at t = 0 (no dissipation yet); returns its energy."""
    nb = fn_out.shape[0] - 1
    out_fast[0, 0] = fn_out[nb]
    out_fast[0, 1] = fn_out[0]
    out_slow[0, 0] = 0.0
    for k in range(4):
        out_slow[0, 1 + k] = en[k]
        out_slow[0, 5 + k] = 0.0
    return en[0] + en[1] + en[2] + en[3]


@njit(cache=True)
def integrate_dem2d(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass, gravity,
                    cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tan_bb,
                    tan_bg, flags, ray, mdiag, m_el, minv_diag, mchol, monitor, dt, n_steps,
                    fast_every, slow_every, energy_scale, energy_tolerance, out_fast, out_slow):
    """Advance the state ``n_steps`` steps of ``dt`` in place (velocity Verlet).

    Fast history ``out_fast[k] = (sensor force, striker force)`` every ``fast_every`` steps
    while rows remain; slow history ``out_slow[k, SLOW_COLUMNS]`` every ``slow_every``
    steps (both start with the initial state). ``monitor = (dof_axial, cos phi, sin phi)``
    of the node whose global x displacement is the guide deflection (dof < 0: none).
    Guide mass: ``mdiag`` (diagonal of M) and ``minv_diag`` (of M^-1, 0 on fixed DOF) for
    lumped mass; ``m_el`` (element matrices) and ``mchol`` (banded Cholesky factor of M,
    ``minv_diag`` then only marks the fixed DOF by 0) for consistent mass.
    The stability guard (non-finite state or energy drift > tolerance x scale) is checked
    at each slow sample. Returns (status, steps taken, fast rows, slow rows).
    """
    nb = pos.shape[0]
    nd = u.shape[0]
    beam = flags[FLAG_BEAM] != 0
    lumped = flags[FLAG_LUMPED] != 0
    fb = np.zeros((nb, 2))
    tb = np.zeros(nb)
    fg = np.zeros(nd)
    ga = np.zeros(nd)
    gvp = np.zeros(nd)
    vp = np.zeros((nb, 2))
    wp = np.zeros(nb)
    stp = np.zeros(2)
    fn_out = np.zeros(nb + 1)
    q = np.zeros(6)
    qv = np.zeros(6)
    pw = np.zeros(5)
    en = np.zeros(4)
    acc = np.zeros((nb, 2))
    alp = np.zeros(nb)
    mon = int(monitor[0])
    inv_m = 1.0 / mass
    inv_i = 1.0 / inertia
    inv_ms = 1.0 / striker_mass

    fs = dem2d_forces(pos, vel, omg, st, u, gv, vel, omg, gv, 0.0, radius, mass, striker_mass,
                      gravity, cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state,
                      tan_bb, tan_bg, flags, ray, mdiag, m_el, fb, tb, fg, fn_out, q, qv, pw)
    for i in range(nb):
        acc[i, 0] = fb[i, 0] * inv_m
        acc[i, 1] = fb[i, 1] * inv_m
        alp[i] = tb[i] * inv_i
    sa = fs * inv_ms
    if beam:
        guide_acceleration(fg, minv_diag, mchol, lumped, ga)
    p_old = np.zeros(3)
    p_old[0] = pw[P_NORMAL]
    p_old[1] = pw[P_TANG]
    p_old[2] = pw[P_STRUCT]
    diss = np.zeros(4)
    u0 = u[mon] if mon >= 0 else 0.0
    u1 = u[mon + 1] if mon >= 0 else 0.0
    n_fast = out_fast.shape[0]
    n_slow = out_slow.shape[0]
    dem2d_energy(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass, gravity, cc,
                 gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tan_bb, tan_bg,
                 flags, mdiag, m_el, q, en)
    e0 = first_samples(fn_out, en, out_fast, out_slow)
    kf = 1
    ks = 1
    half = 0.5 * dt
    for step in range(1, n_steps + 1):
        for i in range(nb):
            vel[i, 0] += half * acc[i, 0]
            vel[i, 1] += half * acc[i, 1]
            omg[i] += half * alp[i]
            pos[i, 0] += dt * vel[i, 0]
            pos[i, 1] += dt * vel[i, 1]
            vp[i, 0] = vel[i, 0] + half * acc[i, 0]
            vp[i, 1] = vel[i, 1] + half * acc[i, 1]
            wp[i] = omg[i] + half * alp[i]
        st[1] += half * sa
        st[0] += dt * st[1]
        stp[0] = st[0]
        stp[1] = st[1] + half * sa
        if beam:
            for a in range(nd):
                gv[a] += half * ga[a]
                u[a] += dt * gv[a]
                gvp[a] = gv[a] + half * ga[a]
        # vel, omg, gv hold the half-step velocities: they advance the tangential springs
        fs = dem2d_forces(pos, vp, wp, stp, u, gvp, vel, omg, gv, dt, radius, mass,
                          striker_mass, gravity, cc, gp, elem_nodes, elem, k_el, guide_elems,
                          bg_elem, bg_state, tan_bb, tan_bg, flags, ray, mdiag, m_el, fb, tb, fg,
                          fn_out, q, qv, pw)
        for i in range(nb):
            acc[i, 0] = fb[i, 0] * inv_m
            acc[i, 1] = fb[i, 1] * inv_m
            alp[i] = tb[i] * inv_i
            vel[i, 0] += half * acc[i, 0]
            vel[i, 1] += half * acc[i, 1]
            omg[i] += half * alp[i]
        sa = fs * inv_ms
        st[1] += half * sa
        if beam:
            guide_acceleration(fg, minv_diag, mchol, lumped, ga)
            for a in range(nd):
                gv[a] += half * ga[a]
        diss[0] += half * (p_old[0] + pw[P_NORMAL])
        diss[1] += half * (p_old[1] + pw[P_TANG])
        diss[1] += pw[P_TSTIFF]
        diss[2] += pw[P_SLIDE]
        diss[3] += half * (p_old[2] + pw[P_STRUCT])
        p_old[0] = pw[P_NORMAL]
        p_old[1] = pw[P_TANG]
        p_old[2] = pw[P_STRUCT]
        if kf < n_fast and step % fast_every == 0:
            out_fast[kf, 0] = fn_out[nb]
            out_fast[kf, 1] = fn_out[0]
            kf += 1
        if step % slow_every == 0:
            dem2d_energy(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass,
                         gravity, cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state,
                         tan_bb, tan_bg, flags, mdiag, m_el, q, en)
            total = en[0] + en[1] + en[2] + en[3] + diss[0] + diss[1] + diss[2] + diss[3]
            if ks < n_slow:
                if mon >= 0:
                    out_slow[ks, 0] = (monitor[1] * (u[mon] - u0)
                                       - monitor[2] * (u[mon + 1] - u1))
                for k in range(4):
                    out_slow[ks, 1 + k] = en[k]
                    out_slow[ks, 5 + k] = diss[k]
                ks += 1
            status = energy_guard(total, e0, energy_tolerance * energy_scale)
            if status != STATUS_OK:
                return status, step, kf, ks
    return STATUS_OK, n_steps, kf, ks


