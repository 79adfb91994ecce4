"""Adaptive Dormand-Prince 5(4) on the dem2d / dem-fe equations: the accuracy reference.

The forces are ``core.dem2d``'s (the one contact law); the tangential histories are ODE
states and the Coulomb cap a projection at accepted steps (docs/model.md, "DOPRI5 for the
2-D levels"). A normal law's state rows (core/normal_law.py: Thornton's largest overlap)
are not ODE states: the stages evaluate the law on a scratch copy of them, advanced along
the stages in order; an accepted step commits the scratch (its last stage is at the new
state), a rejected one recopies it from the committed rows.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.beam import guide_acceleration
from granchain.core.by_contact import (
    DOPRI5_SPLIT_STATES,
    add_spring_rates,
    dashpot_rates_by_contact,
    pair_type,
    record_by_contact_states,
)
from granchain.core.dem2d import (
    clear_history,
    deflection_start,
    dem2d_energy,
    dem2d_forces,
    dem2d_work,
    energy_balance,
    first_samples,
    fold_max,
    guide_deflection,
    record_extrema,
    record_fast,
    record_slow,
    record_state,
)
from granchain.core.dopri5 import (
    PEAK_SEARCH_EVALUATIONS,
    SEARCH_ENTRIES,
    accept_step,
    dense_coefficients,
    dense_piece,
    dense_state,
    error_norm_max,
    golden_best,
    golden_next,
    golden_start,
    next_step_size,
    peak_pieces,
    stage_state,
    step_collapsed,
    trial_step,
)
from granchain.core.normal_law import plastic_total
from granchain.core.prony import prony_forces, prony_rates
from granchain.core.sensor import cap_acceleration, cap_signal
from granchain.core.status import STATUS_NONFINITE, STATUS_OK, energy_guard
from granchain.core.structs import (
    BEAD_INERTIA,
    BEAD_INVERSE_MASS,
    CAP_DISPLACEMENT,
    CAP_ENTRIES,
    CAP_VELOCITY,
    DISSIPATED_ENTRIES,
    DISSIPATED_NORMAL,
    DISSIPATED_SLIDING,
    DISSIPATED_STRUCTURAL,
    DISSIPATED_TANGENTIAL,
    DISSIPATED_VISCOELASTIC,
    ENERGY_ENTRIES,
    FAST_SIGNAL,
    FLAG_BEAM,
    FLAG_INCREMENTAL,
    FLAG_LUMPED,
    FLAG_VISCOELASTIC,
    MONITOR_DOF,
    OVERLAP_BEAD_GUIDE,
    POWER_NORMAL,
    POWER_STRUCTURAL,
    POWER_TANGENTIAL,
    TANGENTIAL_RATE,
    TANGENTIAL_SPRING,
    TANGENTIAL_STIFFNESS,
    TANGENTIAL_STIFFNESS_RATE,
    TANGENTIAL_XI,
    Chain1dLaws,
    Dem2dState,
    Dem2dVelocities,
)
from granchain.core.top_plate import plate_accelerate, plate_gather

__all__ = ["integrate_dem2d_dopri5"]

# State y (the layout of ``_layout``): bead displacements from their t = 0 positions (2 nb),
# striker displacement (1), guide DOF displacements from t = 0 (nu: 0 for rigid guides),
# bead velocities (2 nb), spins (nb), striker velocity (1), guide DOF velocities (nu), one
# tangential state per contact (nb + 1 bead-bead / bead-flat, then nb x ng bead-guide: xi
# for the total form, the spring force for the incremental form), then five energies (from
# offset o_e, in this order): the work of the normal dashpots, of the tangential dashpots,
# of the structural damping, the work put into the tangential springs W, and the springs'
# stiffness-change loss S.
# Bead rotation angles are not states: no force depends on them (spheres).
# Viscoelastic guides (FLAG_VISCOELASTIC) add the Maxwell arms' internal forces after the
# tangential states (``Dem2dState.visco`` row by row; left out of the error norm like the
# tangential states: they act through the guide forces, whose effect is in it) and their
# dissipated energy after the five energies (WORK_VISCOELASTIC).
# The sensor cap on its spring (core.sensor; bodies.sensor_cap_mass > 0) adds its (w, w') at
# the end (``_cap_offset``), in the error norm: they are dynamics.
WORK_NORMAL, WORK_TANGENTIAL, WORK_STRUCTURAL, WORK_SPRINGS, LOSS_SPRING_STIFFNESS = range(5)
N_ENERGY_STATES = 5
WORK_VISCOELASTIC = N_ENERGY_STATES


@njit(cache=True, inline="always")
def _visco_count(model, at):
    """The number of arm states (0 unless the guides are viscoelastic and integrated)."""
    if model.flags[FLAG_VISCOELASTIC] != 0 and model.flags[FLAG_BEAM] != 0:
        return at.visco.size
    return 0


@njit(cache=True, inline="always")
def _layout(nb, nu, nt):
    """Offsets (velocities, spins, striker velocity, guide velocities, tangential, energies)."""
    o_v = 2 * nb + 1 + nu
    o_w = o_v + 2 * nb
    o_sv = o_w + nb
    o_gv = o_sv + 1
    o_t = o_gv + nu
    # the split by contact type (core.by_contact) between the tangential states and the
    # energies: out of the error norm, as the tangential states, so no step changes
    return o_v, o_w, o_sv, o_gv, o_t, o_t + nt + DOPRI5_SPLIT_STATES


@njit(cache=True, inline="always")
def _cap_offset(o_e, nv):
    """Where the cap's (w, w') sit: after the energies (and the viscoelastic work)."""
    return o_e + N_ENERGY_STATES + (1 if nv > 0 else 0)


@njit(cache=True, inline="always")
def _law_copy(laws):
    """A scratch of ``laws`` (structs.Chain1dLaws): its own copy of the state rows (None for
    None: an all-Hertz role compiles nothing of this)."""
    if laws is None:
        return None
    return Chain1dLaws(laws.law, laws.params, laws.state.copy())


@njit(cache=True, inline="always")
def _law_set(dst, src):
    """Copy the state rows of ``src`` into ``dst`` (nothing for None)."""
    if dst is None:
        return
    dst.state[:, :] = src.state


@njit(cache=True, inline="always")
def _piece_states(laws):
    """Room for the committed state rows at the start of the two peak pieces (None for
    None)."""
    if laws is None:
        return None
    return np.zeros((2, laws.state.shape[0], laws.state.shape[1]))


@njit(cache=True, inline="always")
def _keep_piece_state(pieces, k, laws):
    """Keep the committed state rows of ``laws`` as peak piece ``k``'s start (nothing for
    None)."""
    if laws is None:
        return
    pieces[k, :, :] = laws.state


@njit(cache=True, inline="always")
def _plastic(laws, guide_laws):
    """The work of yielding of both roles' laws (0 for None)."""
    total = 0.0
    if laws is not None:
        total += plastic_total(laws)
    if guide_laws is not None:
        total += plastic_total(guide_laws)
    return total


@njit(cache=True, inline="always")
def _tangential_rates(tan, k, incremental):
    """(d state / dt, spring power in, stiffness loss) of one contact after a law evaluation.

    Uses the law's own (Coulomb-capped) spring F and K (0: open or frictionless).
    Incremental dF/dt = -K xi' + F min(K'/K, 0) (unloading scales F with K), total
    d xi / dt = xi'; the state may pass the cap inside a step (the force is capped) and the
    projection at the accepted step puts it back. Stiffness loss (E = F^2 / (2 K) stored):
    incremental E |K'/K|, total -E K'/K.
    """
    kk = tan[k, TANGENTIAL_STIFFNESS]
    if kk <= 0.0:
        return 0.0, 0.0, 0.0
    spring = tan[k, TANGENTIAL_SPRING]
    xd = tan[k, TANGENTIAL_RATE]
    r = tan[k, TANGENTIAL_STIFFNESS_RATE]
    es = 0.5 * spring * spring / kk
    if incremental:
        return -kk * xd + spring * min(r, 0.0), -spring * xd, es * abs(r)
    return xd, -spring * xd, -es * r


@njit(cache=True)
def _dem2d_rhs(y, pos_ref, st_ref, u_ref, model, at, work, ga, dy, laws, guide_laws,
               mechanisms):
    """dy/dt at state y; ``at`` (a Dem2dState of work arrays) and ``work`` are left at that
    state.

    The forces are ``dem2d_forces`` with dt = 0 (the tangential laws evaluated at the stage's
    tangential state, Coulomb cap applied, nothing advanced), the one contact law; the
    normal laws' state rows (``laws``, ``guide_laws``: scratch copies, or None for Hertz)
    are advanced by the evaluation.
    """
    flags = model.flags
    pos = at.pos
    vel = at.vel
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    nu = at.guide_dof.shape[0] if beam else 0
    nbb = at.tan_pairs.shape[0]
    nbg = at.tan_guides.shape[0]
    nv = _visco_count(model, at)
    o_v, o_w, o_sv, o_gv, o_t, o_e = _layout(nb, nu, nbb + nbg + nv)
    o_p = o_t + nbb + nbg
    if nv > 0:
        flat = at.visco.reshape(nv)
        for j in range(nv):
            flat[j] = y[o_p + j]
    for i in range(nb):
        pos[i, 0] = pos_ref[i, 0] + y[2 * i]
        pos[i, 1] = pos_ref[i, 1] + y[2 * i + 1]
        vel[i, 0] = y[o_v + 2 * i]
        vel[i, 1] = y[o_v + 2 * i + 1]
        at.spin[i] = y[o_w + i]
    at.striker[0] = st_ref + y[2 * nb]
    at.striker[1] = y[o_sv]
    for a in range(nu):
        at.guide_dof[a] = u_ref[a] + y[2 * nb + 1 + a]
        at.guide_vel[a] = y[o_gv + a]
    col = TANGENTIAL_SPRING if incremental else TANGENTIAL_XI
    for k in range(nbb):
        clear_history(at.tan_pairs, k)
        at.tan_pairs[k, col] = y[o_t + k]
    for k in range(nbg):
        clear_history(at.tan_guides, k)
        at.tan_guides[k, col] = y[o_t + nbb + k]
    sensor = model.bodies.sensor_cap_mass > 0.0
    o_c = _cap_offset(o_e, nv)
    if sensor:  # the face the last bead touches, at the stage's cap state
        for j in range(CAP_ENTRIES):
            at.sensor_cap[j] = y[o_c + j]
    fs = dem2d_forces(model, at, Dem2dVelocities(vel, at.spin, at.guide_vel), 0.0, work, laws,
                      guide_laws, mechanisms)
    if sensor:
        dy[o_c + CAP_DISPLACEMENT] = at.sensor_cap[CAP_VELOCITY]
        dy[o_c + CAP_VELOCITY] = cap_acceleration(
            work.normal_force[nb], at.sensor_cap, model.bodies.sensor_stiffness,
            1.0 / model.bodies.sensor_cap_mass)
    if nv > 0:  # the guides' Maxwell arms at the stage's internal forces (core/prony.py)
        prony_forces(0.0, at.guide_vel, model.guides.elem_nodes, model.guides.elem,
                     model.guides.arms, at.visco, work.guide_force, work.local_dof)
        if beam and model.guides.top_plate.shape[0] > 0:  # the arms' share on the plate
            plate_gather(model.guides.top_plate, work.guide_force)
    beads = model.bodies.beads
    for i in range(nb):
        dy[2 * i] = vel[i, 0]
        dy[2 * i + 1] = vel[i, 1]
        dy[o_v + 2 * i] = work.bead_force[i, 0] * beads[i, BEAD_INVERSE_MASS]
        dy[o_v + 2 * i + 1] = work.bead_force[i, 1] * beads[i, BEAD_INVERSE_MASS]
        dy[o_w + i] = work.bead_torque[i] / beads[i, BEAD_INERTIA]
    dy[2 * nb] = at.striker[1]
    dy[o_sv] = fs / model.bodies.striker_mass
    if beam:
        guide_acceleration(work.guide_force, model.guides.inverse_mass_diagonal,
                           model.guides.mass_cholesky, flags[FLAG_LUMPED] != 0, ga)
        if model.guides.top_plate.shape[0] > 0:
            plate_accelerate(model.guides.top_plate, work.guide_force, ga)
        for a in range(nu):
            dy[2 * nb + 1 + a] = at.guide_vel[a]
            dy[o_gv + a] = ga[a]
    w_in = 0.0
    s_loss = 0.0
    o_s = o_e - DOPRI5_SPLIT_STATES
    dashpot_rates_by_contact(dy, o_s, work.power)
    for k in range(nbb):
        d, w, s = _tangential_rates(at.tan_pairs, k, incremental)
        dy[o_t + k] = d
        w_in += w
        s_loss += s
        add_spring_rates(dy, o_s, pair_type(k, nbb), w, s)
    for k in range(nbg):
        d, w, s = _tangential_rates(at.tan_guides, k, incremental)
        dy[o_t + nbb + k] = d
        w_in += w
        s_loss += s
        add_spring_rates(dy, o_s, OVERLAP_BEAD_GUIDE, w, s)
    dy[o_e + WORK_NORMAL] = work.power[POWER_NORMAL]
    dy[o_e + WORK_TANGENTIAL] = work.power[POWER_TANGENTIAL]
    dy[o_e + WORK_STRUCTURAL] = work.power[POWER_STRUCTURAL]
    dy[o_e + WORK_SPRINGS] = w_in
    dy[o_e + LOSS_SPRING_STIFFNESS] = s_loss
    if nv > 0:
        dy[o_e + WORK_VISCOELASTIC] = prony_rates(
            at.guide_vel, model.guides.elem_nodes, model.guides.elem, model.guides.arms,
            at.visco, dy, o_p, work.local_dof)


@njit(cache=True, inline="always")
def _stored_spring_energy(tan):
    total = 0.0
    for k in range(tan.shape[0]):
        if tan[k, TANGENTIAL_STIFFNESS] > 0.0:
            total += (0.5 * tan[k, TANGENTIAL_SPRING] * tan[k, TANGENTIAL_SPRING]
                      / tan[k, TANGENTIAL_STIFFNESS])
    return total


@njit(cache=True)
def _dense_peak(pieces, piece_start, piece_step, y, pos_ref, st_ref, u_ref, model, at, work,
                ga, dy, laws, guide_laws, piece_laws, piece_guide_laws, mechanisms):
    """(largest sensor force, its time) on the continuous extension over the steps
    ``pieces`` describe (core.dopri5, "the peak of a continuous extension"); ``y`` and the
    arrays of ``at`` and ``work`` are its scratch, and so are the law states of ``laws`` and
    ``guide_laws``, set before each evaluation from the committed ones at the start of its
    step (``piece_laws[k]``, ``piece_guide_laws[k]``; None for Hertz)."""
    fn_out = work.normal_force
    search = np.zeros(SEARCH_ENTRIES)
    t = golden_start(piece_start, piece_step, search)
    for _ in range(PEAK_SEARCH_EVALUATIONS):
        k, theta = dense_piece(t, piece_start, piece_step)
        dense_state(pieces[k], theta, y)
        if laws is not None:
            laws.state[:, :] = piece_laws[k]
        if guide_laws is not None:
            guide_laws.state[:, :] = piece_guide_laws[k]
        _dem2d_rhs(y, pos_ref, st_ref, u_ref, model, at, work, ga, dy, laws, guide_laws,
                   mechanisms)
        t = golden_next(search, fn_out[fn_out.shape[0] - 1])
    return golden_best(search)


@njit(cache=True)
def integrate_dem2d_dopri5(model, state, run, out, laws=None, guide_laws=None,
                           states=None, mechanisms=True):
    """Adaptive DOPRI5 (``run``: a Dem2dDopri5Run) on the dem2d / dem-fe equations of
    ``model``, from ``state``, landing on every sample time. ``laws`` and ``guide_laws``:
    the pair and bead-guide contacts' normal laws as ``integrate_dem2d`` takes them (None:
    Hertz, the kernel before the laws); their state rows are committed at accepted steps
    (see the module docstring) and hold the final state; their work of yielding enters the
    energy account and ``out.dissipated_plastic``.

    Fast samples (``out.fast``, as ``integrate_dem2d``) at k x ``run.sample_interval`` while
    rows remain, slow samples (``out.slow``) every ``run.slow_ratio`` fast intervals; the run
    ends at the last sample time. ``states`` as in ``integrate_dem2d``, at the landed fast
    sample times (None: off, pruned). ``mechanisms`` as ``integrate_dem2d`` takes it (passed
    to the forces and the energy; this driver's own arms and plate code is compiled either
    way). Tangential histories are ODE states (see the layout above
    and docs/model.md, "DOPRI5 for the 2-D levels"): at each accepted step the Coulomb cap
    is applied to the stored state (a projection) and the histories of contacts that opened
    are reset. The step control is core.dopri5's (shared with chain1d's driver); the error
    norm is the max (``error_norm_max``, not chain1d's RMS) of
    |err_i| / (atol + rtol max(|y_i|, |y_new_i|)) over all states but the tangential ones:
    an RMS over the ~650 states of a dem-fe chain dilutes one contact's error by ~sqrt(n);
    the tangential states act only through the capped spring, whose effect on the
    velocities and spins is in the norm already (including them costs 1.3-1.5x the steps:
    docs/model.md).
    The extrema over every step (``out.extrema``, ``out.max_overlap``, written by a run that
    returns STATUS_OK) are taken at every accepted step's end, which every sample is too
    (the sensor force's over the span of the fast samples); the peak sensor force is then
    refined inside the steps around the largest of them, on the continuous extension
    (``_dense_peak``).
    Returns (status, accepted steps, fast rows, slow rows, time reached); ``state`` holds
    the final state.
    """
    sample_interval = run.sample_interval
    slow_ratio = run.slow_ratio
    rtol = run.rtol
    atol = run.atol
    allowed = run.energy_tolerance * run.energy_scale
    flags = model.flags
    pos, vel, omg, st = state.pos, state.vel, state.spin, state.striker
    u, gv = state.guide_dof, state.guide_vel
    tan_bb, tan_bg = state.tan_pairs, state.tan_guides
    out_fast, out_slow, monitor = out.fast, out.slow, out.monitor
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    nd = u.shape[0]
    nu = nd if beam else 0
    nbb = tan_bb.shape[0]
    nbg = tan_bg.shape[0]
    nv = _visco_count(model, state)
    nt = nbb + nbg
    o_v, o_w, o_sv, o_gv, o_t, o_e = _layout(nb, nu, nt + nv)
    sensor = model.bodies.sensor_cap_mass > 0.0
    o_c = _cap_offset(o_e, nv)
    n = o_c + (CAP_ENTRIES if sensor else 0)
    col = TANGENTIAL_SPRING if incremental else TANGENTIAL_XI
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
    if nv > 0:
        visco_flat = state.visco.reshape(nv)
        for j in range(nv):
            y[o_t + nt + j] = visco_flat[j]
    if sensor:
        for j in range(CAP_ENTRIES):
            y[o_c + j] = state.sensor_cap[j]
    kst = np.zeros((7, n))
    y_stage = np.zeros(n)
    # the state of each evaluation (work copies; the search state is the run's own; the
    # sensor face's: the cap's, fixed at 0, or -inf for a free end)
    at = Dem2dState(np.zeros((nb, 2)), np.zeros((nb, 2)), np.zeros(nb), np.zeros(2), u.copy(),
                    gv.copy(), np.zeros_like(tan_bb), np.zeros_like(tan_bg),
                    state.guide_element, state.guide_search, state.sensor_cap.copy(),
                    state.visco.copy())
    tb5 = at.tan_pairs
    tg5 = at.tan_guides
    uw = at.guide_dof
    work = dem2d_work(nb, nd, model.guides)
    fn_out = work.normal_force
    ga = np.zeros(nd)
    en = np.zeros(ENERGY_ENTRIES)
    u_start = deflection_start(monitor, u)
    diss = np.zeros(DISSIPATED_ENTRIES)
    n_fast = out_fast.shape[0]
    n_slow = out_slow.shape[0]
    m_end = max(n_fast - 1, (n_slow - 1) * slow_ratio)
    # the stages' law states (``laws`` holds the committed ones) and the committed ones at
    # the start of the peak pieces
    scratch = _law_copy(laws)
    guide_scratch = _law_copy(guide_laws)
    piece_laws = _piece_states(laws)
    piece_guide_laws = _piece_states(guide_laws)

    _dem2d_rhs(y, pos_ref, st_ref, u_ref, model, at, work, ga, kst[0], scratch, guide_scratch,
               mechanisms)
    _law_set(laws, scratch)
    _law_set(guide_laws, guide_scratch)
    # the samples' states are interpolated: every pair is searched. A runtime False (a
    # literal would compile dem2d_energy apart from the settle's and Verlet's call)
    search_all = run.sample_interval < 0.0
    dem2d_energy(model, at, work, en, laws, guide_laws, search_all, mechanisms)
    e0 = first_samples(fn_out, en, out)
    plastic = _plastic(laws, guide_laws)
    out.dissipated_plastic[0] = plastic
    e0 += plastic
    if states is not None:
        record_state(states, 0, at.pos, at.vel, at.spin, uw, work)
    k_s = model.bodies.sensor_stiffness
    if sensor:
        out_fast[0, FAST_SIGNAL] = cap_signal(at.sensor_cap, k_s)
    peak_force = fn_out[nb]
    peak_time = 0.0
    max_deflection = 0.0
    overlap_max = work.max_overlap.copy()
    deflects = int(monitor[MONITOR_DOF]) >= 0
    # the steps around the largest force so far: the one that ends at it (piece 0) and the
    # next (piece 1, kept once accepted: ``next_piece``)
    pieces, piece_start, piece_step = peak_pieces(n)
    next_piece = True
    kf = 1
    ks = 1
    t = 0.0
    h = run.first_step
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
                _dem2d_rhs(y_stage, pos_ref, st_ref, u_ref, model, at, work, ga, kst[s],
                           scratch, guide_scratch, mechanisms)
            # max norm, tangential states left out (see the docstring)
            err = error_norm_max(y, y_stage, kst, hs, rtol, atol, o_t, o_e)
            if not math.isfinite(err):
                return STATUS_NONFINITE, steps, kf, ks, t
            accepted, h = next_step_size(err, hs, h, last)
            if accepted:
                # the last stage's forces are those at the accepted state (FSAL)
                if next_piece and fast:
                    dense_coefficients(y, y_stage, kst, hs, pieces[1])
                    piece_start[1], piece_step[1] = t, hs
                    _keep_piece_state(piece_laws, 1, laws)
                    _keep_piece_state(piece_guide_laws, 1, guide_laws)
                    next_piece = False
                if fn_out[nb] > peak_force and fast:
                    dense_coefficients(y, y_stage, kst, hs, pieces[0])
                    piece_start[0], piece_step[0] = t, hs
                    _keep_piece_state(piece_laws, 0, laws)
                    _keep_piece_state(piece_guide_laws, 0, guide_laws)
                    piece_step[1] = 0.0
                    next_piece = True
                    peak_force = fn_out[nb]
                    peak_time = t + hs
                t = t_target if last else t + hs
                accept_step(y, y_stage, kst)
                _law_set(laws, scratch)  # the stages' law states, the last at the new y
                _law_set(guide_laws, guide_scratch)
                # Coulomb cap as a projection: store the law's capped state (the last stage
                # was evaluated at the accepted state); opened contacts forget. The rates
                # see the state only through its capped value, so kst[0] stays valid.
                for k in range(nbb):
                    y[o_t + k] = tb5[k, col] if tb5[k, TANGENTIAL_STIFFNESS] > 0.0 else 0.0
                for k in range(nbg):
                    y[o_t + nbb + k] = tg5[k, col] if tg5[k, TANGENTIAL_STIFFNESS] > 0.0 else 0.0
                steps += 1
                fold_max(overlap_max, work.max_overlap)
                if deflects:
                    max_deflection = max(max_deflection,
                                         abs(guide_deflection(monitor, uw, u_start)))
            else:  # the stages start again from the committed law states
                _law_set(scratch, laws)
                _law_set(guide_scratch, guide_laws)
            if step_collapsed(h):
                return STATUS_NONFINITE, steps, kf, ks, t
        # the work arrays hold the last evaluation, which is at the accepted state
        if fast:
            record_fast(out, kf, fn_out)
            if sensor:
                out_fast[kf, FAST_SIGNAL] = cap_signal(at.sensor_cap, k_s)
            if states is not None:  # on the landed sample time, as the forces
                if kf % states.every == 0:
                    record_state(states, kf // states.every, at.pos, at.vel, at.spin, uw, work)
            kf += 1
        if slow:
            dem2d_energy(model, at, work, en, laws, guide_laws, search_all, mechanisms)
            # the springs' work in minus their stored energy and their stiffness loss is
            # what sliding dissipated
            stored = _stored_spring_energy(tb5) + _stored_spring_energy(tg5)
            diss[DISSIPATED_NORMAL] = y[o_e + WORK_NORMAL]
            diss[DISSIPATED_TANGENTIAL] = y[o_e + WORK_TANGENTIAL] + y[o_e + LOSS_SPRING_STIFFNESS]
            diss[DISSIPATED_SLIDING] = (y[o_e + WORK_SPRINGS] - stored
                                        - y[o_e + LOSS_SPRING_STIFFNESS])
            diss[DISSIPATED_STRUCTURAL] = y[o_e + WORK_STRUCTURAL]
            if nv > 0:
                diss[DISSIPATED_VISCOELASTIC] = y[o_e + WORK_VISCOELASTIC]
            total = energy_balance(en, diss)
            if laws is not None or guide_laws is not None:
                plastic = _plastic(laws, guide_laws)
                total += plastic
                out.dissipated_plastic[ks] = plastic
            record_slow(out_slow, ks, guide_deflection(monitor, uw, u_start), en, diss)
            record_by_contact_states(out.dissipated_by_contact, y, o_e - DOPRI5_SPLIT_STATES,
                                     tb5, tg5)
            ks += 1
            status = energy_guard(total, e0, allowed)
            if status != STATUS_OK:
                return status, steps, kf, ks, t
    for i in range(nb):
        for c in range(2):
            pos[i, c] = at.pos[i, c]
            vel[i, c] = at.vel[i, c]
        omg[i] = at.spin[i]
    st[0] = at.striker[0]
    st[1] = at.striker[1]
    for a in range(nu):
        u[a] = uw[a]
        gv[a] = at.guide_vel[a]
    for k in range(nbb):
        for j in range(TANGENTIAL_STIFFNESS + 1):  # the law's state, not the rates
            tan_bb[k, j] = tb5[k, j]
    for k in range(nbg):
        for j in range(TANGENTIAL_STIFFNESS + 1):
            tan_bg[k, j] = tg5[k, j]
    state.visco[:] = at.visco
    state.sensor_cap[:] = at.sensor_cap
    # after the final state is out of ``at``; on copies of the run's search state
    if piece_step[0] > 0.0 or piece_step[1] > 0.0:
        refine_at = Dem2dState(at.pos, at.vel, at.spin, at.striker, at.guide_dof, at.guide_vel,
                               at.tan_pairs, at.tan_guides, state.guide_element.copy(),
                               state.guide_search.copy(), at.sensor_cap, at.visco)
        # the stages' law states are free now: the search's scratch
        refined_force, refined_time = _dense_peak(pieces, piece_start, piece_step, y_stage,
                                                  pos_ref, st_ref, u_ref, model, refine_at,
                                                  work, ga, kst[1], scratch, guide_scratch,
                                                  piece_laws, piece_guide_laws, mechanisms)
        if refined_force > peak_force:
            peak_force, peak_time = refined_force, refined_time
    record_extrema(out, peak_force, peak_time, max_deflection, overlap_max)
    return STATUS_OK, steps, kf, ks, t
