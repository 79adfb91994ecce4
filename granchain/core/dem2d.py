"""dem2d / dem-fe stepper: beads with spin between a flat striker, a flat sensor and FE guides.

Unit-free numba kernel (MODEL.md sections 2-5). Bodies and conventions:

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
+R_j n for j, both give the same sign). Bead-guide contacts: closest point c(xi) on the
deformed Hermite centre line of the guide (local Newton search from the bead's previous
element), normal from c to the bead, the guide's surface point moving with the
interpolated velocity and rotation rate; the reaction -F goes to the element's nodes with
the shape functions and the tangential force adds a moment -R_G f_t on the beam.

Open bead-guide pairs are skipped while a bound on the speeds of beads and guide points
says their gap cannot have closed (``bg_state``); the tangential laws and their energy
account are in ``contact.mindlin_coulomb``. Choices are documented in docs/model.md.

Integration: velocity Verlet; the velocity-dependent forces (Tsuji and tangential dashpots,
Rayleigh damping) see the second-order predictor v + dt/2 a of the end-of-step velocity
(as in chain1d), so damping-free runs are plain symplectic velocity Verlet.
``integrate_dem2d_dopri5`` is the adaptive DOPRI5 reference on the same forces (tangential
histories as ODE states, the Coulomb cap as a projection at accepted steps; docs/model.md,
"DOPRI5 for the 2-D levels").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.beam import (
    E_C,
    E_L,
    E_S,
    E_SL1,
    E_SL2,
    E_X1,
    E_Y1,
    element_local_dofs,
    hermite,
    internal_force,
    mass_solve,
    strain_energy,
    subtract_local,
    subtract_stiffness_product,
)
from granchain.core.contact import hertz_energy, hertz_normal, mindlin_coulomb
from granchain.core.dopri5 import E, stage_state
from granchain.core.status import STATUS_NONFINITE, STATUS_OK, energy_guard

__all__ = ["SLOW_COLUMNS",
           "FLAG_BEAM", "FLAG_INCREMENTAL", "FLAG_FRICTION", "FLAG_LUMPED", "FLAG_RAYLEIGH",
           "TANGENTIAL_COLUMNS", "closest_point", "dem2d_forces", "dem2d_energy",
           "integrate_dem2d", "integrate_dem2d_dopri5"]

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


@njit(cache=True)
def closest_point(e0, xi0, first, last, sx, sy, u, deformed, elem_nodes, elem, q):
    """Closest point to (sx, sy) on the (deformed, if ``deformed``) centre line of one guide.

    Newton on the squared distance, from (element ``e0``, parameter ``xi0``: the previous
    step's answer), walking to a neighbour while the parameter leaves [0, 1] (elements
    ``first``..``last-1`` form the guide). Newton converges quadratically and the distance
    is stationary in xi: once a step is below 1e-6 the remaining error (~1e-12 in xi) is far
    below any overlap, so a warm start usually needs one iteration. ``q`` (6,) receives the
    element-local DOF.
    Returns (element, xi in [0, 1]).
    """
    e = e0
    xi = xi0
    came_from = -1
    for walk in range(last - first + 1):
        if deformed:
            element_local_dofs(e, u, elem_nodes, elem, q)
        c = elem[e, E_C]
        s = elem[e, E_S]
        L = elem[e, E_L]
        dx = sx - elem[e, E_X1]
        dy = sy - elem[e, E_Y1]
        px = c * dx + s * dy
        py = -s * dx + c * dy
        a1 = L * (elem[e, E_SL1] + q[2])
        a2 = L * (elem[e, E_SL2] + q[5])
        xp = L + q[3] - q[0]
        if walk > 0:  # a new element: start from the projection on its chord
            xi = min(1.0, max(0.0, (px - q[0]) / xp))
        for _it in range(8):
            h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
            x = xi * L + (1.0 - xi) * q[0] + xi * q[3]
            y = h1 * q[1] + h2 * a1 + h3 * q[4] + h4 * a2
            yp = d1 * q[1] + d2 * a1 + d3 * q[4] + d4 * a2
            ypp = (12.0 * xi - 6.0) * (q[1] - q[4]) + (6.0 * xi - 4.0) * a1 \
                + (6.0 * xi - 2.0) * a2
            g1 = (x - px) * xp + (y - py) * yp
            gn = xp * xp + yp * yp
            g2 = gn + (y - py) * ypp
            if g2 < 0.25 * gn:  # far on the concave side: Gauss-Newton keeps it downhill
                g2 = gn
            step = g1 / g2
            xi = min(1.5, max(-0.5, xi - step))  # past an end: the walk takes over
            if abs(step) < 1e-6:  # Newton is quadratic: xi is now good to ~1e-12
                break
        if xi < 0.0 and e > first:
            if came_from == e - 1:  # both neighbours point at their shared node
                xi = 0.0
                break
            came_from = e
            e -= 1
        elif xi > 1.0 and e < last - 1:
            if came_from == e + 1:
                xi = 1.0
                break
            came_from = e
            e += 1
        else:
            break
    if xi < 0.0:
        xi = 0.0
    elif xi > 1.0:
        xi = 1.0
    return e, xi


@njit(cache=True, inline="always")
def _element_point(e, xi, elem, ox, oy, x0, u1, w1, t1, u2, w2, t2):
    """(ox, oy) + R (x, y) with x = x0 + (1 - xi) u1 + xi u2 (linear axial) and
    y = H1 w1 + H2 L t1 + H3 w2 + H4 L t2 (Hermite lateral), R the element's rotation."""
    c = elem[e, E_C]
    s = elem[e, E_S]
    L = elem[e, E_L]
    h1, h2, h3, h4, _d1, _d2, _d3, _d4 = hermite(xi)
    x = x0 + (1.0 - xi) * u1 + xi * u2
    y = h1 * w1 + h2 * L * t1 + h3 * w2 + h4 * L * t2
    return ox + c * x - s * y, oy + s * x + c * y


@njit(cache=True, inline="always")
def _curve_position(e, xi, elem, q):
    """Global position of the guide centre line at (e, xi), element-local DOF ``q``."""
    return _element_point(e, xi, elem, elem[e, E_X1], elem[e, E_Y1], xi * elem[e, E_L], q[0],
                          q[1], elem[e, E_SL1] + q[2], q[3], q[4], elem[e, E_SL2] + q[5])


@njit(cache=True, inline="always")
def _curve_velocity(e, xi, elem, qv):
    """Global velocity and rotation rate of the centre line at (e, xi), local rates ``qv``."""
    vx, vy = _element_point(e, xi, elem, 0.0, 0.0, 0.0, qv[0], qv[1], qv[2], qv[3], qv[4],
                            qv[5])
    _h1, _h2, _h3, _h4, d1, d2, d3, d4 = hermite(xi)
    rate = (d1 * qv[1] + d3 * qv[4]) / elem[e, E_L] + d2 * qv[2] + d4 * qv[5]
    return vx, vy, rate


@njit(cache=True, inline="always")
def _spread(e, xi, fx, fy, m, elem_nodes, elem, fg):
    """Add a point force (fx, fy) (global) and moment m at (e, xi) to the nodal loads fg."""
    c = elem[e, E_C]
    s = elem[e, E_S]
    L = elem[e, E_L]
    lx = c * fx + s * fy
    ly = -s * fx + c * fy
    h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
    p0 = (1.0 - xi) * lx
    p1 = h1 * ly + m * d1 / L
    p2 = L * h2 * ly + m * d2
    p3 = xi * lx
    p4 = h3 * ly + m * d3 / L
    p5 = L * h4 * ly + m * d4
    subtract_local(e, fg, elem_nodes, elem, -p0, -p1, -p2, -p3, -p4, -p5)  # fg += T^T p


@njit(cache=True, inline="always")
def _tangential(tan, k, xidot, xi_step, ddot, delta, kt, gt, mu, fn, incremental, pw):
    """Advance tangential state tan[k] = (xi, spring, K); returns f_t and books the energy.

    Also writes what the DOPRI5 driver's ODE form needs: tan[k, 3] = xi' and
    tan[k, 4] = K'/K = delta' / (2 delta) (TANGENTIAL_COLUMNS).
    """
    ft, xi_new, spring, k_new, slide, stiff, damp = mindlin_coulomb(
        tan[k, 0], xidot, xi_step, delta, kt, gt, mu, fn, incremental, tan[k, 1], tan[k, 2])
    tan[k, 0] = xi_new
    tan[k, 1] = spring
    tan[k, 2] = k_new
    tan[k, 3] = xidot
    tan[k, 4] = 0.5 * ddot / delta
    pw[P_TANG] -= damp * xidot
    pw[P_SLIDE] += slide
    pw[P_TSTIFF] += stiff
    return ft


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
                 gravity, cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tan_bb,
                 tan_bg, flags, ray, mdiag, me, fb, tb, fg, fn_out, q, qv, pw):
    """All forces at one state; the tangential histories advance by dt (0: no advance).

    ``vel``, ``omg``, ``st``, ``gv`` are the velocities the forces see (a Verlet step: the
    predicted end-of-step ones); ``vel_h``, ``omg_h``, ``gv_h`` the velocities that advance
    the tangential springs over dt (a Verlet step: the half-step ones, the midpoint rule).
    With dt = 0 pass the same arrays twice.

    Guide mass (Rayleigh alpha M v): ``mdiag`` the diagonal of M (lumped), ``me`` the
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
    # striker / bead 0: n = (0, -1), t = (1, 0)
    delta = radius - (st[0] - pos[0, 1])
    fn_out[0] = 0.0
    if delta > 0.0:
        ddot = vel[0, 1] - st[1]
        fn, fel = hertz_normal(delta, ddot, cc[0, C_A], cc[0, C_GN])
        pw[P_NORMAL] += (fn - fel) * ddot
        fn_out[0] = fn
        fb[0, 1] -= fn
        f_striker += fn
        if friction and cc[0, C_MU] > 0.0:
            xidot = vel[0, 0] - radius * omg[0]
            step = (vel_h[0, 0] - radius * omg_h[0]) * dt
            ft = _tangential(tan_bb, 0, xidot, step, ddot, delta, cc[0, C_KT], cc[0, C_GT],
                             cc[0, C_MU], fn, incremental, pw)
            fb[0, 0] += ft
            tb[0] -= radius * ft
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
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - vel[j, 0]
            rvy = vel[i, 1] - vel[j, 1]
            ddot = -(rvx * nx + rvy * ny)
            fn, fel = hertz_normal(delta, ddot, cc[c, C_A], cc[c, C_GN])
            pw[P_NORMAL] += (fn - fel) * ddot
            fn_out[c] = fn
            fx = fn * nx
            fy = fn * ny
            if friction and cc[c, C_MU] > 0.0:
                xidot = -rvx * ny + rvy * nx - radius * (omg[i] + omg[j])
                hx = vel_h[i, 0] - vel_h[j, 0]
                hy = vel_h[i, 1] - vel_h[j, 1]
                step = (-hx * ny + hy * nx - radius * (omg_h[i] + omg_h[j])) * dt
                ft = _tangential(tan_bb, c, xidot, step, ddot, delta, cc[c, C_KT], cc[c, C_GT],
                                 cc[c, C_MU], fn, incremental, pw)
                fx -= ft * ny
                fy += ft * nx
                tb[i] -= radius * ft
                tb[j] -= radius * ft
            fb[i, 0] += fx
            fb[i, 1] += fy
            fb[j, 0] -= fx
            fb[j, 1] -= fy
        else:
            _open(tan_bb, c)
    # last bead / sensor: n = (0, 1), t = (-1, 0)
    i = nb - 1
    delta = radius - pos[i, 1]
    fn_out[nb] = 0.0
    if delta > 0.0:
        ddot = -vel[i, 1]
        fn, fel = hertz_normal(delta, ddot, cc[nb, C_A], cc[nb, C_GN])
        pw[P_NORMAL] += (fn - fel) * ddot
        fn_out[nb] = fn
        fb[i, 1] += fn
        if friction and cc[nb, C_MU] > 0.0:
            xidot = -vel[i, 0] - radius * omg[i]
            step = (-vel_h[i, 0] - radius * omg_h[i]) * dt
            ft = _tangential(tan_bb, nb, xidot, step, ddot, delta, cc[nb, C_KT], cc[nb, C_GT],
                             cc[nb, C_MU], fn, incremental, pw)
            fb[i, 0] -= ft
            tb[i] -= radius * ft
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
            cx, cy = _curve_position(e, xi, elem, q)
            dx = pos[i, 0] - cx
            dy = pos[i, 1] - cy
            d = math.sqrt(dx * dx + dy * dy)
            delta = reach - d
            if delta <= 0.0:
                _open(tan_bg, k)
                bg_state[k, 1] = travel - delta
                continue
            bg_state[k, 1] = -1.0  # in contact: look every step
            cvx = 0.0
            cvy = 0.0
            rate = 0.0
            if beam:
                element_local_dofs(e, gv, elem_nodes, elem, qv)
                cvx, cvy, rate = _curve_velocity(e, xi, elem, qv)
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - cvx
            rvy = vel[i, 1] - cvy
            ddot = -(rvx * nx + rvy * ny)
            fn, fel = hertz_normal(delta, ddot, gp[G_B], gp[G_GN])
            pw[P_NORMAL] += (fn - fel) * ddot
            fx = fn * nx
            fy = fn * ny
            m = 0.0
            if guide_friction:
                xidot = -rvx * ny + rvy * nx - (radius * omg[i] + rg * rate)
                hvx = 0.0
                hvy = 0.0
                hrate = 0.0
                if beam and dt > 0.0:
                    element_local_dofs(e, gv_h, elem_nodes, elem, qv)
                    hvx, hvy, hrate = _curve_velocity(e, xi, elem, qv)
                hx = vel_h[i, 0] - hvx
                hy = vel_h[i, 1] - hvy
                step = (-hx * ny + hy * nx - (radius * omg_h[i] + rg * hrate)) * dt
                ft = _tangential(tan_bg, k, xidot, step, ddot, delta, gp[G_KT], gp[G_GT],
                                 gp[G_MU], fn, incremental, pw)
                fx -= ft * ny
                fy += ft * nx
                tb[i] -= radius * ft
                m = -rg * ft
            fb[i, 0] += fx
            fb[i, 1] += fy
            if beam:
                _spread(e, xi, -fx, -fy, m, elem_nodes, elem, fg)
    if beam:
        internal_force(u, elem_nodes, elem, fg)
        if flags[FLAG_RAYLEIGH] != 0:
            pw[P_STRUCT] += _rayleigh(gv, ray, ke, elem_nodes, mdiag, me,
                                      flags[FLAG_LUMPED] != 0, fg)
    return f_striker


@njit(cache=True)
def _rayleigh(gv, ray, ke, elem_nodes, mdiag, me, lumped, fg):
    """fg -= (alpha M + beta K) v, ray = (alpha, beta, bead drag); returns the power dissipated.

    M: the diagonal ``mdiag`` if lumped, else element by element from ``me``.
    """
    power = 0.0
    if ray[0] > 0.0:
        if lumped:
            for a in range(gv.shape[0]):
                f = ray[0] * mdiag[a] * gv[a]
                fg[a] -= f
                power += f * gv[a]
        else:
            power += subtract_stiffness_product(gv, me, elem_nodes, ray[0], fg)
    if ray[1] > 0.0:
        power += subtract_stiffness_product(gv, ke, elem_nodes, ray[1], fg)
    return power


@njit(cache=True)
def dem2d_energy(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass, gravity, cc,
                 gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tan_bb, tan_bg,
                 flags, mdiag, me, q, out):
    """out[0:4] = kinetic (beads, striker, guides), contact (Hertz + tangential springs),
    guide strain, gravity (beads and striker, zero at y = 0).

    Guide kinetic energy (1/2) v^T M v from ``mdiag`` (lumped) or ``me`` (consistent)."""
    nb = pos.shape[0]
    incremental = flags[FLAG_INCREMENTAL] != 0
    ke_sum = 0.5 * striker_mass * st[1] * st[1]
    pg = striker_mass * gravity * st[0]
    for i in range(nb):
        ke_sum += 0.5 * mass * (vel[i, 0] ** 2 + vel[i, 1] ** 2) + 0.5 * inertia * omg[i] ** 2
        pg += mass * gravity * pos[i, 1]
    beam = flags[FLAG_BEAM] != 0
    if beam:
        if flags[FLAG_LUMPED] != 0:
            for a in range(gv.shape[0]):
                ke_sum += 0.5 * mdiag[a] * gv[a] * gv[a]
        else:  # the same element-by-element quadratic form as the strain energy
            ke_sum += strain_energy(gv, me, elem_nodes)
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
            cx, cy = _curve_position(e, xi, elem, q)
            delta = reach - math.sqrt((pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2)
            if delta > 0.0:
                pc += hertz_energy(delta, gp[G_B]) + _spring_energy(tan_bg, i * ng + g,
                                                                     incremental)
    out[0] = ke_sum
    out[1] = pc
    out[2] = strain_energy(u, ke, elem_nodes) if beam else 0.0
    out[3] = pg


@njit(cache=True)
def _guide_accel(fg, minv_diag, mchol, lumped, ga):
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
def _first_samples(fn_out, en, out_fast, out_slow):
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
                    cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tan_bb,
                    tan_bg, flags, ray, mdiag, me, minv_diag, mchol, monitor, dt, n_steps,
                    fast_every, slow_every, energy_scale, energy_tolerance, out_fast, out_slow):
    """Advance the state ``n_steps`` steps of ``dt`` in place (velocity Verlet).

    Fast history ``out_fast[k] = (sensor force, striker force)`` every ``fast_every`` steps
    while rows remain; slow history ``out_slow[k, SLOW_COLUMNS]`` every ``slow_every``
    steps (both start with the initial state). ``monitor = (dof_axial, cos phi, sin phi)``
    of the node whose global x displacement is the guide deflection (dof < 0: none).
    Guide mass: ``mdiag`` (diagonal of M) and ``minv_diag`` (of M^-1, 0 on fixed DOF) for
    lumped mass; ``me`` (element matrices) and ``mchol`` (banded Cholesky factor of M,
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
                      gravity, cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tan_bb,
                      tan_bg, flags, ray, mdiag, me, fb, tb, fg, fn_out, q, qv, pw)
    for i in range(nb):
        acc[i, 0] = fb[i, 0] * inv_m
        acc[i, 1] = fb[i, 1] * inv_m
        alp[i] = tb[i] * inv_i
    sa = fs * inv_ms
    if beam:
        _guide_accel(fg, minv_diag, mchol, lumped, ga)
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
                 gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tan_bb, tan_bg,
                 flags, mdiag, me, q, en)
    e0 = _first_samples(fn_out, en, out_fast, out_slow)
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
                          striker_mass, gravity, cc, gp, elem_nodes, elem, ke, guide_elems,
                          bg_elem, bg_state, tan_bb, tan_bg, flags, ray, mdiag, me, fb, tb, fg,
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
            _guide_accel(fg, minv_diag, mchol, lumped, ga)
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
                         gravity, cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state,
                         tan_bb, tan_bg, flags, mdiag, me, q, en)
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


# --- Dormand-Prince 5(4), the adaptive accuracy reference ---------------------------------
#
# State y (the layout of ``_layout``): bead displacements from their t = 0 positions (2 nb),
# striker displacement (1), guide DOF displacements from t = 0 (nu: 0 for rigid guides),
# bead velocities (2 nb), spins (nb), striker velocity (1), guide DOF velocities (nu), one
# tangential state per contact (nb + 1 bead-bead / bead-flat, then nb x ng bead-guide: xi
# for the total form, the spring force for the incremental form), then five energies: the
# work of the normal dashpots, of the tangential dashpots, of the Rayleigh damping, the
# work put into the tangential springs W, and the springs' stiffness-change loss S.
# Bead rotation angles are not states: no force depends on them (spheres).
N_ENERGY_STATES = 5


@njit(cache=True, inline="always")
def _layout(nb, nu, nt):
    """Offsets (velocities, spins, striker velocity, guide velocities, tangential, energies)."""
    o_v = 2 * nb + 1 + nu
    o_w = o_v + 2 * nb
    o_sv = o_w + nb
    o_gv = o_sv + 1
    o_t = o_gv + nu
    return o_v, o_w, o_sv, o_gv, o_t, o_t + nt


@njit(cache=True, inline="always")
def _tangential_rates(tan, k, incremental):
    """(d state / dt, spring power in, stiffness loss) of one contact after a law evaluation.

    Uses the law's own (Coulomb-capped) spring F = tan[k, 1] and K = tan[k, 2] (0: open or
    frictionless). Incremental dF/dt = -K xi' + F min(K'/K, 0) (unloading scales F with K),
    total d xi / dt = xi'; the state may pass the cap inside a step (the force is capped) and
    the projection at the accepted step puts it back. Stiffness loss (E = F^2 / (2 K)
    stored): incremental E |K'/K|, total -E K'/K.
    """
    kk = tan[k, 2]
    if kk <= 0.0:
        return 0.0, 0.0, 0.0
    spring = tan[k, 1]
    xd = tan[k, 3]
    r = tan[k, 4]
    es = 0.5 * spring * spring / kk
    if incremental:
        return -kk * xd + spring * min(r, 0.0), -spring * xd, es * abs(r)
    return xd, -spring * xd, -es * r


@njit(cache=True)
def _dem2d_rhs(y, pos_ref, st_ref, u_ref, radius, mass, inertia, striker_mass, gravity, cc, gp,
               elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, flags, ray, mdiag, me,
               minv_diag, mchol, pos, vel, omg, st, u, gv, tan_bb, tan_bg, fb, tb, fg, ga,
               fn_out, q, qv, pw, dy):
    """dy/dt at state y; the work arrays (pos ... tan_bg, fn_out) are left at that state.

    The forces are ``dem2d_forces`` with dt = 0 (the tangential laws evaluated at the stage's
    tangential state, Coulomb cap applied, nothing advanced), the one contact law.
    """
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    nu = u.shape[0] if beam else 0
    nbb = tan_bb.shape[0]
    nbg = tan_bg.shape[0]
    o_v, o_w, o_sv, o_gv, o_t, o_e = _layout(nb, nu, nbb + nbg)
    for i in range(nb):
        pos[i, 0] = pos_ref[i, 0] + y[2 * i]
        pos[i, 1] = pos_ref[i, 1] + y[2 * i + 1]
        vel[i, 0] = y[o_v + 2 * i]
        vel[i, 1] = y[o_v + 2 * i + 1]
        omg[i] = y[o_w + i]
    st[0] = st_ref + y[2 * nb]
    st[1] = y[o_sv]
    for a in range(nu):
        u[a] = u_ref[a] + y[2 * nb + 1 + a]
        gv[a] = y[o_gv + a]
    col = 1 if incremental else 0
    for k in range(nbb):
        for j in range(5):
            tan_bb[k, j] = 0.0
        tan_bb[k, col] = y[o_t + k]
    for k in range(nbg):
        for j in range(5):
            tan_bg[k, j] = 0.0
        tan_bg[k, col] = y[o_t + nbb + k]
    fs = dem2d_forces(pos, vel, omg, st, u, gv, vel, omg, gv, 0.0, radius, mass, striker_mass,
                      gravity, cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state,
                      tan_bb, tan_bg, flags, ray, mdiag, me, fb, tb, fg, fn_out, q, qv, pw)
    inv_m = 1.0 / mass
    for i in range(nb):
        dy[2 * i] = vel[i, 0]
        dy[2 * i + 1] = vel[i, 1]
        dy[o_v + 2 * i] = fb[i, 0] * inv_m
        dy[o_v + 2 * i + 1] = fb[i, 1] * inv_m
        dy[o_w + i] = tb[i] / inertia
    dy[2 * nb] = st[1]
    dy[o_sv] = fs / striker_mass
    if beam:
        _guide_accel(fg, minv_diag, mchol, flags[FLAG_LUMPED] != 0, ga)
        for a in range(nu):
            dy[2 * nb + 1 + a] = gv[a]
            dy[o_gv + a] = ga[a]
    w_in = 0.0
    s_loss = 0.0
    for k in range(nbb):
        d, w, s = _tangential_rates(tan_bb, k, incremental)
        dy[o_t + k] = d
        w_in += w
        s_loss += s
    for k in range(nbg):
        d, w, s = _tangential_rates(tan_bg, k, incremental)
        dy[o_t + nbb + k] = d
        w_in += w
        s_loss += s
    dy[o_e] = pw[P_NORMAL]
    dy[o_e + 1] = pw[P_TANG]
    dy[o_e + 2] = pw[P_STRUCT]
    dy[o_e + 3] = w_in
    dy[o_e + 4] = s_loss


@njit(cache=True, inline="always")
def _stored_spring_energy(tan):
    total = 0.0
    for k in range(tan.shape[0]):
        if tan[k, 2] > 0.0:
            total += 0.5 * tan[k, 1] * tan[k, 1] / tan[k, 2]
    return total


@njit(cache=True)
def integrate_dem2d_dopri5(pos, vel, omg, st, u, gv, radius, mass, inertia, striker_mass,
                           gravity, cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem,
                           bg_state, tan_bb, tan_bg, flags, ray, mdiag, me, minv_diag, mchol,
                           monitor, sample_interval, slow_ratio, rtol, atol, h0, energy_scale,
                           energy_tolerance, out_fast, out_slow):
    """Adaptive DOPRI5 on the dem2d / dem-fe equations, landing on every sample time.

    Fast samples (``out_fast``, as ``integrate_dem2d``) at k x ``sample_interval`` while rows
    remain, slow samples (``out_slow``, SLOW_COLUMNS) every ``slow_ratio`` fast intervals;
    the run ends at the last sample time. Tangential histories are ODE states (see the
    layout above and docs/model.md, "DOPRI5 for the 2-D levels"): at each accepted step the
    Coulomb cap is applied to the stored state (a projection) and the histories of contacts
    that opened are reset. Step control as ``chain1d``'s DOPRI5; the error norm is the max
    (not the RMS) of |err_i| / (atol + rtol max(|y_i|, |y_new_i|)) over all states but the
    tangential ones: an RMS over the ~650 states of a dem-fe chain dilutes one contact's
    error by ~sqrt(n); the tangential states act only through the capped spring, whose
    effect on the velocities and spins is in the norm already (including them costs
    1.3-1.5x the steps: docs/model.md).
    Returns (status, accepted steps, fast rows, slow rows, time reached); the state arrays
    hold the final state.
    """
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    nd = u.shape[0]
    nu = nd if beam else 0
    nbb = tan_bb.shape[0]
    nbg = tan_bg.shape[0]
    nt = nbb + nbg
    o_v, o_w, o_sv, o_gv, o_t, o_e = _layout(nb, nu, nt)
    n = o_e + N_ENERGY_STATES
    col = 1 if incremental else 0
    pos_ref = pos.copy()
    st_ref = st[0]
    u_ref = u.copy()
    y = np.zeros(n)
    for i in range(nb):
        y[o_v + 2 * i] = vel[i, 0]
        y[o_v + 2 * i + 1] = vel[i, 1]
        y[o_w + i] = omg[i]
    y[o_sv] = st[1]
    for a in range(nu):
        y[o_gv + a] = gv[a]
    for k in range(nbb):
        y[o_t + k] = tan_bb[k, col]
    for k in range(nbg):
        y[o_t + nbb + k] = tan_bg[k, col]
    kst = np.zeros((7, n))
    y_stage = np.zeros(n)
    pw_ = np.zeros((nb, 2))  # work copies of the state, filled by each evaluation
    vw = np.zeros((nb, 2))
    ww = np.zeros(nb)
    sw = np.zeros(2)
    uw = u.copy()
    gw = gv.copy()
    tb5 = np.zeros((nbb, TANGENTIAL_COLUMNS))
    tg5 = np.zeros((nbg, TANGENTIAL_COLUMNS))
    fb = np.zeros((nb, 2))
    tb = np.zeros(nb)
    fg = np.zeros(nd)
    ga = np.zeros(nd)
    fn_out = np.zeros(nb + 1)
    q = np.zeros(6)
    qv = np.zeros(6)
    pw = np.zeros(5)
    en = np.zeros(4)
    mon = int(monitor[0])
    u0 = u[mon] if mon >= 0 else 0.0
    u1 = u[mon + 1] if mon >= 0 else 0.0
    n_fast = out_fast.shape[0]
    n_slow = out_slow.shape[0]
    m_end = max(n_fast - 1, (n_slow - 1) * slow_ratio)

    _dem2d_rhs(y, pos_ref, st_ref, u_ref, radius, mass, inertia, striker_mass, gravity, cc, gp,
               elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, flags, ray, mdiag, me,
               minv_diag, mchol, pw_, vw, ww, sw, uw, gw, tb5, tg5, fb, tb, fg, ga, fn_out, q,
               qv, pw, kst[0])
    dem2d_energy(pw_, vw, ww, sw, uw, gw, radius, mass, inertia, striker_mass, gravity, cc, gp,
                 elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tb5, tg5, flags, mdiag,
                 me, q, en)
    e0 = _first_samples(fn_out, en, out_fast, out_slow)
    kf = 1
    ks = 1
    t = 0.0
    h = h0
    steps = 0
    for m in range(1, m_end + 1):
        fast = m < n_fast
        slow = m % slow_ratio == 0 and ks < n_slow
        if not (fast or slow):
            continue
        t_target = m * sample_interval
        while t < t_target * (1 - 1e-14):
            last = t + h >= t_target
            hs = t_target - t if last else h
            for s in range(1, 7):
                stage_state(y, kst, s, hs, y_stage)
                _dem2d_rhs(y_stage, pos_ref, st_ref, u_ref, radius, mass, inertia,
                           striker_mass, gravity, cc, gp, elem_nodes, elem, ke, guide_elems,
                           bg_elem, bg_state, flags, ray, mdiag, me, minv_diag, mchol, pw_, vw,
                           ww, sw, uw, gw, tb5, tg5, fb, tb, fg, ga, fn_out, q, qv, pw, kst[s])
            # max norm, tangential states left out (see the docstring)
            err = 0.0
            for j in range(n):
                if o_t <= j < o_e:
                    continue
                e = 0.0
                for r in range(7):
                    e += E[r] * kst[r, j]
                sc = atol + rtol * max(abs(y[j]), abs(y_stage[j]))
                err = max(err, abs(hs * e / sc))
            if not math.isfinite(err):
                return STATUS_NONFINITE, steps, kf, ks, t
            factor = 0.9 * err ** -0.2 if err > 1e-10 else 5.0
            if err <= 1.0:
                t = t_target if last else t + hs
                for j in range(n):
                    y[j] = y_stage[j]
                    kst[0, j] = kst[6, j]
                # Coulomb cap as a projection: store the law's capped state (the last stage
                # was evaluated at the accepted state); opened contacts forget. The rates
                # see the state only through its capped value, so kst[0] stays valid.
                for k in range(nbb):
                    y[o_t + k] = tb5[k, col] if tb5[k, 2] > 0.0 else 0.0
                for k in range(nbg):
                    y[o_t + nbb + k] = tg5[k, col] if tg5[k, 2] > 0.0 else 0.0
                steps += 1
                h_next = hs * min(5.0, max(0.2, factor))
                h = max(h, h_next) if last else h_next
            else:
                h = hs * max(0.2, factor)
            if h < 1e-18:
                return STATUS_NONFINITE, steps, kf, ks, t
        # the work arrays hold the last evaluation, which is at the accepted state
        if fast:
            out_fast[kf, 0] = fn_out[nb]
            out_fast[kf, 1] = fn_out[0]
            kf += 1
        if slow:
            dem2d_energy(pw_, vw, ww, sw, uw, gw, radius, mass, inertia, striker_mass, gravity,
                         cc, gp, elem_nodes, elem, ke, guide_elems, bg_elem, bg_state, tb5,
                         tg5, flags, mdiag, me, q, en)
            stored = _stored_spring_energy(tb5) + _stored_spring_energy(tg5)
            d_norm = y[o_e]
            d_tang = y[o_e + 1] + y[o_e + 4]
            d_slide = y[o_e + 3] - stored - y[o_e + 4]
            d_struct = y[o_e + 2]
            total = en[0] + en[1] + en[2] + en[3] + d_norm + d_tang + d_slide + d_struct
            if mon >= 0:
                out_slow[ks, 0] = monitor[1] * (uw[mon] - u0) - monitor[2] * (uw[mon + 1] - u1)
            for k in range(4):
                out_slow[ks, 1 + k] = en[k]
            out_slow[ks, 5] = d_norm
            out_slow[ks, 6] = d_tang
            out_slow[ks, 7] = d_slide
            out_slow[ks, 8] = d_struct
            ks += 1
            status = energy_guard(total, e0, energy_tolerance * energy_scale)
            if status != STATUS_OK:
                return status, steps, kf, ks, t
    for i in range(nb):
        for c in range(2):
            pos[i, c] = pw_[i, c]
            vel[i, c] = vw[i, c]
        omg[i] = ww[i]
    st[0] = sw[0]
    st[1] = sw[1]
    for a in range(nu):
        u[a] = uw[a]
        gv[a] = gw[a]
    for k in range(nbb):
        for j in range(3):
            tan_bb[k, j] = tb5[k, j]
    for k in range(nbg):
        for j in range(3):
            tan_bg[k, j] = tg5[k, j]
    return STATUS_OK, steps, kf, ks, t
