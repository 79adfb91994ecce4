"""dem2d / dem-fe forces and stepper: beads with spin between a flat striker, a flat sensor and
FE guides.

Unit-free numba kernels (docs/model.md sections 2-5) on the structures of ``core.structs``
(``Dem2dModel``: bodies, contact laws, guides, flags; ``Dem2dState``: what moves). Bodies
and conventions:

* beads 0..nb-1, top to bottom: centre ``pos[i]`` (x, y), velocity ``vel[i]``, spin
  ``spin[i]`` (counter-clockwise positive);
* the striker: flat face at height ``striker[0]`` moving vertically at ``striker[1]`` (it is
  guided: the horizontal reaction of its contact goes into its guide and does no work);
* the sensor: flat face fixed at y = 0;
* guides: a ``beam.Frame`` (nodal-frame DOF ``guide_dof`` u, velocities ``guide_vel``), one
  or more lines of elements; with FLAG_BEAM off (rigid guides) u stays zero and only the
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
says their gap cannot have closed (``guide_search``); the tangential laws and their energy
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
    element_lanes,
    element_local_dofs,
    guide_acceleration,
    internal_force_lanes,
    lumped_acceleration,
    quadratic_energy,
    subtract_matrix_product,
)
from granchain.core.by_contact import (
    SPLIT_BEAD_BEAD,
    SPLIT_BEAD_GUIDE,
    SPLIT_BEAD_SENSOR,
    SPLIT_STRIKER_BEAD,
    accumulate_by_contact,
    record_by_contact,
)
from granchain.core.by_contact import book_by_contact as _book_by_contact
from granchain.core.contact import hertz_energy, hertz_normal, mindlin_coulomb
from granchain.core.extrema import parabolic_peak
from granchain.core.guide_contact import (
    closest_point,
    curve_position,
    curve_velocity,
    spread_point_load,
)
from granchain.core.normal_law import LAW_STATE, law_normal, normal_force, plastic_total
from granchain.core.prony import prony_energy, prony_forces
from granchain.core.sensor import cap_energies, cap_signal
from granchain.core.status import STATUS_OK, energy_guard
from granchain.core.structs import (
    BEAD_DRAG,
    BEAD_INERTIA,
    BEAD_INVERSE_INERTIA,
    BEAD_INVERSE_MASS,
    BEAD_MASS,
    BEAD_RADIUS,
    CAP_DISPLACEMENT,
    CAP_ENTRIES,
    CAP_VELOCITY,
    DISSIPATED_ENTRIES,
    DISSIPATED_NORMAL,
    DISSIPATED_SLIDING,
    DISSIPATED_STRUCTURAL,
    DISSIPATED_TANGENTIAL,
    DISSIPATED_TOP_SLIDER,
    DISSIPATED_VISCOELASTIC,
    ENERGY_CONTACT,
    ENERGY_ENTRIES,
    ENERGY_GRAVITY,
    ENERGY_KINETIC,
    ENERGY_STRAIN,
    EXTREMA_MAX_DEFLECTION,
    EXTREMA_PEAK_FORCE,
    EXTREMA_PEAK_TIME,
    FAST_SIGNAL,
    FLAG_BEAM,
    FLAG_FRICTION,
    FLAG_INCREMENTAL,
    FLAG_LUMPED,
    FLAG_RAYLEIGH,
    FLAG_VISCOELASTIC,
    GUIDE_FRICTION,
    GUIDE_HERTZ,
    GUIDE_LONGEST_ELEMENT,
    GUIDE_MINDLIN,
    GUIDE_RADIUS,
    GUIDE_TANGENTIAL_DAMPING,
    GUIDE_TSUJI,
    GUIDE_TUBE_COS,
    LOSS_SLIDING,
    LOSS_STIFFNESS,
    LOSS_TOP_SLIDER,
    MONITOR_COS,
    MONITOR_DOF,
    MONITOR_SIN,
    OVERLAP_BEAD_BEAD,
    OVERLAP_BEAD_GUIDE,
    OVERLAP_BEAD_SENSOR,
    OVERLAP_ENTRIES,
    OVERLAP_STRIKER_BEAD,
    PAIR_FRICTION,
    PAIR_HERTZ,
    PAIR_MINDLIN,
    PAIR_TANGENTIAL_DAMPING,
    PAIR_TSUJI,
    POWER_ALL_ENTRIES,
    POWER_NORMAL,
    POWER_STRUCTURAL,
    POWER_TANGENTIAL,
    RAYLEIGH_MASS,
    RAYLEIGH_STIFFNESS,
    SEARCH_REVISIT,
    SEARCH_TRAVEL,
    SEARCH_XI,
    SLOW_DEFLECTION,
    SLOW_DISSIPATED,
    SLOW_ENERGY,
    TANGENTIAL_COLUMNS,
    TANGENTIAL_RATE,
    TANGENTIAL_SPRING,
    TANGENTIAL_STIFFNESS,
    TANGENTIAL_STIFFNESS_RATE,
    TANGENTIAL_XI,
    Dem2dState,
    Dem2dVelocities,
    Dem2dWork,
)
from granchain.core.top_plate import (
    plate_accelerate,
    plate_energy,
    plate_forces,
    plate_gather,
    plate_own_kinetic,
    plate_own_mass_damping,
    slider_energy,
    slider_forces,
)

__all__ = ["dem2d_forces", "dem2d_energy", "dem2d_work", "integrate_dem2d",
           "clear_history", "energy_balance", "record_fast",
           "record_slow", "first_samples", "deflection_start", "guide_deflection",
           "fold_max", "record_extrema"]


@njit(cache=True)  # scalars: LLVM inlines it (core.contact says why not inline="always")
def _closing_rate(rvx, rvy, nx, ny):
    """The overlap's rate d' of a contact with unit normal (nx, ny) from j to i and relative
    velocity (rvx, rvy) = v_i - v_j."""
    return -(rvx * nx + rvy * ny)


@njit(cache=True, inline="always")
def _pair_contact(i, delta, ddot, fn, fel, nx, ny, rvx, rvy, spin, hvx, hvy, half_spin, dt,
                  radius, k_t, gamma_t, mu, friction, incremental, tan, k, fb, tb, pw, split):
    """One closed contact (overlap ``delta`` > 0, closing at ``ddot``) of bead i with another
    body j, whose normal force (``fn`` applied, ``fel`` elastic: Hertz + Tsuji, or its law)
    the caller has found: the tangential (Mindlin-Coulomb) force and the powers. Returns
    (f_n, f_x, f_y, f_t):
    the force (f_x, f_y) on i (already added to fb[i], with the torque -R f_t to tb[i]);
    the caller applies the reaction on j. ``split``: where the contact's type books its
    own share of the powers in ``pw`` (POWER_SPLIT + type x SPLIT_PER_TYPE).

    Unit normal (nx, ny) from j to i; (rvx, rvy) = v_i - v_j and ``spin`` = R_i w_i + R_j w_j
    at the velocities the forces see, (hvx, hvy) and ``half_spin`` the same at the velocities
    that advance the tangential spring over dt (only their tangential part enters). Books
    the powers in ``pw`` (POWER_*, LOSS_*) and advances the tangential history ``tan[k]``
    (TANGENTIAL_*: the rates for the DOPRI5 driver's ODE form too); a frictionless contact
    keeps its history.

    Speed: numba increfs every array argument of an inlined function and prunes the pair
    only when nothing else is released in between, so the arrays here are written after
    the law, unconditionally (an array used inside a branch kept its pair: ~30 % of a dem2d
    step), and callers read what they need before the call (an array whose last use fell
    inside it would be released there).
    """
    fx = fn * nx
    fy = fn * ny
    xi = tan[k, TANGENTIAL_XI]
    spring = tan[k, TANGENTIAL_SPRING]
    k_spring = tan[k, TANGENTIAL_STIFFNESS]
    xidot = tan[k, TANGENTIAL_RATE]
    stiffness_rate = tan[k, TANGENTIAL_STIFFNESS_RATE]
    ft = 0.0
    damp_power = 0.0
    sliding_loss = 0.0
    stiffness_loss = 0.0
    if friction and mu > 0.0:
        xidot = -rvx * ny + rvy * nx - spin
        step = (-hvx * ny + hvy * nx - half_spin) * dt
        ft, xi, spring, k_spring, sliding_loss, stiffness_loss, damp = mindlin_coulomb(
            xi, xidot, step, delta, k_t, gamma_t, mu, fn, incremental, spring, k_spring)
        if dt == 0.0:  # K'/K = delta' / (2 delta): the DOPRI5 driver's ODE form reads it
            stiffness_rate = 0.5 * ddot / delta
        damp_power = damp * xidot
        fx -= ft * ny
        fy += ft * nx
    tan[k, TANGENTIAL_XI] = xi
    tan[k, TANGENTIAL_SPRING] = spring
    tan[k, TANGENTIAL_STIFFNESS] = k_spring
    tan[k, TANGENTIAL_RATE] = xidot
    tan[k, TANGENTIAL_STIFFNESS_RATE] = stiffness_rate
    normal_power = (fn - fel) * ddot
    pw[POWER_NORMAL] += normal_power
    pw[POWER_TANGENTIAL] -= damp_power
    pw[LOSS_SLIDING] += sliding_loss
    pw[LOSS_STIFFNESS] += stiffness_loss
    _book_by_contact(pw, split, normal_power, damp_power, sliding_loss, stiffness_loss)
    fb[i, 0] += fx
    fb[i, 1] += fy
    tb[i] -= radius * ft
    return fn, fx, fy, ft


@njit(cache=True, inline="always")
def found_open(search, k, travel):
    """Bead-guide pair k was last found open by more than the travel since: it cannot have
    closed (dem2d_forces skips it; it holds no energy)."""
    return travel < search[k, SEARCH_REVISIT]


@njit(cache=True, inline="always")
def clear_history(tan, k):
    """Forget tangential history k (the contact opened)."""
    for j in range(tan.shape[1]):
        tan[k, j] = 0.0


@njit(cache=True, inline="always")
def _spring_energy(tan, k, incremental):
    if tan[k, TANGENTIAL_STIFFNESS] <= 0.0:
        return 0.0
    if incremental:
        return 0.5 * tan[k, TANGENTIAL_SPRING] ** 2 / tan[k, TANGENTIAL_STIFFNESS]
    return 0.5 * tan[k, TANGENTIAL_STIFFNESS] * tan[k, TANGENTIAL_XI] ** 2


@njit(cache=True, inline="always")
def has_mechanisms(model):
    """Whether ``model`` has a part the plain chain's kernels (``mechanisms`` None) leave
    out: integrated guides with Rayleigh damping, Maxwell arms, a top plate or slider, or a
    consistent mass."""
    flags = model.flags
    return flags[FLAG_BEAM] != 0 and (
        flags[FLAG_RAYLEIGH] != 0 or flags[FLAG_VISCOELASTIC] != 0 or flags[FLAG_LUMPED] == 0
        or model.guides.top_plate.shape[0] > 0 or model.guides.top_slider.shape[0] > 0)


@njit(cache=True, inline="always")
def refuse_plain(model):
    """Raise if the plain chain's kernels are given a ``model`` that has mechanisms."""
    if has_mechanisms(model):
        raise ValueError("the guides' mechanisms (Rayleigh damping, Maxwell arms, a top "
                         "plate or slider, a consistent mass) need mechanisms=True")


def mechanisms_of(model) -> bool | None:
    """The kernels' ``mechanisms`` argument for ``model`` (a Dem2dModel): True if it has
    mechanisms (``has_mechanisms``), None for the plain chain."""
    return True if has_mechanisms.py_func(model) else None


@njit(cache=True)
def dem2d_work(bead_count, n_dof, guides):
    """Zeroed arrays for ``dem2d_forces`` to write, and the structure-of-arrays copy of the
    ``guides``' (Dem2dGuides) element table its K u reads."""
    return Dem2dWork(np.zeros((bead_count, 2)), np.zeros(bead_count), np.zeros(n_dof),
                     np.zeros(bead_count + 1), np.zeros(OVERLAP_ENTRIES),
                     np.zeros(POWER_ALL_ENTRIES), np.zeros(6), np.zeros(6),
                     np.zeros(bead_count + 1), element_lanes(guides.elem, guides.elem_nodes))


# No reference counting (``_nrt=False``: the inlined contacts' array arguments were
# increfed and decrefed at every pair; it allocates nothing, so an allocation added here is
# a compile error, not a leak) and no zero test at each division (``error_model="numpy"``:
# a division by zero gives inf or NaN, which the energy guard stops on); the floats are
# unchanged (docs/performance.md, "Issue 25 item 1, again").
@njit(cache=True, error_model="numpy", _nrt=False)
def dem2d_forces(model, at, springs, dt, work, laws=None, guide_laws=None, mechanisms=True):
    """All forces of ``model`` (a Dem2dModel) at the state ``at`` (a Dem2dState); its
    tangential histories advance by dt (0: no advance).

    ``at`` holds the positions and the velocities the forces see (a Verlet step: the
    predicted end-of-step ones); ``springs`` (Dem2dVelocities) the velocities that advance
    the tangential springs over dt (a Verlet step: the half-step ones, the midpoint rule).
    With dt = 0 pass ``at``'s own. The bead-guide search state in ``at``: dt = 0 evaluates
    every pair (initial state, static solves). ``laws`` (structs.Chain1dLaws, contacts
    0..nb) for pair contacts whose normal laws are not all Hertz, their states advanced;
    None (all Hertz) compiles the Hertz calls alone (numba prunes the ``laws is None``
    branches), the kernel before the law interface. ``guide_laws`` the same for the
    bead-guide contacts, one row per pair k = bead x guide lines + line (None: Hertz).
    ``mechanisms``: None for a plain chain (no Rayleigh damping, Maxwell arms, top plate or
    slider, or consistent guide mass: ``refuse_plain``), whose kernels numba compiles
    without those parts' code (it prunes the ``mechanisms is None`` branches); True else.

    Writes ``work`` (Dem2dWork): bead forces (gravity included), torques, guide nodal forces
    (contact reactions minus K u and Rayleigh damping when the guides are integrated),
    normal contact forces, the largest overlap of each contact type (OVERLAP_*; bead-bead
    NaN for a single bead), the damping powers and the step's sliding and stiffness losses;
    returns the vertical force on the striker (gravity included).
    """
    beads = model.bodies.beads
    striker_mass = model.bodies.striker_mass
    gravity = model.bodies.gravity
    lateral = model.bodies.gravity_lateral
    cc = model.contacts.pairs
    gp = model.contacts.guide
    elem_nodes = model.guides.elem_nodes
    elem = model.guides.elem
    guide_elems = model.guides.guide_elems
    damping = model.guides.damping
    flags = model.flags
    pos = at.pos
    vel = at.vel
    omg = at.spin
    st = at.striker
    u = at.guide_dof
    gv = at.guide_vel
    tan_bb = at.tan_pairs
    tan_bg = at.tan_guides
    bg_elem = at.guide_element
    bg_state = at.guide_search
    # the sensor face's height and velocity: the cap's (core.sensor), zeros for a fixed face;
    # read here, unconditionally (see _pair_contact on arrays in branches)
    cap_height = at.sensor_cap[CAP_DISPLACEMENT]
    cap_velocity = at.sensor_cap[CAP_VELOCITY]
    vel_h = springs.vel
    omg_h = springs.spin
    gv_h = springs.guide_vel
    fb = work.bead_force
    tb = work.bead_torque
    fg = work.guide_force
    fn_out = work.normal_force
    ft_out = work.tangential_force
    overlap_max = work.max_overlap
    pw = work.power
    q = work.local_dof
    qv = work.local_rate
    # numba does not check bounds: a narrower history would be written past its end
    if tan_bb.shape[1] < TANGENTIAL_COLUMNS or tan_bg.shape[1] < TANGENTIAL_COLUMNS:
        raise ValueError("tangential histories need TANGENTIAL_COLUMNS columns")
    nb = pos.shape[0]
    beam = flags[FLAG_BEAM] != 0
    incremental = flags[FLAG_INCREMENTAL] != 0
    friction = flags[FLAG_FRICTION] != 0
    if mechanisms is None:
        refuse_plain(model)
    for k in range(POWER_ALL_ENTRIES):
        pw[k] = 0.0
    for i in range(nb):
        fb[i, 0] = 0.0
        fb[i, 1] = -beads[i, BEAD_MASS] * gravity
        tb[i] = 0.0
    if lateral != 0.0:  # an inclined chain (the vertical one's loop as it was)
        for i in range(nb):
            fb[i, 0] -= beads[i, BEAD_MASS] * lateral
    fb[0, 1] -= model.bodies.precompression  # the held force (0: the same bits)
    drag = damping[BEAD_DRAG]
    if drag > 0.0:  # viscous drag on the beads (used only to settle, as a relaxation)
        for i in range(nb):
            fb[i, 0] -= drag * beads[i, BEAD_MASS] * vel[i, 0]
            fb[i, 1] -= drag * beads[i, BEAD_MASS] * vel[i, 1]
            pw[POWER_STRUCTURAL] += drag * beads[i, BEAD_MASS] * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
    for k in range(fg.shape[0]):
        fg[k] = 0.0
    f_striker = -striker_mass * gravity
    # the largest overlap of each contact type (scalars: see _pair_contact on arrays)
    striker_overlap = 0.0
    bead_bead_overlap = math.nan if nb < 2 else 0.0
    sensor_overlap = 0.0
    guide_overlap = 0.0
    # striker / bead 0: n = (0, -1), t = (1, 0); the striker neither moves sideways nor spins
    r0 = beads[0, BEAD_RADIUS]
    delta = r0 - (st[0] - pos[0, 1])
    closing = vel[0, 1] - st[1]  # st's last use, before the helper (see _pair_contact)
    fn_out[0] = 0.0
    ft_out[0] = 0.0
    if delta > 0.0:
        ddot = _closing_rate(vel[0, 0], closing, 0.0, -1.0)
        if laws is None:
            fn, fel = hertz_normal(delta, ddot, cc[0, PAIR_HERTZ], cc[0, PAIR_TSUJI])
        else:
            fn, fel = law_normal(laws, 0, delta, ddot)
        fn, _fx, fy, ft = _pair_contact(
            0, delta, ddot, fn, fel, 0.0, -1.0, vel[0, 0], closing, r0 * omg[0], vel_h[0, 0],
            0.0, r0 * omg_h[0], dt, r0, cc[0, PAIR_MINDLIN], cc[0, PAIR_TANGENTIAL_DAMPING],
            cc[0, PAIR_FRICTION], friction, incremental, tan_bb, 0, fb, tb, pw,
            SPLIT_STRIKER_BEAD)
        fn_out[0] = fn
        ft_out[0] = ft
        f_striker -= fy
        striker_overlap = delta
    else:
        clear_history(tan_bb, 0)
    # bead / bead
    for c in range(1, nb):
        i = c - 1
        j = c
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        d = math.sqrt(dx * dx + dy * dy)
        ri = beads[i, BEAD_RADIUS]
        rj = beads[j, BEAD_RADIUS]
        delta = (ri + rj) - d  # ri + ri is 2 ri exactly
        fn_out[c] = 0.0
        ft_out[c] = 0.0
        if delta > 0.0:
            # R_i w_i + R_j w_j; factored for equal radii, as the uniform chain always was
            if ri == rj:
                spin = ri * (omg[i] + omg[j])
                half_spin = ri * (omg_h[i] + omg_h[j])
            else:
                spin = ri * omg[i] + rj * omg[j]
                half_spin = ri * omg_h[i] + rj * omg_h[j]
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - vel[j, 0]
            rvy = vel[i, 1] - vel[j, 1]
            ddot = _closing_rate(rvx, rvy, nx, ny)
            if laws is None:
                fn, fel = hertz_normal(delta, ddot, cc[c, PAIR_HERTZ], cc[c, PAIR_TSUJI])
            else:
                fn, fel = law_normal(laws, c, delta, ddot)
            fn, fx, fy, ft = _pair_contact(
                i, delta, ddot, fn, fel, nx, ny, rvx, rvy,
                spin, vel_h[i, 0] - vel_h[j, 0], vel_h[i, 1] - vel_h[j, 1],
                half_spin, dt, ri, cc[c, PAIR_MINDLIN], cc[c, PAIR_TANGENTIAL_DAMPING],
                cc[c, PAIR_FRICTION], friction, incremental, tan_bb, c, fb, tb, pw,
                SPLIT_BEAD_BEAD)
            fn_out[c] = fn
            ft_out[c] = ft
            bead_bead_overlap = max(bead_bead_overlap, delta)
            fb[j, 0] -= fx
            fb[j, 1] -= fy
            tb[j] -= rj * ft
        else:
            clear_history(tan_bb, c)
    # last bead / sensor: n = (0, 1), t = (-1, 0); the face at the cap's height (0: fixed)
    i = nb - 1
    rn = beads[i, BEAD_RADIUS]
    delta = rn - (pos[i, 1] - cap_height)
    fn_out[nb] = 0.0
    ft_out[nb] = 0.0
    # cc's last use, before the helper (see _pair_contact)
    a_coef, gamma_n, k_t, gamma_t, mu = (
        cc[nb, PAIR_HERTZ], cc[nb, PAIR_TSUJI], cc[nb, PAIR_MINDLIN],
        cc[nb, PAIR_TANGENTIAL_DAMPING], cc[nb, PAIR_FRICTION])
    if delta > 0.0:
        rvy = vel[i, 1] - cap_velocity
        ddot = _closing_rate(vel[i, 0], rvy, 0.0, 1.0)
        if laws is None:
            fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
        else:
            fn, fel = law_normal(laws, nb, delta, ddot)
        fn, _fx, _fy, ft = _pair_contact(
            i, delta, ddot, fn, fel, 0.0, 1.0, vel[i, 0], rvy, rn * omg[i],
            vel_h[i, 0], vel_h[i, 1], rn * omg_h[i], dt, rn, k_t, gamma_t, mu,
            friction, incremental, tan_bb, nb, fb, tb, pw, SPLIT_BEAD_SENSOR)
        fn_out[nb] = fn
        ft_out[nb] = ft
        sensor_overlap = delta
    else:
        clear_history(tan_bb, nb)
    # beads / guides
    ng = guide_elems.shape[0]
    rg = gp[0, GUIDE_RADIUS]
    tube_cos = gp[0, GUIDE_TUBE_COS]  # tubes out of the plane: in-plane reach and lever arms
    guide_lever = rg * tube_cos
    guide_friction = friction and gp[0, GUIDE_FRICTION] > 0.0  # the role's mu: every bead's
    # Skip open pairs that cannot have closed yet: ``travel`` accumulates twice a bound on
    # how fast any bead and any point of a guide move (Hermite: |v| <= max nodal |v| +
    # 0.3 L max |theta'|), and a pair found open by a gap h is looked at again once the
    # travel has grown by h. Only while integrating (dt > 0): a static solve jumps.
    skip = dt > 0.0
    nk = nb * ng
    travel = bg_state[nk, SEARCH_TRAVEL]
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
            vmax += vg + 0.3 * gp[0, GUIDE_LONGEST_ELEMENT] * wg
        travel += 2.0 * vmax * dt
        bg_state[nk, SEARCH_TRAVEL] = travel
    for i in range(nb):
        for g in range(ng):
            k = i * ng + g
            if skip and found_open(bg_state, k, travel):
                continue
            # bead i's in-plane reach and lever arm (read past the skip: most pairs are)
            reach = (beads[i, BEAD_RADIUS] + rg) * tube_cos
            bead_lever = beads[i, BEAD_RADIUS] * tube_cos
            e, xi = closest_point(bg_elem[i, g], bg_state[k, SEARCH_XI], guide_elems[g, 0],
                                  guide_elems[g, 1], pos[i, 0], pos[i, 1], u, beam,
                                  elem_nodes, elem, q)
            bg_elem[i, g] = e
            bg_state[k, SEARCH_XI] = xi
            cx, cy = curve_position(e, xi, elem, q)
            dx = pos[i, 0] - cx
            dy = pos[i, 1] - cy
            d = math.sqrt(dx * dx + dy * dy)
            delta = reach - d
            if delta <= 0.0:
                clear_history(tan_bg, k)
                bg_state[k, SEARCH_REVISIT] = travel - delta
                continue
            bg_state[k, SEARCH_REVISIT] = -1.0  # in contact: look every step
            guide_overlap = max(guide_overlap, delta)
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
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - cvx
            rvy = vel[i, 1] - cvy
            ddot = _closing_rate(rvx, rvy, nx, ny)
            if guide_laws is None:
                fn, fel = hertz_normal(delta, ddot, gp[i, GUIDE_HERTZ], gp[i, GUIDE_TSUJI])
            else:
                fn, fel = law_normal(guide_laws, k, delta, ddot)
            _fn, fx, fy, ft = _pair_contact(
                i, delta, ddot, fn, fel, nx, ny, rvx, rvy,
                bead_lever * omg[i] + guide_lever * rate, vel_h[i, 0] - hvx, vel_h[i, 1] - hvy,
                bead_lever * omg_h[i] + guide_lever * hrate, dt, bead_lever,
                gp[i, GUIDE_MINDLIN], gp[i, GUIDE_TANGENTIAL_DAMPING], gp[i, GUIDE_FRICTION],
                friction,
                incremental, tan_bg, k, fb, tb, pw, SPLIT_BEAD_GUIDE)
            if beam:  # the reaction, and the tangential force's moment -R_G f_t on the beam
                m = -guide_lever * ft if guide_friction else 0.0
                spread_point_load(e, xi, -fx, -fy, m, elem_nodes, elem, fg)
    overlap_max[OVERLAP_STRIKER_BEAD] = striker_overlap
    overlap_max[OVERLAP_BEAD_BEAD] = bead_bead_overlap
    overlap_max[OVERLAP_BEAD_SENSOR] = sensor_overlap
    overlap_max[OVERLAP_BEAD_GUIDE] = guide_overlap
    if beam:
        # internal_force's floats, vectorised across elements
        internal_force_lanes(u, elem_nodes, work.guide_lanes, fg)
        if mechanisms is not None:
            if flags[FLAG_RAYLEIGH] != 0:
                pw[POWER_STRUCTURAL] += _rayleigh(
                    gv, damping, model.guides.element_stiffness, elem_nodes,
                    model.guides.mass_diagonal, model.guides.element_mass,
                    flags[FLAG_LUMPED] != 0, fg)
                if flags[FLAG_LUMPED] == 0 and model.guides.top_plate.shape[0] > 0:
                    pw[POWER_STRUCTURAL] += plate_own_mass_damping(
                        model.guides.top_plate, model.guides.mass_diagonal,
                        damping[RAYLEIGH_MASS], gv, fg)
            if model.guides.top_slider.shape[0] > 0:  # Coulomb sliders at the top ends
                pw[LOSS_TOP_SLIDER] += slider_forces(model.guides.top_slider, u, fg, dt > 0.0)
            if model.guides.top_plate.shape[0] > 0:  # the guides' top ends on one plate
                plate_forces(model.guides.top_plate, u, fg)
    return f_striker


@njit(cache=True)
def _rayleigh(gv, damping, k_el, elem_nodes, mdiag, m_el, lumped, fg):
    """fg -= (alpha M + beta K) v (``damping``: Dem2dGuides.damping); returns the power
    dissipated. M: the diagonal ``mdiag`` if lumped, else element by element from ``m_el``;
    K element by element from ``k_el``.
    """
    power = 0.0
    alpha = damping[RAYLEIGH_MASS]
    beta = damping[RAYLEIGH_STIFFNESS]
    if alpha > 0.0:
        if lumped:
            for a in range(gv.shape[0]):
                f = alpha * mdiag[a] * gv[a]
                fg[a] -= f
                power += f * gv[a]
        else:
            power += subtract_matrix_product(gv, m_el, elem_nodes, alpha, fg)
    if beta > 0.0:
        power += subtract_matrix_product(gv, k_el, elem_nodes, beta, fg)
    return power


@njit(cache=True)
def dem2d_energy(model, state, work, energies, laws=None, guide_laws=None, skip_open=False,
                 mechanisms=True):
    """``energies`` (ENERGY_ENTRIES) of ``model`` at ``state``: kinetic (beads, striker,
    guides: (1/2) v^T M v from the diagonal (lumped) or element by element (consistent)),
    contact (Hertz, or the pair contacts' ``laws`` as dem2d_forces takes them, and the
    tangential springs; the bead-guide contacts' ``guide_laws`` alike), guide strain,
    gravity (beads and striker, zero at y = 0).
    ``work.local_dof`` is its scratch; the laws' states are read, not advanced.
    ``skip_open``: pass over the bead-guide pairs that dem2d_forces last found open by more
    than the travel since (they hold no energy); only where ``state``'s search state is that
    of a dem2d_forces call at the same positions, as inside integrate_dem2d.
    ``mechanisms`` as dem2d_forces takes it."""
    if mechanisms is None:
        refuse_plain(model)
    bodies = model.bodies
    beads = bodies.beads
    guides = model.guides
    flags = model.flags
    pos = state.pos
    st = state.striker
    q = work.local_dof
    nb = pos.shape[0]
    incremental = flags[FLAG_INCREMENTAL] != 0
    kinetic = 0.5 * bodies.striker_mass * st[1] * st[1]
    pg = bodies.striker_mass * bodies.gravity * st[0]
    for i in range(nb):
        kinetic += (0.5 * beads[i, BEAD_MASS] * (state.vel[i, 0] ** 2 + state.vel[i, 1] ** 2)
                    + 0.5 * beads[i, BEAD_INERTIA] * state.spin[i] ** 2)
        pg += beads[i, BEAD_MASS] * bodies.gravity * pos[i, 1]
        if bodies.gravity_lateral != 0.0:  # an inclined chain (zero at x = 0)
            pg += beads[i, BEAD_MASS] * bodies.gravity_lateral * pos[i, 0]
    pg += bodies.precompression * pos[0, 1]  # the held force's potential (0 + : the same)
    beam = flags[FLAG_BEAM] != 0
    if beam:
        gv = state.guide_vel
        if flags[FLAG_LUMPED] != 0:
            for a in range(gv.shape[0]):
                kinetic += 0.5 * guides.mass_diagonal[a] * gv[a] * gv[a]
        elif mechanisms is not None:  # the same quadratic form as the strain energy
            kinetic += quadratic_energy(gv, guides.element_mass, guides.elem_nodes)
            if guides.top_plate.shape[0] > 0:  # the plate's own mass, no element's
                kinetic += plate_own_kinetic(guides.top_plate, guides.mass_diagonal, gv)
    pc = 0.0
    cap_height = state.sensor_cap[CAP_DISPLACEMENT]  # 0 for a fixed face
    if bodies.sensor_cap_mass > 0.0:
        cap_kinetic, cap_spring = cap_energies(state.sensor_cap, bodies.sensor_stiffness,
                                               bodies.sensor_cap_mass)
        kinetic += cap_kinetic
        pc += cap_spring
    law_row = np.empty(LAW_STATE)
    for c in range(nb + 1):
        if c == 0:
            delta = beads[0, BEAD_RADIUS] - (st[0] - pos[0, 1])
        elif c == nb:
            delta = beads[nb - 1, BEAD_RADIUS] - (pos[nb - 1, 1] - cap_height)
        else:
            delta = (beads[c - 1, BEAD_RADIUS] + beads[c, BEAD_RADIUS]) - math.sqrt(
                (pos[c - 1, 0] - pos[c, 0]) ** 2 + (pos[c - 1, 1] - pos[c, 1]) ** 2)
        if delta > 0.0:
            if laws is None:
                pc += (hertz_energy(delta, model.contacts.pairs[c, PAIR_HERTZ])
                       + _spring_energy(state.tan_pairs, c, incremental))
            else:  # on a copy of the state row: a sample must not advance it
                for k in range(LAW_STATE):
                    law_row[k] = laws.state[c, k]
                pc += (normal_force(laws.law[c], laws.params[c], law_row, delta, 0.0)[3]
                       + _spring_energy(state.tan_pairs, c, incremental))
    guide_elems = guides.guide_elems
    ng = guide_elems.shape[0]
    law = model.contacts.guide
    search = state.guide_search
    travel = search[nb * ng, SEARCH_TRAVEL]
    for i in range(nb):
        reach = (beads[i, BEAD_RADIUS] + law[i, GUIDE_RADIUS]) * law[i, GUIDE_TUBE_COS]
        for g in range(ng):
            if skip_open and found_open(search, i * ng + g, travel):
                continue
            e, xi = closest_point(state.guide_element[i, g],
                                  state.guide_search[i * ng + g, SEARCH_XI], guide_elems[g, 0],
                                  guide_elems[g, 1], pos[i, 0], pos[i, 1], state.guide_dof,
                                  beam, guides.elem_nodes, guides.elem, q)
            cx, cy = curve_position(e, xi, guides.elem, q)
            delta = reach - math.sqrt((pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2)
            if delta > 0.0:
                if guide_laws is None:
                    pc += (hertz_energy(delta, law[i, GUIDE_HERTZ])
                           + _spring_energy(state.tan_guides, i * ng + g, incremental))
                else:  # on a copy of the state row, as the pairs
                    k = i * ng + g
                    for j in range(LAW_STATE):
                        law_row[j] = guide_laws.state[k, j]
                    pc += (normal_force(guide_laws.law[k], guide_laws.params[k], law_row, delta,
                                        0.0)[3]
                           + _spring_energy(state.tan_guides, k, incremental))
    energies[ENERGY_KINETIC] = kinetic
    energies[ENERGY_CONTACT] = pc
    energies[ENERGY_STRAIN] = (quadratic_energy(state.guide_dof, guides.element_stiffness,
                                                guides.elem_nodes) if beam else 0.0)
    if mechanisms is not None:
        if beam and flags[FLAG_VISCOELASTIC] != 0:  # the Maxwell arms' springs
            energies[ENERGY_STRAIN] += prony_energy(guides.elem, guides.arms, state.visco)
        if beam and guides.top_plate.shape[0] > 0:
            energies[ENERGY_STRAIN] += plate_energy(guides.top_plate, state.guide_dof)
        if beam and guides.top_slider.shape[0] > 0:
            energies[ENERGY_STRAIN] += slider_energy(guides.top_slider, state.guide_dof)
    energies[ENERGY_GRAVITY] = pg


@njit(cache=True, inline="always")
def energy_balance(en, dissipated):
    """The total energy: the energies (ENERGY_*) plus what was dissipated (DISSIPATED_*)."""
    return (en[ENERGY_KINETIC] + en[ENERGY_CONTACT] + en[ENERGY_STRAIN] + en[ENERGY_GRAVITY]
            + dissipated[DISSIPATED_NORMAL] + dissipated[DISSIPATED_TANGENTIAL]
            + dissipated[DISSIPATED_SLIDING] + dissipated[DISSIPATED_STRUCTURAL]
            + dissipated[DISSIPATED_VISCOELASTIC] + dissipated[DISSIPATED_TOP_SLIDER])


@njit(cache=True, inline="always")
def record_fast(out, row, fn_out):
    """A fast sample's forces: every contact's normal force ``fn_out`` (c = 0 the striker
    .. nb the sensor) into row ``row`` of ``out.contact_force``."""
    forces = out.contact_force
    for c in range(forces.shape[1]):
        forces[row, c] = fn_out[c]


@njit(cache=True, inline="always")
def record_slow(out_slow, row, deflection, en, dissipated):
    """A slow history row (SLOW_DEFLECTION, SLOW_ENERGY + k, SLOW_DISSIPATED + k)."""
    out_slow[row, SLOW_DEFLECTION] = deflection
    for k in range(ENERGY_ENTRIES):
        out_slow[row, SLOW_ENERGY + k] = en[k]
    for k in range(DISSIPATED_ENTRIES):
        out_slow[row, SLOW_DISSIPATED + k] = dissipated[k]


@njit(cache=True)
def record_state(states, row, pos, vel, spin, u, work):
    """State row ``row`` of ``states`` (structs.Dem2dStates): the beads,
    every contact's forces (``work``: the forces of the state), each guide node's x, y
    displacement from ``u``."""
    nb = pos.shape[0]
    for i in range(nb):
        for a in range(2):
            states.bead_position[row, i, a] = pos[i, a]
            states.bead_velocity[row, i, a] = vel[i, a]
        states.bead_spin[row, i] = spin[i]
    for c in range(nb + 1):
        states.contact_normal_force[row, c] = work.normal_force[c]
        states.contact_tangential_force[row, c] = work.tangential_force[c]
    guides, axes = states.guide_displacement, states.guide_axes
    nodes = axes.shape[1]
    for g in range(axes.shape[0]):
        for j in range(nodes):
            a = 3 * (g * nodes + j)  # the node's axial DOF, then its lateral one
            c, s = axes[g, j, 0], axes[g, j, 1]
            guides[row, g, j, 0] = c * u[a] - s * u[a + 1]
            guides[row, g, j, 1] = s * u[a] + c * u[a + 1]


@njit(cache=True, inline="always")
def first_samples(fn_out, en, out):
    """Row 0 of both histories, the state at t = 0 (no deflection, no dissipation yet);
    returns its energy."""
    nothing = np.zeros(DISSIPATED_ENTRIES)
    record_fast(out, 0, fn_out)
    record_slow(out.slow, 0, 0.0, en, nothing)
    return energy_balance(en, nothing)


@njit(cache=True, inline="always")
def deflection_start(monitor, u):
    """The monitored node's DOF (Dem2dHistories.monitor) at the start, the deflection's
    reference (zeros if there is no deflection history)."""
    start = np.zeros(2)
    dof = int(monitor[MONITOR_DOF])
    if dof >= 0:
        start[0] = u[dof]
        start[1] = u[dof + 1]
    return start


@njit(cache=True, inline="always")
def guide_deflection(monitor, u, u_start):
    """The guide deflection: the global x displacement of the monitored node since
    ``u_start`` (0 if there is no deflection history)."""
    dof = int(monitor[MONITOR_DOF])
    if dof < 0:
        return 0.0
    return (monitor[MONITOR_COS] * (u[dof] - u_start[0])
            - monitor[MONITOR_SIN] * (u[dof + 1] - u_start[1]))


@njit(cache=True, inline="always")
def fold_max(running, values):
    """running = max(running, values), entry by entry."""
    for k in range(running.shape[0]):
        running[k] = max(running[k], values[k])


@njit(cache=True, inline="always")
def record_extrema(out, peak_force, peak_time, max_deflection, max_overlap):
    """The extrema over every step into ``out`` (a Dem2dHistories): EXTREMA_* and the
    largest overlap of each contact type (OVERLAP_*)."""
    out.extrema[EXTREMA_PEAK_FORCE] = peak_force
    out.extrema[EXTREMA_PEAK_TIME] = peak_time
    out.extrema[EXTREMA_MAX_DEFLECTION] = max_deflection
    for k in range(OVERLAP_ENTRIES):
        out.max_overlap[k] = max_overlap[k]


@njit(cache=True, inline="always")
def _accelerate_guides(fg, minv_diag, mchol, lumped, plate, plate_on, ga, mechanisms):
    """ga = M^-1 fg, the top plate's rows too (integrate_dem2d's two calls; ``mechanisms``
    None: the plain chain's lumped mass alone)."""
    if mechanisms is None:
        lumped_acceleration(fg, minv_diag, ga)
    else:
        guide_acceleration(fg, minv_diag, mchol, lumped, ga)
        if plate_on:
            plate_accelerate(plate, fg, ga)


@njit(cache=True)
def integrate_dem2d(model, state, run, out, laws=None, guide_laws=None, states=None,
                    mechanisms=True):
    """Advance ``state`` (Dem2dState) in place ``run.n_steps`` steps of ``run.dt`` (a
    Dem2dVerletRun) by velocity Verlet, from ``run.switch_step`` on (a slow sample's, past the
    fast rows) steps of ``run.slow_multiple`` x dt, every slow stride as long in time.
    ``laws``: the pair contacts' normal laws, as dem2d_forces takes them (advanced in place;
    their work of yielding enters the energy account and ``out.dissipated_plastic``); None:
    all Hertz, the kernel before the laws.
    ``guide_laws`` the same for the bead-guide contacts (dem2d_forces).

    Histories (``out``, a Dem2dHistories): fast rows every ``run.fast_every`` steps while
    rows remain, slow rows every ``run.slow_every`` steps (both start with the initial
    state); the guide deflection is that of ``out.monitor`` (MONITOR_DOF < 0: none).
    Guide mass (``model.guides``): the inverse diagonal (lumped) or the banded Cholesky
    factor (consistent, the inverse diagonal then only marks the fixed DOF by 0).
    The stability guard (non-finite state or energy drift > tolerance x scale) is checked
    at each slow sample. A run that returns STATUS_OK also writes ``out.extrema`` and
    ``out.max_overlap``: the largest sensor force (and its time) over every step the fast
    history spans, and the largest |guide deflection| and overlaps over every step of the
    run, not only at the samples. ``states`` (structs.Dem2dStates): the state at every
    ``states.every``-th fast row; None (state sampling off) compiles the loop without it.
    ``mechanisms`` as dem2d_forces takes it (None: the plain chain, its guides lumped).
    Returns (status, steps taken, fast rows, slow rows).
    """
    if mechanisms is None:
        refuse_plain(model)
    dt = run.dt
    n_steps = run.n_steps
    fast_every = run.fast_every
    slow_every = run.slow_every
    switch_step = run.switch_step
    slow_multiple = run.slow_multiple
    allowed = run.energy_tolerance * run.energy_scale
    minv_diag = model.guides.inverse_mass_diagonal
    mchol = model.guides.mass_cholesky
    flags = model.flags
    pos, vel, omg, st = state.pos, state.vel, state.spin, state.striker
    u, gv = state.guide_dof, state.guide_vel
    out_fast, out_slow, monitor = out.fast, out.slow, out.monitor
    nb = pos.shape[0]
    nd = u.shape[0]
    beam = flags[FLAG_BEAM] != 0
    lumped = flags[FLAG_LUMPED] != 0
    viscoelastic = beam and flags[FLAG_VISCOELASTIC] != 0
    work = dem2d_work(nb, nd, model.guides)
    fb = work.bead_force
    tb = work.bead_torque
    fg = work.guide_force
    fn_out = work.normal_force
    pw = work.power
    ga = np.zeros(nd)
    gvp = np.zeros(nd)
    vp = np.zeros((nb, 2))
    wp = np.zeros(nb)
    stp = np.zeros(2)
    en = np.zeros(ENERGY_ENTRIES)
    acc = np.zeros((nb, 2))
    alp = np.zeros(nb)
    # the forces see the predicted end-of-step velocities; the half-step ones (the state's
    # own during a step) advance the tangential springs
    # the sensor cap on its spring (core.sensor), if there is one: scalars in the loop, the
    # state's array written where the energy reads it
    cap = state.sensor_cap
    cap_predicted = np.zeros(CAP_ENTRIES)
    sensor = model.bodies.sensor_cap_mass > 0.0
    k_s = model.bodies.sensor_stiffness
    inv_cap_mass = 1.0 / model.bodies.sensor_cap_mass if sensor else 0.0
    cap_w, cap_v = cap[CAP_DISPLACEMENT], cap[CAP_VELOCITY]
    cap_vp = 0.0
    predicted = Dem2dState(pos, vp, wp, stp, u, gvp, state.tan_pairs, state.tan_guides,
                           state.guide_element, state.guide_search, cap_predicted,
                           state.visco)
    half_step = Dem2dVelocities(vel, omg, gv)
    u_start = deflection_start(monitor, u)
    beads = model.bodies.beads
    # contiguous copies of the per-bead inverses: the loop reads them every step
    inv_m = beads[:, BEAD_INVERSE_MASS].copy()
    inv_i = beads[:, BEAD_INVERSE_INERTIA].copy()
    inv_ms = 1.0 / model.bodies.striker_mass

    fs = dem2d_forces(model, state, half_step, 0.0, work, laws, guide_laws, mechanisms)
    plate = model.guides.top_plate
    plate_on = beam and plate.shape[0] > 0
    if mechanisms is not None:
        if viscoelastic:
            prony_forces(0.0, gv, model.guides.elem_nodes, model.guides.elem,
                         model.guides.arms, state.visco, fg, work.local_dof)
            if plate_on:  # the arms' forces on the plate's slaves go to the plate
                plate_gather(plate, fg)
    for i in range(nb):
        acc[i, 0] = fb[i, 0] * beads[i, BEAD_INVERSE_MASS]
        acc[i, 1] = fb[i, 1] * beads[i, BEAD_INVERSE_MASS]
        alp[i] = tb[i] * beads[i, BEAD_INVERSE_INERTIA]
    sa = fs * inv_ms
    if beam:
        _accelerate_guides(fg, minv_diag, mchol, lumped, plate, plate_on, ga, mechanisms)
    # the damping powers at the last step's end (trapezoid rule for their work)
    p_old = np.zeros(3)
    p_old[0] = pw[POWER_NORMAL]
    p_old[1] = pw[POWER_TANGENTIAL]
    p_old[2] = pw[POWER_STRUCTURAL]
    diss = np.zeros(DISSIPATED_ENTRIES)
    # the same by contact type (core.by_contact), and its powers at the last step's end
    diss_by_contact = np.zeros(POWER_ALL_ENTRIES)
    p_old_by_contact = pw.copy()
    n_fast = out_fast.shape[0]
    n_slow = out_slow.shape[0]
    # the forces just searched every pair at these positions (or, in the loop, the step's
    # forces at the sample's): pairs found open with a margin hold no energy. A runtime
    # bool (a literal would compile dem2d_energy apart from the settle's call)
    skip_open = dt > 0.0
    dem2d_energy(model, state, work, en, laws, guide_laws, skip_open, mechanisms)
    e0 = first_samples(fn_out, en, out)
    plastic = 0.0
    if laws is not None:
        plastic += plastic_total(laws)
    if guide_laws is not None:
        plastic += plastic_total(guide_laws)
    out.dissipated_plastic[0] = plastic
    e0 += plastic
    if states is not None:
        record_state(states, 0, pos, vel, omg, u, work)
    cap_accel = 0.0
    if sensor:
        cap_accel = -(fn_out[nb] + k_s * cap_w) * inv_cap_mass  # core.sensor.cap_acceleration
        out_fast[0, FAST_SIGNAL] = cap_signal(cap, k_s)
    # extrema over every step, from the state the samples see
    peak_force = fn_out[nb]
    peak_step = 0
    # the sensor force one step before and after the peak (core.extrema.parabolic_peak)
    previous = peak_before = peak_after = peak_force
    after_pending = False
    max_deflection = 0.0
    # scalars in the loop: an array handed to a helper there costs a reference count pair
    step_overlap = work.max_overlap
    striker_overlap, bead_bead_overlap, sensor_overlap, guide_overlap = step_overlap
    # the deflection (guide_deflection) from scalars
    deflection_dof = int(monitor[MONITOR_DOF])
    deflection_cos, deflection_sin = monitor[MONITOR_COS], monitor[MONITOR_SIN]
    u_start_axial, u_start_lateral = u_start[0], u_start[1]
    last_fast_step = (n_fast - 1) * fast_every
    kf = 1
    ks = 1
    half = 0.5 * dt
    to_fast = fast_every
    to_slow = slow_every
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
        if sensor:  # core.sensor.cap_kick_drift on scalars
            cap_v += half * cap_accel
            cap_w += dt * cap_v
            cap_vp = cap_v + half * cap_accel
        cap_predicted[CAP_DISPLACEMENT] = cap_w
        cap_predicted[CAP_VELOCITY] = cap_vp
        fs = dem2d_forces(model, predicted, half_step, dt, work, laws, guide_laws, mechanisms)
        if mechanisms is not None:
            if viscoelastic:  # the guides' Maxwell arms, advanced over the step (core/prony.py)
                diss[DISSIPATED_VISCOELASTIC] += prony_forces(
                    dt, gv, model.guides.elem_nodes, model.guides.elem, model.guides.arms,
                    state.visco, fg, work.local_dof)
                if plate_on:
                    plate_gather(plate, fg)
        sensor_force = fn_out[nb]
        if sensor:
            cap_accel = -(sensor_force + k_s * cap_w) * inv_cap_mass
            cap_v += half * cap_accel
        if sensor_force > peak_force and step <= last_fast_step:
            peak_before, peak_force, peak_step, after_pending = previous, sensor_force, step, True
        elif after_pending:
            peak_after, after_pending = sensor_force, False
        previous = sensor_force
        striker_overlap = max(striker_overlap, step_overlap[OVERLAP_STRIKER_BEAD])
        bead_bead_overlap = max(bead_bead_overlap, step_overlap[OVERLAP_BEAD_BEAD])
        sensor_overlap = max(sensor_overlap, step_overlap[OVERLAP_BEAD_SENSOR])
        guide_overlap = max(guide_overlap, step_overlap[OVERLAP_BEAD_GUIDE])
        if deflection_dof >= 0:
            deflection = (deflection_cos * (u[deflection_dof] - u_start_axial)
                          - deflection_sin * (u[deflection_dof + 1] - u_start_lateral))
            max_deflection = max(max_deflection, abs(deflection))
        for i in range(nb):
            acc[i, 0] = fb[i, 0] * inv_m[i]
            acc[i, 1] = fb[i, 1] * inv_m[i]
            alp[i] = tb[i] * inv_i[i]
            vel[i, 0] += half * acc[i, 0]
            vel[i, 1] += half * acc[i, 1]
            omg[i] += half * alp[i]
        sa = fs * inv_ms
        st[1] += half * sa
        if beam:
            _accelerate_guides(fg, minv_diag, mchol, lumped, plate, plate_on, ga, mechanisms)
            for a in range(nd):
                gv[a] += half * ga[a]
        diss[DISSIPATED_NORMAL] += half * (p_old[0] + pw[POWER_NORMAL])
        diss[DISSIPATED_TANGENTIAL] += half * (p_old[1] + pw[POWER_TANGENTIAL])
        diss[DISSIPATED_TANGENTIAL] += pw[LOSS_STIFFNESS]
        diss[DISSIPATED_SLIDING] += pw[LOSS_SLIDING]
        diss[DISSIPATED_STRUCTURAL] += half * (p_old[2] + pw[POWER_STRUCTURAL])
        diss[DISSIPATED_TOP_SLIDER] += pw[LOSS_TOP_SLIDER]
        p_old[0] = pw[POWER_NORMAL]
        p_old[1] = pw[POWER_TANGENTIAL]
        p_old[2] = pw[POWER_STRUCTURAL]
        accumulate_by_contact(diss_by_contact, p_old_by_contact, pw, half)
        # countdowns, not step % every: an integer division each step costs more
        to_fast -= 1
        fast_row = to_fast == 0
        if fast_row:
            to_fast = fast_every
        to_slow -= 1
        if kf < n_fast and fast_row:
            record_fast(out, kf, fn_out)
            if sensor:
                out_fast[kf, FAST_SIGNAL] = -k_s * cap_w  # core.sensor.cap_signal
            if states is not None:
                if kf % states.every == 0:
                    record_state(states, kf // states.every, pos, vel, omg, u, work)
            kf += 1
        if to_slow == 0:
            to_slow = slow_every
            cap[CAP_DISPLACEMENT] = cap_w
            cap[CAP_VELOCITY] = cap_v
            dem2d_energy(model, state, work, en, laws, guide_laws, skip_open, mechanisms)
            total = energy_balance(en, diss)
            if laws is not None or guide_laws is not None:
                plastic = 0.0
                if laws is not None:
                    plastic += plastic_total(laws)
                if guide_laws is not None:
                    plastic += plastic_total(guide_laws)
                total += plastic
                if ks < n_slow:
                    out.dissipated_plastic[ks] = plastic
            if ks < n_slow:
                record_slow(out_slow, ks, guide_deflection(monitor, u, u_start), en, diss)
                record_by_contact(out.dissipated_by_contact, diss_by_contact)
                ks += 1
            status = energy_guard(total, e0, allowed)
            if status != STATUS_OK:
                return status, step, kf, ks
            if step == switch_step and slow_multiple > 1:  # the slow phase's longer step
                dt = run.dt * slow_multiple
                half = 0.5 * dt
                slow_every = slow_every // slow_multiple
                to_slow = slow_every
    cap[CAP_DISPLACEMENT] = cap_w
    cap[CAP_VELOCITY] = cap_v
    overlap_max = np.array([striker_overlap, bead_bead_overlap, sensor_overlap, guide_overlap])
    peak_force, peak_time = parabolic_peak(peak_before, peak_force, peak_after,
                                           not after_pending, peak_step, run.dt)
    record_extrema(out, peak_force, peak_time, max_deflection, overlap_max)
    return STATUS_OK, n_steps, kf, ks
