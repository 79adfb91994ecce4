"""Adaptive Dormand-Prince 5(4) on the dem2d / dem-fe equations: the accuracy reference.

The forces are ``core.dem2d``'s (the one contact law); the tangential histories are ODE
states and the Coulomb cap a projection at accepted steps (docs/model.md, "DOPRI5 for the
2-D levels").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.dem2d import (
    FLAG_BEAM,
    FLAG_INCREMENTAL,
    FLAG_LUMPED,
    P_NORMAL,
    P_STRUCT,
    P_TANG,
    TANGENTIAL_COLUMNS,
    dem2d_energy,
    dem2d_forces,
    first_samples,
    guide_acceleration,
)
from granchain.core.dopri5 import (
    accept_step,
    error_norm_max,
    next_step_size,
    stage_state,
    step_collapsed,
    trial_step,
)
from granchain.core.status import STATUS_NONFINITE, STATUS_OK, energy_guard

__all__ = ["integrate_dem2d_dopri5"]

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
               elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, flags, ray, mdiag, m_el,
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
                      gravity, cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state,
                      tan_bb, tan_bg, flags, ray, mdiag, m_el, fb, tb, fg, fn_out, q, qv, pw)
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
        guide_acceleration(fg, minv_diag, mchol, flags[FLAG_LUMPED] != 0, ga)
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
                           gravity, cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem,
                           bg_state, tan_bb, tan_bg, flags, ray, mdiag, m_el, minv_diag, mchol,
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
               elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, flags, ray, mdiag, m_el,
               minv_diag, mchol, pw_, vw, ww, sw, uw, gw, tb5, tg5, fb, tb, fg, ga, fn_out, q,
               qv, pw, kst[0])
    dem2d_energy(pw_, vw, ww, sw, uw, gw, radius, mass, inertia, striker_mass, gravity, cc, gp,
                 elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tb5, tg5, flags, mdiag,
                 m_el, q, en)
    e0 = first_samples(fn_out, en, out_fast, out_slow)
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
            last, hs = trial_step(t, h, t_target)
            for s in range(1, 7):
                stage_state(y, kst, s, hs, y_stage)
                _dem2d_rhs(y_stage, pos_ref, st_ref, u_ref, radius, mass, inertia,
                           striker_mass, gravity, cc, gp, elem_nodes, elem, k_el, guide_elems,
                           bg_elem, bg_state, flags, ray, mdiag, m_el, minv_diag, mchol, pw_, vw,
                           ww, sw, uw, gw, tb5, tg5, fb, tb, fg, ga, fn_out, q, qv, pw, kst[s])
            # max norm, tangential states left out (see the docstring)
            err = error_norm_max(y, y_stage, kst, hs, rtol, atol, o_t, o_e)
            if not math.isfinite(err):
                return STATUS_NONFINITE, steps, kf, ks, t
            accepted, h = next_step_size(err, hs, h, last)
            if accepted:
                t = t_target if last else t + hs
                accept_step(y, y_stage, kst)
                # Coulomb cap as a projection: store the law's capped state (the last stage
                # was evaluated at the accepted state); opened contacts forget. The rates
                # see the state only through its capped value, so kst[0] stays valid.
                for k in range(nbb):
                    y[o_t + k] = tb5[k, col] if tb5[k, 2] > 0.0 else 0.0
                for k in range(nbg):
                    y[o_t + nbb + k] = tg5[k, col] if tg5[k, 2] > 0.0 else 0.0
                steps += 1
            if step_collapsed(h):
                return STATUS_NONFINITE, steps, kf, ks, t
        # the work arrays hold the last evaluation, which is at the accepted state
        if fast:
            out_fast[kf, 0] = fn_out[nb]
            out_fast[kf, 1] = fn_out[0]
            kf += 1
        if slow:
            dem2d_energy(pw_, vw, ww, sw, uw, gw, radius, mass, inertia, striker_mass, gravity,
                         cc, gp, elem_nodes, elem, k_el, guide_elems, bg_elem, bg_state, tb5,
                         tg5, flags, mdiag, m_el, q, en)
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
