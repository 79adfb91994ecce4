"""The dem3d-fe kernel: beads with three translations and three rotations between the
striker (a flat face, or a ball of Dem3dModel.striker_radius) and the flat sensor (fixed, or
the cap on its spring; a free end's face at y = -inf, which never closes), held by T tubes
of 3-D frame elements (docs/model.md section 15.7; issue 26): the dem3d-fe level's
(models/dem3d.py).

Unit-free and pure, on core.structs3d's arrays (bodies, contacts and columns are described
there). It puts together what sections 15.2-15.6 built and tested:

* bead-bead, striker and sensor contacts: core.contact3d's ``sphere_sphere3d`` and
  ``sphere_face3d`` (Hertz-Tsuji, the Mindlin spring a 3-D vector, the Coulomb cap); a
  ball striker's is ``sphere_face3d`` on its tangent plane (``ball_face3d``), which is
  ``sphere_sphere3d``'s contact of a sphere that does not spin;
* every bead against every tube: core.tube_contact's ``tube_contact`` (closest point on the
  deformed element, warm-started per pair; the reaction and its moment onto the nodes);
* the tubes: core.beam3d's ``internal_force`` (f -= K u), a lumped (diagonal) mass or a
  consistent one (core.mass3d's banded factor, Dem3dModel.mass_cholesky), fixed DOF and
  rigid tubes as zero inverse masses, Rayleigh damping C = alpha M + beta K;
  viscoelastic tubes' Maxwell arms (core.prony3d, where Dem3dModel.arms has rows: applied
  by integrate_dem3d after dem3d_forces, their loss ENERGY3_DISSIPATED_VISCOELASTIC).

Integration: core.dem2d's scheme, velocity Verlet at a fixed step. The velocity-dependent
forces (Tsuji and tangential dashpots, Rayleigh) see the predictor v + dt/2 a of the
end-of-step velocity, the Mindlin springs advance with the half-step velocities (the
midpoint rule), the damping powers are integrated by the trapezoid rule and the springs'
sliding and stiffness losses are booked per step (core.contact3d's account); with damping
and friction off it is plain (symplectic) velocity Verlet. The striker is guided: it moves
along y only, and the sideways reaction of its contact goes into its guide. So is the sensor
cap (core/sensor.py, where Dem3dModel.sensor_cap_mass > 0: m_c w'' = -F_n - k_s w, the same
Verlet step on scalars, as core.dem2d carries it); its face is at y = w.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from granchain.core.beam import guide_acceleration
from granchain.core.beam3d import (
    DOF_PER_NODE,
    N_STRAIN3,
    internal_force,
    internal_force_lanes,
    strain_energy_by_mechanism,
)
from granchain.core.by_contact import (
    SPLIT_BEAD_BEAD,
    SPLIT_BEAD_GUIDE,
    SPLIT_BEAD_SENSOR,
    SPLIT_STRIKER_BEAD,
    accumulate_by_contact,
    book_by_contact,
    record_by_contact,
)
from granchain.core.contact import hertz_energy
from granchain.core.contact3d import (
    HISTORY3_COLUMNS,
    ball_face3d,
    sphere_face3d,
    sphere_sphere3d,
    spring_energy3d,
)
from granchain.core.extrema import parabolic_peak
from granchain.core.mass3d import subtract_mass_damping, tube_kinetic
from granchain.core.normal_law import plastic_total, stored_energy
from granchain.core.prony3d import (
    COEF3_COLUMNS,
    VISCO3_PER_ARM,
    prony3d_energy,
    prony3d_energy_by_mechanism,
    prony3d_forces,
)
from granchain.core.sensor import cap_energies
from granchain.core.status import STATUS_LEFT_HOLDER, STATUS_OK, energy_guard
from granchain.core.structs import (
    CAP_DISPLACEMENT,
    CAP_ENTRIES,
    CAP_VELOCITY,
    EXTREMA_ENTRIES,
    EXTREMA_MAX_DEFLECTION,
    EXTREMA_PEAK_FORCE,
    EXTREMA_PEAK_TIME,
    OVERLAP_BEAD_BEAD,
    OVERLAP_BEAD_GUIDE,
    OVERLAP_BEAD_SENSOR,
    OVERLAP_ENTRIES,
    OVERLAP_STRIKER_BEAD,
)
from granchain.core.structs3d import (
    BEAD3_INERTIA,
    BEAD3_MASS,
    BEAD3_RADIUS,
    ENERGY3_BEAD_ROTATION,
    ENERGY3_BEAD_TRANSLATION,
    ENERGY3_CAP_KINETIC,
    ENERGY3_CAP_SPRING,
    ENERGY3_DISSIPATED_NORMAL,
    ENERGY3_DISSIPATED_RAYLEIGH,
    ENERGY3_DISSIPATED_SLIDING,
    ENERGY3_DISSIPATED_TANGENTIAL,
    ENERGY3_DISSIPATED_TOP_SLIDER,
    ENERGY3_DISSIPATED_VISCOELASTIC,
    ENERGY3_ENTRIES,
    ENERGY3_ERROR,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_SPRING,
    ENERGY3_STRIKER,
    ENERGY3_TUBE_KINETIC,
    ENERGY3_TUBE_STRAIN,
    FLAG3_ENTRIES,
    FLAG3_FRICTION,
    FLAG3_INCREMENTAL,
    FLAG3_SKIP_OPEN,
    LAW3_FRICTION,
    LAW3_HERTZ,
    LAW3_MINDLIN,
    LAW3_TANGENTIAL_DAMPING,
    LAW3_TSUJI,
    LOSS3_SLIDING,
    LOSS3_STIFFNESS,
    MONITOR3_ENTRIES,
    MONITOR3_IN_PLANE,
    POWER3_ALL_ENTRIES,
    POWER3_NORMAL,
    POWER3_RAYLEIGH,
    POWER3_TANGENTIAL,
    RAYLEIGH3_MASS,
    RAYLEIGH3_STIFFNESS,
    Dem3dState,
    Dem3dWork,
)
from granchain.core.tie3d import tie_energy, tie_forces, ties_fit
from granchain.core.top_plate import (
    TS_COUNT,
    TS_SLIDER0,
    plate_energy,
    plate_fits,
    plate_kick,
    plate_kinetic_products,
    slider_energy,
    slider_forces,
)
from granchain.core.tube_contact import holder_crossing, tube_contact

__all__ = ["dem3d_work", "dem3d_forces", "dem3d_energy", "integrate_dem3d"]


@njit(cache=True)
def dem3d_work(bead_count, tube_count, n_dof):
    """Zeroed arrays for ``dem3d_forces`` to write (structs3d.Dem3dWork)."""
    return Dem3dWork(np.zeros((bead_count, 3)), np.zeros((bead_count, 3)), np.zeros(n_dof),
                     np.zeros(bead_count + 1), np.zeros(bead_count + 1),
                     np.zeros(bead_count * tube_count), np.zeros(POWER3_ALL_ENTRIES),
                     np.zeros(12), np.zeros(12), np.zeros(n_dof))


@njit(cache=True, inline="always")
def _row(a, i):
    return (a[i, 0], a[i, 1], a[i, 2])


@njit(cache=True, inline="always")
def _add_row(a, i, v):
    a[i, 0] += v[0]
    a[i, 1] += v[1]
    a[i, 2] += v[2]


@njit(cache=True, inline="always")
def _book(pw, split, normal_power, damp_power, sliding, stiffness):
    """A contact's powers: dissipated normal and tangential damping power (core.contact3d
    returns the tangential one as f_d . u_t, negative when it dissipates), the step's
    losses; in the totals and, at ``split``, for its contact type (core.by_contact)."""
    pw[POWER3_NORMAL] += normal_power
    pw[POWER3_TANGENTIAL] -= damp_power
    pw[LOSS3_SLIDING] += sliding
    pw[LOSS3_STIFFNESS] += stiffness
    book_by_contact(pw, split, normal_power, damp_power, sliding, stiffness)



# The step's hot function (docs/performance.md, "Issue 26: the dem3d-fe step"). The contacts
# are inlined into it (core.tube_contact); numba then increfs and decrefs every array an
# inlined function takes, atomically, on each call: a fifth of the step. It allocates
# nothing, and every array it touches is its caller's, so it runs without numba's reference
# counting (``_nrt=False``, numba's own flag; a compile error here, not a wrong answer, if
# it ever allocated). ``error_model="numpy"``: a division by zero gives inf or NaN (which the
# energy guard stops on) instead of a Python exception's test and branch at every division.
@njit(cache=True, error_model="numpy", _nrt=False)
def dem3d_forces(model, pos, vel, spin, vel_h, spin_h, striker_y, striker_v, striker_vh, u,
                 tube_vel, tube_vel_h, state, dt, work, laws=None, guide_laws=None):
    """All forces at positions ``pos``, striker face height ``striker_y`` (a ball's lowest
    point, its centre Dem3dModel.striker_radius above on the axis) and tube DOF ``u``,
    with the velocities the forces see (``vel``, ``spin``, ``striker_v``, ``tube_vel``: a
    Verlet step's predicted end-of-step ones) and those that advance the Mindlin springs
    over dt (``*_h``: the half-step ones; dt = 0: no advance, pass the same). Advances the
    tangential histories and the bead-tube search state of ``state`` (structs3d.Dem3dState);
    the sensor face is at its ``sensor_cap``'s height and velocity (along its normal, which
    the tangential springs do not see: the velocity the dashpot sees serves both).

    Writes ``work`` (structs3d.Dem3dWork): bead forces (gravity along -y included, its
    lateral part Dem3dModel.gravity_lateral along -x on a tilted chain, and on
    bead 0 the held precompression Dem3dModel.precompression along -y) and torques, the
    tubes' nodal loads (contact reactions - K u - Rayleigh), the pair contacts' normal
    forces, every contact's overlap, the powers (POWER3_*, LOSS3_*). Returns the vertical
    force on the striker (its weight included). ``laws`` (structs.Chain1dLaws,
    contacts 0..N): the pair contacts' normal laws, their states advanced; None (all Hertz)
    compiles the Hertz calls alone, the kernel before the laws. ``guide_laws`` the same for
    the bead-tube pairs, one row per pair k = bead x T + tube (each tube's own law)."""
    beads = model.beads
    cc = model.pairs
    tp = model.tube_pairs
    elem_nodes = model.elem_nodes
    elem = model.elem
    tube_elems = model.tube_elems
    tube_radius = model.tube_radius
    gravity = model.gravity
    friction = model.flags[FLAG3_FRICTION] != 0
    incremental = model.flags[FLAG3_INCREMENTAL] != 0
    tan_p = state.tan_pairs
    tan_t = state.tan_tubes
    search_e = state.tube_element
    search_xi = state.tube_xi
    fb = work.bead_force
    tb = work.bead_torque
    fg = work.tube_force
    fn_out = work.normal_force
    pair_delta = work.pair_delta
    tube_delta = work.tube_delta
    pw = work.power
    q = work.local_dof
    p = work.local_load
    nb = pos.shape[0]
    nt = tube_elems.shape[0]
    for k in range(POWER3_ALL_ENTRIES):
        pw[k] = 0.0
    for i in range(nb):
        fb[i, 0] = 0.0
        fb[i, 1] = -beads[i, BEAD3_MASS] * gravity
        fb[i, 2] = 0.0
        tb[i, 0] = 0.0
        tb[i, 1] = 0.0
        tb[i, 2] = 0.0
    fb[0, 1] -= model.precompression  # the held force along -y (0: the same bits)
    lateral = model.gravity_lateral
    if lateral != 0.0:  # a tilted chain: g sin(theta) on each bead towards -x (as dem2d)
        for i in range(nb):
            fb[i, 0] -= beads[i, BEAD3_MASS] * lateral
    for a in range(fg.shape[0]):
        fg[a] = 0.0
    # bead c - 1 (i) on bead c (j)
    for c in range(1, nb):
        i = c - 1
        (delta, fn, force, _f_t, torque, torque_j, p_n, p_t, slide, stiff) = sphere_sphere3d(
            _row(pos, i), _row(pos, c), _row(vel, i), _row(vel, c), _row(spin, i),
            _row(spin, c), _row(vel_h, i), _row(vel_h, c), _row(spin_h, i), _row(spin_h, c),
            beads[i, BEAD3_RADIUS], beads[c, BEAD3_RADIUS], cc[c, LAW3_HERTZ],
            cc[c, LAW3_TSUJI], cc[c, LAW3_MINDLIN], cc[c, LAW3_TANGENTIAL_DAMPING],
            cc[c, LAW3_FRICTION], friction, incremental, dt, tan_p[c], laws, c)
        pair_delta[c] = delta
        fn_out[c] = fn
        _add_row(fb, i, force)
        _add_row(fb, c, (-force[0], -force[1], -force[2]))
        _add_row(tb, i, torque)
        _add_row(tb, c, torque_j)
        _book(pw, SPLIT_BEAD_BEAD, p_n, p_t, slide, stiff)
    # the two faces, one call site (one inlined copy of the law): the striker's on bead 0
    # (contact 0; its face at y = striker_y, normal -y towards the bead, no spin) and the
    # sensor's on the last bead (contact N; at y = w, the cap's displacement (0: fixed),
    # normal +y, moving with the cap along y only)
    f_striker = -model.striker_mass * gravity
    striker_radius = model.striker_radius
    w_s, v_s = state.sensor_cap[CAP_DISPLACEMENT], state.sensor_cap[CAP_VELOCITY]
    for side in range(2):
        i = 0 if side == 0 else nb - 1
        c = 0 if side == 0 else nb
        face_y = striker_y if side == 0 else w_s
        face_v = striker_v if side == 0 else v_s
        face_vh = striker_vh if side == 0 else v_s
        # a ball striker (Dem3dModel.striker_radius > 0): its tangent plane at its point
        # nearest the bead, sphere_sphere3d's contact of a spin-free sphere (ball_face3d);
        # the flat face (0) and the sensor's as they were
        point, face_normal = ball_face3d(
            _row(pos, i), (0.0, face_y, 0.0), (0.0, 1.0 if side else -1.0, 0.0),
            striker_radius if side == 0 else 0.0)
        (delta, fn, force, _f_t, torque, _tj, p_n, p_t, slide, stiff) = sphere_face3d(
            _row(pos, i), _row(vel, i), _row(spin, i), _row(vel_h, i), _row(spin_h, i),
            beads[i, BEAD3_RADIUS], point, face_normal,
            (0.0, face_v, 0.0), (0.0, face_vh, 0.0), cc[c, LAW3_HERTZ], cc[c, LAW3_TSUJI],
            cc[c, LAW3_MINDLIN], cc[c, LAW3_TANGENTIAL_DAMPING], cc[c, LAW3_FRICTION],
            friction, incremental, dt, tan_p[c], laws, c)
        pair_delta[c] = delta
        fn_out[c] = fn
        _add_row(fb, i, force)
        _add_row(tb, i, torque)
        _book(pw, SPLIT_STRIKER_BEAD if side == 0 else SPLIT_BEAD_SENSOR, p_n, p_t, slide, stiff)
        if side == 0:
            f_striker -= force[1]
    # every bead on every tube, each search warm-started from its last answer. Open pairs
    # that cannot have closed are skipped (core.dem2d's rule, per bead and per tube):
    # ``travel`` accumulates twice a bound on how far each bead (travel[i]) and any point of
    # each tube (travel[N + t]) moved (the half-step velocities move them; Hermite: |v| <=
    # max nodal |v| + L max |theta'| / 4, taken as 0.3), and a pair found open by a gap h is
    # searched again once its bead's and its tube's travel have grown by h. Only while
    # integrating (dt > 0). A tube's nodes are consecutive (structs3d.assemble_tubes).
    skip = dt > 0.0 and model.flags[FLAG3_SKIP_OPEN] != 0
    revisit = state.tube_revisit
    travel = state.travel
    if skip:
        for i in range(nb):
            travel[i] += 2.0 * (abs(vel_h[i, 0]) + abs(vel_h[i, 1]) + abs(vel_h[i, 2])) * dt
        arm = 0.3 * model.longest_element
        for t in range(nt):
            vg = 0.0
            wg = 0.0
            a_end = 6 * elem_nodes[tube_elems[t, 1] - 1, 1] + 6
            for a in range(6 * elem_nodes[tube_elems[t, 0], 0], a_end, 6):
                # |.|_1 in a node's frame bounds |.|_2
                vg = max(vg, abs(tube_vel_h[a]) + abs(tube_vel_h[a + 1])
                         + abs(tube_vel_h[a + 2]))
                wg = max(wg, abs(tube_vel_h[a + 3]) + abs(tube_vel_h[a + 4])
                         + abs(tube_vel_h[a + 5]))
            travel[nb + t] += 2.0 * (vg + arm * wg) * dt
    for i in range(nb):
        s = _row(pos, i)
        v = _row(vel, i)
        w = _row(spin, i)
        v_h = _row(vel_h, i)
        w_h = _row(spin_h, i)
        r = beads[i, BEAD3_RADIUS]
        for t in range(nt):
            k = i * nt + t
            moved = travel[i] + travel[nb + t]
            if skip and moved < revisit[k]:
                continue  # open by more than the travel since: its overlap stays negative
            (e, xi, delta, _fn, force, torque, p_n, p_t, slide, stiff) = tube_contact(
                s, v, w, v_h, w_h, r, search_e[k], search_xi[k], tube_elems[t, 0],
                tube_elems[t, 1], u, tube_vel, tube_vel_h, elem_nodes, elem, tube_radius[t],
                tp[k, LAW3_HERTZ], tp[k, LAW3_TSUJI], tp[k, LAW3_MINDLIN],
                tp[k, LAW3_TANGENTIAL_DAMPING], tp[k, LAW3_FRICTION], friction, incremental,
                dt, tan_t[k], q, p, fg, guide_laws, k)
            search_e[k] = e
            search_xi[k] = xi
            tube_delta[k] = delta
            revisit[k] = moved - delta if delta <= 0.0 else -1.0
            _add_row(fb, i, force)
            _add_row(tb, i, torque)
            _book(pw, SPLIT_BEAD_GUIDE, p_n, p_t, slide, stiff)
    # f -= K u, then (beta > 0) the Rayleigh K v into the scratch, from one call site (LLVM
    # inlines it: one copy of its vectorised loops compiled, not two); internal_force's
    # floats, vectorised across elements (core.beam3d.internal_force_lanes)
    lanes = model.elem_lanes
    alpha = model.rayleigh[RAYLEIGH3_MASS]
    beta = model.rayleigh[RAYLEIGH3_STIFFNESS]
    rayleigh = 0.0
    kv = work.scratch
    for which in range(2):
        if which == 1:
            if alpha > 0.0 and model.mass_cholesky.shape[0] > 0:  # consistent: alpha L L^T v
                rayleigh += subtract_mass_damping(model.mass_cholesky, alpha, tube_vel, kv, fg)
            elif alpha > 0.0:
                mass = model.mass_diagonal
                for a in range(fg.shape[0]):
                    f = alpha * mass[a] * tube_vel[a]
                    fg[a] -= f
                    rayleigh += f * tube_vel[a]
            if not beta > 0.0:
                break
            for a in range(kv.shape[0]):  # beta K v, K v element by element as K u
                kv[a] = 0.0
        internal_force_lanes(tube_vel if which else u, elem_nodes, lanes, kv if which else fg)
    if beta > 0.0:  # kv = -K v
        for a in range(fg.shape[0]):
            fg[a] += beta * kv[a]
            rayleigh -= beta * kv[a] * tube_vel[a]
    pw[POWER3_RAYLEIGH] = rayleigh
    return f_striker


@njit(cache=True)
def dem3d_energy(model, state, work, dissipated, out, laws=None, guide_laws=None):
    """``out`` (ENERGY3_ENTRIES, the error left to the caller) at ``state``: kinetic energy
    of the beads (translation, rotation), the striker and the tubes ((1/2) v^T M v, lumped or
    consistent: core.mass3d), the tubes'
    strain (1/2) u^T K u (plus the Maxwell arms' springs, core.prony3d, where the model has
    arms), the sensor cap's kinetic and spring energy (core.sensor), the
    contacts' Hertz energy (2/5) A delta^(5/2) from the overlaps of the last dem3d_forces
    call (at these positions) and their springs' energy, gravity
    (zero at y = 0, and at x = 0 for its lateral part m g_l x on a tilted chain; with it
    the held precompression's potential, F0 times bead 0's height, as core.dem2d books
    both), and the cumulative ``dissipated`` (normal, tangential, sliding,
    Rayleigh, then, if given, the top sliders' and the Maxwell arms'). ``work.scratch`` is
    overwritten. ``laws`` as dem3d_forces takes them: a pair
    contact's energy is its law's stored elastic energy (read, not advanced; the work of
    yielding is the caller's, normal_law.plastic_total); ``guide_laws`` the bead-tube
    pairs' alike. With top sliders (Dem3dModel.top_slider) the stick springs' energy is in
    the tubes' strain and ``dissipated[4]`` (their Coulomb work) in
    ENERGY3_DISSIPATED_TOP_SLIDER; the ties' springs (Dem3dModel.ties) in the tubes' strain.
    With a top plate its springs' energy is in the tubes'
    strain, its kinetic energy in theirs (its diagonal in the mass vector, its products of
    inertia from the plate table)."""
    beads = model.beads
    pos = state.pos
    vel = state.vel
    spin = state.spin
    nb = pos.shape[0]
    incremental = model.flags[FLAG3_INCREMENTAL] != 0
    translation = 0.0
    rotation = 0.0
    gravity = model.striker_mass * model.gravity * state.striker[0]
    for i in range(nb):
        translation += 0.5 * beads[i, BEAD3_MASS] * (vel[i, 0] ** 2 + vel[i, 1] ** 2
                                                      + vel[i, 2] ** 2)
        rotation += 0.5 * beads[i, BEAD3_INERTIA] * (spin[i, 0] ** 2 + spin[i, 1] ** 2
                                                      + spin[i, 2] ** 2)
        gravity += beads[i, BEAD3_MASS] * model.gravity * pos[i, 1]
        if model.gravity_lateral != 0.0:  # a tilted chain (zero at x = 0; as dem2d)
            gravity += beads[i, BEAD3_MASS] * model.gravity_lateral * pos[i, 0]
    gravity += model.precompression * pos[0, 1]  # the held force's potential (0 + : the same)
    kinetic = tube_kinetic(model.mass_diagonal, model.mass_cholesky, state.tube_vel,
                           work.scratch)
    f = work.scratch
    for a in range(f.shape[0]):
        f[a] = 0.0
    u = state.tube_dof
    internal_force(u, model.elem_nodes, model.elem, f)  # f = -K u
    strain = 0.0
    for a in range(f.shape[0]):
        strain -= 0.5 * u[a] * f[a]
    if model.arms.shape[0] > 0:  # the Maxwell arms' springs (core.prony3d)
        strain += prony3d_energy(model.elem, model.arms, state.visco)
    hertz = 0.0
    spring = 0.0
    for c in range(nb + 1):
        delta = work.pair_delta[c]
        if delta > 0.0:
            if laws is None:
                hertz += hertz_energy(delta, model.pairs[c, LAW3_HERTZ])
            else:
                hertz += stored_energy(laws, c, delta)
            spring += spring_energy3d(state.tan_pairs[c], incremental)
    for k in range(work.tube_delta.shape[0]):
        delta = work.tube_delta[k]
        if delta > 0.0:
            if guide_laws is None:
                hertz += hertz_energy(delta, model.tube_pairs[k, LAW3_HERTZ])
            else:
                hertz += stored_energy(guide_laws, k, delta)
            spring += spring_energy3d(state.tan_tubes[k], incremental)
    out[ENERGY3_BEAD_TRANSLATION] = translation
    out[ENERGY3_BEAD_ROTATION] = rotation
    out[ENERGY3_STRIKER] = 0.5 * model.striker_mass * state.striker[1] ** 2
    out[ENERGY3_TUBE_KINETIC] = kinetic
    out[ENERGY3_TUBE_STRAIN] = strain
    out[ENERGY3_HERTZ] = hertz
    out[ENERGY3_SPRING] = spring
    out[ENERGY3_GRAVITY] = gravity
    out[ENERGY3_DISSIPATED_NORMAL] = dissipated[0]
    out[ENERGY3_DISSIPATED_TANGENTIAL] = dissipated[1]
    out[ENERGY3_DISSIPATED_SLIDING] = dissipated[2]
    out[ENERGY3_DISSIPATED_RAYLEIGH] = dissipated[3]
    out[ENERGY3_DISSIPATED_VISCOELASTIC] = dissipated[5] if dissipated.shape[0] > 5 else 0.0
    if model.sensor_cap_mass > 0.0:  # the cap (core.sensor); a fixed face has none, and a
        # free end's face at -inf (far_end: free) none either: 0 x inf would be NaN
        out[ENERGY3_CAP_KINETIC], out[ENERGY3_CAP_SPRING] = cap_energies(
            state.sensor_cap, model.sensor_stiffness, model.sensor_cap_mass)
    else:
        out[ENERGY3_CAP_KINETIC] = 0.0
        out[ENERGY3_CAP_SPRING] = 0.0
    if model.top_slider.shape[0] > 0:
        out[ENERGY3_TUBE_STRAIN] += slider_energy(model.top_slider, u)
        out[ENERGY3_DISSIPATED_TOP_SLIDER] = dissipated[4]
    if model.top_plate.shape[0] > 0:  # the plate's springs, its products of inertia
        out[ENERGY3_TUBE_STRAIN] += plate_energy(model.top_plate, u)
        out[ENERGY3_TUBE_KINETIC] += plate_kinetic_products(model.top_plate, state.tube_vel)
    if model.ties.shape[0] > 0:  # the ties' springs (core.tie3d)
        out[ENERGY3_TUBE_STRAIN] += tie_energy(model.ties, u)


@njit(cache=True)
def _plastic(laws, guide_laws):
    """The work of yielding of the pair and the bead-tube contacts (0 without laws)."""
    total = 0.0
    if laws is not None:
        total += plastic_total(laws)
    if guide_laws is not None:
        total += plastic_total(guide_laws)
    return total


@njit(cache=True)
def _record_fast(out, row, time, work, state):
    """Fast row ``row``: time, every pair contact's normal force, striker, bead positions."""
    nb = state.pos.shape[0]
    out.time[row] = time
    for c in range(nb + 1):
        out.contact_force[row, c] = work.normal_force[c]
    out.striker[row, 0] = state.striker[0]
    out.striker[row, 1] = state.striker[1]
    for i in range(nb):
        for a in range(3):
            out.bead_position[row, i, a] = state.pos[i, a]


@njit(cache=True)
def _record_state(states, row, state, work):
    """State row ``row``: the beads, every pair contact's normal force, each recorded tube
    node's displacement turned from its nodal frame into global axes."""
    nb = state.pos.shape[0]
    for i in range(nb):
        for a in range(3):
            states.bead_position[row, i, a] = state.pos[i, a]
            states.bead_velocity[row, i, a] = state.vel[i, a]
            states.bead_spin[row, i, a] = state.spin[i, a]
    for c in range(nb + 1):
        states.contact_normal_force[row, c] = work.normal_force[c]
    u, frames = state.tube_dof, states.node_frames
    for j in range(frames.shape[0]):
        d = DOF_PER_NODE * j  # the node's translations, in its frame
        for a in range(3):
            states.tube_displacement[row, j, a] = (frames[j, 0, a] * u[d]
                                                   + frames[j, 1, a] * u[d + 1]
                                                   + frames[j, 2, a] * u[d + 2])


@njit(cache=True)
def _monitor(out, u, k):
    """Deflection ``k`` (MONITOR3_*): the weighted sum of its tube DOF."""
    value = 0.0
    for j in range(out.monitor_dof.shape[1]):
        value += out.monitor_weight[k, j] * u[out.monitor_dof[k, j]]
    return value


@njit(cache=True)
def _record_slow(out, row, model, state, energy, total0, start, normal, plastic):
    """Slow row ``row``: the energies, the work of yielding ``plastic`` and the error (their
    sum minus ``total0``), the deflections from ``start``, the beads' z, the tubes' strain
    energy by mechanism about the plane of ``normal``. Returns the sum."""
    total = 0.0
    for k in range(ENERGY3_ENTRIES):
        if k != ENERGY3_ERROR:  # the entries appended past it too
            out.energy[row, k] = energy[k]
            total += energy[k]
    total += plastic
    out.dissipated_plastic[row] = plastic
    out.energy[row, ENERGY3_ERROR] = total - total0
    for k in range(MONITOR3_ENTRIES):
        out.deflection[row, k] = _monitor(out, state.tube_dof, k) - start[k]
    for i in range(state.pos.shape[0]):
        out.bead_out_of_plane[row, i] = state.pos[i, 2]
    strain_energy_by_mechanism(state.tube_dof, model.elem_nodes, model.elem, normal,
                               out.tube_strain[row])
    if model.arms.shape[0] > 0:  # the arms' springs, by mechanism as the elastic part
        prony3d_energy_by_mechanism(model.elem, model.arms, state.visco, normal,
                                    out.tube_strain[row])
    return total


@njit(cache=True)
def integrate_dem3d(model, state, run, out, laws=None, guide_laws=None, states=None):
    """Advance ``state`` (structs3d.Dem3dState) in place ``run.n_steps`` steps by velocity
    Verlet (module docstring): steps of ``run.dt``, from ``run.switch_step`` on (a slow
    sample's, past the fast rows) steps of ``run.slow_multiple`` x dt, every slow stride as
    long in time. Histories (``out``, structs3d.Dem3dHistories): fast rows every
    ``run.fast_every`` steps while rows remain, slow rows every slow stride, both from row 0,
    the initial state; on STATUS_OK also the extrema over every step (``out.extrema``,
    ``out.max_overlap``), and with the sensor cap its signal at the fast rows
    (``out.sensor_signal``). ``laws``: the pair contacts' normal laws as dem3d_forces takes
    them (advanced in place; their work of yielding enters the energy account and
    ``out.dissipated_plastic``); None: all Hertz, the kernel before the laws. ``guide_laws``
    the same for the bead-tube pairs (dem3d_forces). ``states`` (structs3d.Dem3dStates): the
    state at every ``states.every``-th fast row; None (state sampling off) compiles the loop
    without it. Tube DOF with a zero inverse mass (fixed, or a rigid tube's) never move; the
    tubes' accelerations are M^-1 f by the diagonal or, with Dem3dModel.mass_cholesky, the
    banded solve (core.beam.guide_acceleration). Top
    sliders (Dem3dModel.top_slider, core.top_plate.slider_forces) act after each force
    evaluation, their return mapping at the end-of-step position, their slips the massless
    DOF after the tubes'; their Coulomb work is ENERGY3_DISSIPATED_TOP_SLIDER. A top plate
    (Dem3dModel.top_plate, core.top_plate's 3-D table) takes its slaves' forces and its
    springs after them and moves itself and its slaves (core.top_plate.plate_kick: their
    inverse mass is 0). Ties between a side's tubes (Dem3dModel.ties, core.tie3d) add their
    springs' forces there too, their energy in the tubes' strain. The
    stability guard (core.status.energy_guard) is checked at every slow sample: a non-finite
    energy or a balance drifted by more than ``run.energy_tolerance * run.energy_scale``
    stops the run, and so does a bead that passed between the two tubes of a side
    (Dem3dModel.tube_sides: core.tube_contact.holder_crossing > 0, STATUS_LEFT_HOLDER).
    Returns (status, steps taken, fast rows, slow rows)."""
    dt = run.dt
    half = 0.5 * dt
    allowed = run.energy_tolerance * run.energy_scale
    fast_every = run.fast_every
    slow_every = run.slow_every
    switch_step = run.switch_step
    slow_multiple = run.slow_multiple
    pos, vel, spin, st = state.pos, state.vel, state.spin, state.striker
    u, gv = state.tube_dof, state.tube_vel
    beads = model.beads
    minv = model.inverse_mass
    mchol = model.mass_cholesky  # (0, 0): lumped
    nb = pos.shape[0]
    nd = u.shape[0]
    nt = model.tube_elems.shape[0]
    # numba does not check bounds: a narrower array would be read or written past its end
    if (model.beads.shape[0] != nb or model.pairs.shape[0] != nb + 1
            or model.tube_pairs.shape[0] != nb * nt or state.tan_pairs.shape[0] != nb + 1
            or state.tan_tubes.shape[0] != nb * nt or state.tube_element.shape[0] != nb * nt
            or state.tube_revisit.shape[0] != nb * nt or state.travel.shape[0] != nb + nt
            or state.tan_pairs.shape[1] < HISTORY3_COLUMNS
            or state.tan_tubes.shape[1] < HISTORY3_COLUMNS or model.inverse_mass.shape[0] != nd
            or model.mass_diagonal.shape[0] != nd or out.bead_position.shape[1] != nb
            or (mchol.shape[0] > 0 and mchol.shape[1] != nd)
            or out.contact_force.shape[1] != nb + 1 or out.bead_out_of_plane.shape[1] != nb
            or out.tube_strain.shape[1] < N_STRAIN3
            or out.tube_strain.shape[0] != out.energy.shape[0]
            or out.deflection.shape[0] != out.energy.shape[0]
            or out.bead_out_of_plane.shape[0] != out.energy.shape[0]
            or out.dissipated_plastic.shape[0] != out.energy.shape[0]
            or out.contact_force.shape[0] != out.time.shape[0]
            or out.bead_position.shape[0] != out.time.shape[0]
            or out.striker.shape[0] != out.time.shape[0]
            or out.sensor_signal.shape[0] != out.time.shape[0]
            or state.sensor_cap.shape[0] != CAP_ENTRIES
            or out.monitor_dof.shape[0] != MONITOR3_ENTRIES
            or out.monitor_weight.shape[0] != MONITOR3_ENTRIES
            or out.monitor_weight.shape[1] != out.monitor_dof.shape[1]
            or out.extrema.shape[0] != EXTREMA_ENTRIES
            or out.max_overlap.shape[0] != OVERLAP_ENTRIES
            or model.flags.shape[0] < FLAG3_ENTRIES
            or (model.arms.shape[0] > 0
                and (state.visco.shape[0] != model.elem_nodes.shape[0]
                     or state.visco.shape[1] != VISCO3_PER_ARM * model.arms.shape[0]))):
        raise ValueError("integrate_dem3d: the model's, state's and histories' arrays do not "
                         "have the sizes of the beads, tubes and DOF (structs3d)")
    if laws is not None and (laws.law.shape[0] != nb + 1 or laws.params.shape[0] != nb + 1
                             or laws.state.shape[0] != nb + 1):
        raise ValueError("integrate_dem3d: expected a law row per pair contact (N + 1)")
    if guide_laws is not None and (guide_laws.law.shape[0] != nb * nt
                                   or guide_laws.params.shape[0] != nb * nt
                                   or guide_laws.state.shape[0] != nb * nt):
        raise ValueError("integrate_dem3d: expected a law row per bead-tube pair (N x T)")
    for k in range(MONITOR3_ENTRIES):
        for j in range(out.monitor_dof.shape[1]):
            if out.monitor_dof[k, j] < 0 or out.monitor_dof[k, j] >= nd:
                raise ValueError("integrate_dem3d: a monitor DOF outside the tubes' DOF")
    if model.top_slider.shape[0] > 0:
        for j in range(int(model.top_slider[TS_COUNT])):
            d = int(model.top_slider[TS_SLIDER0 + 2 * j])
            p = int(model.top_slider[TS_SLIDER0 + 2 * j + 1])
            if d < 0 or d >= nd or p < 0 or p >= nd or minv[p] != 0.0:
                raise ValueError("integrate_dem3d: a top slider's DOF outside the tubes' DOF, "
                                 "or its slip not a massless DOF")
    plate = model.top_plate
    plated = plate.shape[0] > 0
    if plated and not plate_fits(plate, minv):
        raise ValueError("integrate_dem3d: the top plate's or its slaves' DOF outside the "
                         "tubes' DOF, or not of a zero inverse mass")
    ties = model.ties
    tied = ties.shape[0] > 0
    if tied and not ties_fit(ties, nd):
        raise ValueError("integrate_dem3d: a tie's nodes outside the tubes' DOF")
    if fast_every < 1 or slow_every < 1 or slow_every % fast_every != 0:
        raise ValueError("integrate_dem3d: expected strides of at least 1 step, the slow one "
                         "a multiple of the fast one")
    if slow_multiple > 1 and slow_every % slow_multiple != 0:
        raise ValueError("integrate_dem3d: expected a slow multiple that divides the slow "
                         "stride")
    work = dem3d_work(nb, nt, nd)
    fb, tb, fg, pw = work.bead_force, work.bead_torque, work.tube_force, work.power
    inv_m = np.empty(nb)
    inv_i = np.empty(nb)
    for i in range(nb):
        inv_m[i] = 1.0 / beads[i, BEAD3_MASS]
        inv_i[i] = 1.0 / beads[i, BEAD3_INERTIA]
    inv_ms = 1.0 / model.striker_mass
    acc = np.zeros((nb, 3))
    alp = np.zeros((nb, 3))
    vp = np.zeros((nb, 3))
    wp = np.zeros((nb, 3))
    ga = np.zeros(nd)
    gvp = np.zeros(nd)
    energy = np.zeros(ENERGY3_ENTRIES)
    dissipated = np.zeros(6)  # normal, tangential, sliding, Rayleigh, top sliders, arms
    slider = model.top_slider
    sliders = slider.shape[0] > 0
    viscoelastic = model.arms.shape[0] > 0
    arm_coef = np.full((model.arms.shape[0], COEF3_COLUMNS), -1.0)  # prony3d.arm_coefficients
    # the sensor cap (core.sensor), if there is one: scalars in the loop (core.dem2d's), the
    # forces see it through ``predicted`` (its height, the velocity the dashpot sees), the
    # energy through the state's array, written at each slow sample and at the end
    cap = state.sensor_cap
    sensor = model.sensor_cap_mass > 0.0
    k_s = model.sensor_stiffness
    inv_cap_mass = 1.0 / model.sensor_cap_mass if sensor else 0.0
    cap_w, cap_v = cap[CAP_DISPLACEMENT], cap[CAP_VELOCITY]
    cap_predicted = np.zeros(CAP_ENTRIES)
    cap_predicted[CAP_DISPLACEMENT], cap_predicted[CAP_VELOCITY] = cap_w, cap_v
    predicted = Dem3dState(pos, vel, spin, st, u, gv, state.tan_pairs, state.tan_tubes,
                           state.tube_element, state.tube_xi, state.tube_revisit, state.travel,
                           cap_predicted, state.visco)
    fs = dem3d_forces(model, pos, vel, spin, vel, spin, st[0], st[1], st[1], u, gv, gv,
                      predicted, 0.0, work, laws, guide_laws)
    if sliders:  # the stick springs at the start: no slip at dt = 0
        slider_forces(slider, u, fg, False)
    if viscoelastic:  # the arms' forces as they stand (core.prony3d)
        prony3d_forces(0.0, gv, model.elem_nodes, model.elem, model.arms, state.visco, fg,
                       arm_coef)
    if tied:  # the ties between a side's tubes (core.tie3d)
        tie_forces(ties, u, fg)
    cap_accel = 0.0
    if sensor:
        cap_accel = -(work.normal_force[nb] + k_s * cap_w) * inv_cap_mass  # cap_acceleration
    for i in range(nb):
        for a in range(3):
            acc[i, a] = fb[i, a] * inv_m[i]
            alp[i, a] = tb[i, a] * inv_i[i]
    sa = fs * inv_ms
    guide_acceleration(fg, minv, mchol, mchol.shape[0] == 0, ga)
    if plated:  # the plate's and its slaves' accelerations (core.top_plate)
        plate_kick(plate, u, fg, ga, gv, 0.0)
    # the damping powers at the last step's end (the trapezoid rule for their work)
    p_normal = pw[POWER3_NORMAL]
    p_tangential = pw[POWER3_TANGENTIAL]
    p_rayleigh = pw[POWER3_RAYLEIGH]
    # the same by contact type (core.by_contact), and its powers at the last step's end
    diss_by_contact = np.zeros(POWER3_ALL_ENTRIES)
    p_old_by_contact = pw.copy()
    dem3d_energy(model, state, work, dissipated, energy, laws, guide_laws)
    plastic = _plastic(laws, guide_laws)
    start = np.zeros(MONITOR3_ENTRIES)
    normal = np.array([0.0, 0.0, 1.0])  # the bending plane's
    for k in range(MONITOR3_ENTRIES):
        start[k] = _monitor(out, u, k)
    zero = np.int64(0)  # not a literal: one specialisation of each record
    n_fast = out.time.shape[0]
    n_slow = out.energy.shape[0]
    if n_fast > 0:
        _record_fast(out, zero, 0.0, work, state)
        if sensor:
            out.sensor_signal[0] = -k_s * cap_w  # core.sensor.cap_signal
    if states is not None:
        if (states.bead_position.shape[1] != nb or states.every < 1
                or states.bead_position.shape[0] < (n_fast - 1) // states.every + 1
                or states.tube_displacement.shape[1] != states.node_frames.shape[0]
                or DOF_PER_NODE * states.node_frames.shape[0] > nd):
            raise ValueError("integrate_dem3d: the state histories' arrays do not have the "
                             "sizes of the beads and tube nodes (structs3d)")
        _record_state(states, zero, state, work)
    total0 = 0.0
    for k in range(ENERGY3_ENTRIES):
        if k != ENERGY3_ERROR:
            total0 += energy[k]
    total0 += plastic
    if n_slow > 0:
        _record_slow(out, zero, model, state, energy, total0, start, normal, plastic)
    # extrema over every step, as core.dem2d keeps them
    peak_force = work.normal_force[nb]
    peak_step = 0
    previous = peak_before = peak_after = peak_force
    after_pending = False
    max_deflection = 0.0
    striker_overlap = work.pair_delta[0]
    sensor_overlap = work.pair_delta[nb]
    if sensor_overlap == -np.inf:  # a free end's face at -inf (far_end: free): no contact,
        sensor_overlap = 0.0  # and dem-fe's 0 as its largest overlap (every later one -inf)
    pair_overlap = 0.0
    tube_overlap = 0.0
    for c in range(1, nb):
        pair_overlap = max(pair_overlap, work.pair_delta[c])
    for k in range(work.tube_delta.shape[0]):
        tube_overlap = max(tube_overlap, work.tube_delta[k])
    last_fast_step = (n_fast - 1) * fast_every
    kf = np.int64(1)
    ks = np.int64(1)
    to_fast = fast_every
    to_slow = slow_every
    for step in range(1, run.n_steps + 1):
        for i in range(nb):
            for a in range(3):
                vel[i, a] += half * acc[i, a]
                pos[i, a] += dt * vel[i, a]
                vp[i, a] = vel[i, a] + half * acc[i, a]
                spin[i, a] += half * alp[i, a]
                wp[i, a] = spin[i, a] + half * alp[i, a]
        st[1] += half * sa
        st[0] += dt * st[1]
        for a in range(nd):
            gv[a] += half * ga[a]
            u[a] += dt * gv[a]
            gvp[a] = gv[a] + half * ga[a]
        if sensor:  # core.sensor.cap_kick_drift on scalars
            cap_v += half * cap_accel
            cap_w += dt * cap_v
            cap_predicted[CAP_DISPLACEMENT] = cap_w
            cap_predicted[CAP_VELOCITY] = cap_v + half * cap_accel
        fs = dem3d_forces(model, pos, vp, wp, vel, spin, st[0], st[1] + half * sa, st[1], u,
                          gvp, gv, predicted, dt, work, laws, guide_laws)
        if sliders:  # the top sliders' return mapping at the end-of-step position
            dissipated[4] += slider_forces(slider, u, fg, True)
        if viscoelastic:  # the tubes' Maxwell arms, advanced over the step (core.prony3d)
            dissipated[5] += prony3d_forces(dt, gv, model.elem_nodes, model.elem, model.arms,
                                            state.visco, fg, arm_coef)
        if tied:  # the ties between a side's tubes (core.tie3d)
            tie_forces(ties, u, fg)
        if sensor:
            cap_accel = -(work.normal_force[nb] + k_s * cap_w) * inv_cap_mass
            cap_v += half * cap_accel
        for i in range(nb):
            for a in range(3):
                acc[i, a] = fb[i, a] * inv_m[i]
                alp[i, a] = tb[i, a] * inv_i[i]
                vel[i, a] += half * acc[i, a]
                spin[i, a] += half * alp[i, a]
        sa = fs * inv_ms
        st[1] += half * sa
        guide_acceleration(fg, minv, mchol, mchol.shape[0] == 0, ga)
        for a in range(nd):
            gv[a] += half * ga[a]
        if plated:  # the plate's kick, its slaves' with it (their inverse mass is 0)
            plate_kick(plate, u, fg, ga, gv, half)
        dissipated[0] += half * (p_normal + pw[POWER3_NORMAL])
        dissipated[1] += half * (p_tangential + pw[POWER3_TANGENTIAL]) + pw[LOSS3_STIFFNESS]
        dissipated[2] += pw[LOSS3_SLIDING]
        dissipated[3] += half * (p_rayleigh + pw[POWER3_RAYLEIGH])
        p_normal = pw[POWER3_NORMAL]
        p_tangential = pw[POWER3_TANGENTIAL]
        p_rayleigh = pw[POWER3_RAYLEIGH]
        accumulate_by_contact(diss_by_contact, p_old_by_contact, pw, half)
        sensor_force = work.normal_force[nb]
        if sensor_force > peak_force and step <= last_fast_step:
            peak_before, peak_force, peak_step, after_pending = previous, sensor_force, step, True
        elif after_pending:
            peak_after, after_pending = sensor_force, False
        previous = sensor_force
        striker_overlap = max(striker_overlap, work.pair_delta[0])
        sensor_overlap = max(sensor_overlap, work.pair_delta[nb])
        for c in range(1, nb):
            pair_overlap = max(pair_overlap, work.pair_delta[c])
        for k in range(work.tube_delta.shape[0]):
            tube_overlap = max(tube_overlap, work.tube_delta[k])
        max_deflection = max(max_deflection,
                             abs(_monitor(out, u, MONITOR3_IN_PLANE) - start[MONITOR3_IN_PLANE]))
        # countdowns, not step % every (core.dem2d)
        to_fast -= 1
        if to_fast == 0:
            to_fast = fast_every
            if kf < n_fast:
                _record_fast(out, kf, step * run.dt, work, state)
                if sensor:
                    out.sensor_signal[kf] = -k_s * cap_w  # core.sensor.cap_signal
                if states is not None:
                    if kf % states.every == 0:
                        _record_state(states, kf // states.every, state, work)
                kf += 1
        to_slow -= 1
        if to_slow == 0:
            to_slow = slow_every
            cap[CAP_DISPLACEMENT] = cap_w
            cap[CAP_VELOCITY] = cap_v
            dem3d_energy(model, state, work, dissipated, energy, laws, guide_laws)
            plastic = _plastic(laws, guide_laws)
            if ks < n_slow:
                total = _record_slow(out, ks, model, state, energy, total0, start, normal,
                                     plastic)
                record_by_contact(out.dissipated_by_contact, diss_by_contact)
                ks += 1
            else:  # past the last row the guard still watches
                total = 0.0
                for k in range(ENERGY3_ENTRIES):
                    if k != ENERGY3_ERROR:
                        total += energy[k]
                total += plastic
            status = energy_guard(total, total0, allowed)
            if status == STATUS_OK and model.tube_sides.shape[0] > 0:  # still in the holder?
                crossing = holder_crossing(pos, state.tube_element, state.tube_xi,
                                           model.tube_sides, u, model.elem_nodes, model.elem,
                                           work.local_dof)[0]
                out.holder_crossing[0] = max(out.holder_crossing[0], crossing)
                if crossing > 0.0:
                    status = STATUS_LEFT_HOLDER
            if status != STATUS_OK:
                return status, step, kf, ks
            if step == switch_step and slow_multiple > 1:  # the slow phase's longer step
                dt = run.dt * slow_multiple
                half = 0.5 * dt
                slow_every = slow_every // slow_multiple
                to_slow = slow_every
    cap[CAP_DISPLACEMENT] = cap_w
    cap[CAP_VELOCITY] = cap_v
    out.extrema[EXTREMA_PEAK_FORCE], out.extrema[EXTREMA_PEAK_TIME] = parabolic_peak(
        peak_before, peak_force, peak_after, not after_pending, peak_step, run.dt)
    out.extrema[EXTREMA_MAX_DEFLECTION] = max_deflection
    out.max_overlap[OVERLAP_STRIKER_BEAD] = striker_overlap
    out.max_overlap[OVERLAP_BEAD_BEAD] = pair_overlap
    out.max_overlap[OVERLAP_BEAD_SENSOR] = sensor_overlap
    out.max_overlap[OVERLAP_BEAD_GUIDE] = tube_overlap
    return STATUS_OK, run.n_steps, kf, ks
