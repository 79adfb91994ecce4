"""The pair contact in 3-D: Hertz-Mindlin with Tsuji damping and a Coulomb cap between two
spheres, or a sphere and a flat face (docs/model.md section 15.3; issue 26 item 1).

The dem3d-fe level's pair contact (core.dem3d inlines it); dem-fe keeps core.dem2d's
``_pair_contact``. It is that law lifted to 3-D, the same law: restricted to
the bending plane (positions and velocities with z = 0, spins along z) it gives core.dem2d's
forces, torques, spring and losses to round-off (tests/core/test_contact3d.py).

Conventions (core.dem2d's, as vectors): body i and body j, the unit normal n from j to i,
the contact point at -R_i n from i's centre and +R_j n from j's (a flat face: R_j = 0, no
spin). 3-vectors are numba tuples (x, y, z): passed by value, no allocation in a kernel.
``dv`` = v_i - v_j and ``w`` = R_i w_i + R_j w_j (the spins times the lever arms), so the
contact point's relative velocity is dv - w x n and its tangential part
u_t = dv - (dv.n) n - w x n (in 2-D, w = (0, 0, s) gives core.dem2d's xi_dot = dv.t - s
along t = (-n_y, n_x)). The force on i is f_n n + f_t, on j the opposite; the torques are
r_c x f_t: -R_i n x f_t on i and (+R_j n) x (-f_t) = -R_j n x f_t on j (docs/model.md
section 2.4: both bodies get the same sign). No rolling or twisting resistance.

The tangential history of one contact is a float row (H3_* columns): the spring force F_s on
i (the incremental form's state), the displacement xi (the total form's), and the stiffness
K of the last step (0: a new contact). Each step, before the increment, both vectors are
turned into the current tangent plane by LAMMPS pair granular's rule (project out the normal
component, rescale to the old length; every step, without LAMMPS's threshold): it keeps the
stored energy, needs no stored normal, and in the bending plane turns the vector exactly as
core.dem2d's scalar along t turns (docs/model.md section 15.3 states its first-order drift
out of the plane of the turn, and that no twist about n is applied).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.contact import hertz_normal
from granchain.core.normal_law import law_normal

__all__ = ["H3_SPRING", "H3_XI", "H3_STIFFNESS", "HISTORY3_COLUMNS", "turn_into_plane",
           "pair_contact3d", "sphere_sphere3d", "sphere_face3d", "ball_face3d",
           "spring_energy3d", "clear_history3d"]

Vec3 = tuple[float, float, float]  # numba's UniTuple(float64, 3): by value, no allocation
# the 3-D results of pair_contact3d: force on i, f_t on i, torques on i and j, then the
# normal and tangential damping powers and the step's sliding and stiffness losses
Contact3d = tuple[Vec3, Vec3, Vec3, Vec3, float, float, float, float]

# columns of one contact's tangential history row: the spring force vector F_s on body i
# (3), the tangential displacement vector xi (3), the stiffness K of the last step
H3_SPRING = 0
H3_XI = 3
H3_STIFFNESS = 6
HISTORY3_COLUMNS = 7


@njit(cache=True, inline="always")
def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _scaled(s: float, a: Vec3) -> Vec3:
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline="always")
def _plus(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline="always")
def _minus(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _read3(row: np.ndarray, col: int) -> Vec3:
    return (row[col], row[col + 1], row[col + 2])


@njit(cache=True, inline="always")
def _write3(row: np.ndarray, col: int, a: Vec3) -> None:
    row[col] = a[0]
    row[col + 1] = a[1]
    row[col + 2] = a[2]


@njit(cache=True, inline="always")
def turn_into_plane(a: Vec3, n: Vec3) -> Vec3:
    """``a`` turned into the plane normal to the unit ``n``: its normal component removed and
    the rest rescaled to |a| (LAMMPS pair granular's history rule). A vector along n has no
    part in the plane: it becomes 0 (the contact turned a quarter turn in a step)."""
    length2 = _dot(a, a)
    if length2 == 0.0:
        return a
    p = _minus(a, _scaled(_dot(a, n), n))
    p2 = _dot(p, p)
    if p2 == 0.0:
        return (0.0, 0.0, 0.0)
    return _scaled(math.sqrt(length2 / p2), p)


@njit(cache=True, inline="always")
def _tangential_rate(dv: Vec3, w: Vec3, n: Vec3) -> Vec3:
    """u_t = dv - (dv.n) n - w x n: the tangential velocity of i's contact point against j's
    (w x n is already in the plane)."""
    return _minus(_minus(dv, _scaled(_dot(dv, n), n)), _cross(w, n))


@njit(cache=True, inline="always")
def pair_contact3d(delta: float, ddot: float, fn: float, fel: float, n: Vec3, dv: Vec3,
                   w: Vec3, dv_h: Vec3, w_h: Vec3, dt: float, r_i: float, r_j: float,
                   k_t: float, gamma_t: float, mu: float, friction: bool, incremental: bool,
                   hist: np.ndarray) -> Contact3d:
    """One closed contact (overlap ``delta`` > 0, closing at ``ddot``) whose normal force
    (``fn`` applied, ``fel`` elastic) the caller has found: core.dem2d's ``_pair_contact`` in
    3-D. ``n``, ``dv``, ``w`` (module docstring) at the velocities the forces see; ``dv_h``,
    ``w_h`` the same at the velocities that advance the spring over dt (a Verlet step: the
    half-step ones, the midpoint rule). Advances the history row ``hist`` (H3_*); a
    frictionless contact keeps it. Returns (force on i, f_t on i, torque on i, torque on j,
    normal damping power, tangential damping power, sliding loss, stiffness loss): the
    vectors as tuples; the powers as core.dem2d books them (dissipated power = normal
    power - tangential damping power), the losses are energies over the step.

    The tangential law is core.contact.mindlin_coulomb's with vectors: the spring and
    displacement turned into the current tangent plane (``turn_into_plane``), then
    F_s = F_s0 - K_step dxi (incremental: F_s0 = F_s K/K_old on unloading, K_step =
    (K_old + K)/2 on loading) or F_s = -K xi (total), dxi = u_t(half step) dt; the dashpot
    f_d = -gamma_t delta^(1/4) u_t; the Coulomb cap on the magnitudes: |F_s| > mu f_n holds
    F_s at mu f_n along itself (f_d = 0, xi = -F_s / K), else |F_s + f_d| > mu f_n shortens
    f_d so that |f_t| = mu f_n along F_s + f_d. The loss is the trapezoid of the spring
    forces the beads felt (the turned old one and the new one) on dxi minus the change of
    the stored energy: sliding beyond the stiffness part when capped, stiffness otherwise.
    """
    # the history is read and written unconditionally, outside the branch: numba keeps the
    # refcount pair of an array used inside a branch of an inlined function (see
    # core.dem2d's _pair_contact)
    spring_old = _read3(hist, H3_SPRING)
    xi_old = _read3(hist, H3_XI)
    k_prev = hist[H3_STIFFNESS]
    spring = spring_old
    xi_new = xi_old
    k = k_prev
    f_t = (0.0, 0.0, 0.0)
    damp_power = 0.0
    sliding_loss = 0.0
    stiffness_loss = 0.0
    if friction and mu > 0.0:
        u_t = _tangential_rate(dv, w, n)
        step = _scaled(dt, _tangential_rate(dv_h, w_h, n))
        spring_prev = turn_into_plane(spring_old, n)
        xi = turn_into_plane(xi_old, n)
        root = math.sqrt(delta)
        k = k_t * root
        xi_new = _plus(xi, step)
        if incremental:
            e_prev = 0.5 * _dot(spring_old, spring_old) / k_prev if k_prev > 0.0 else 0.0
            spring0 = spring_prev
            k_step = k
            if k_prev > 0.0:
                if k < k_prev:  # unloading: F_s / K - xi is conserved, exactly over the step
                    spring0 = _scaled(k / k_prev, spring_prev)
                else:  # loading: dF_s = -K dxi with K at the step's midpoint (second order)
                    k_step = 0.5 * (k_prev + k)
            rescale_loss = e_prev - 0.5 * _dot(spring0, spring0) / k if k > 0.0 else e_prev
            spring = _minus(spring0, _scaled(k_step, step))
        else:
            xi2 = _dot(xi, xi)
            e_prev = 0.5 * k_prev * xi2
            rescale_loss = 0.5 * (k_prev - k) * xi2
            spring = _scaled(-k, xi_new)
        cap = mu * abs(fn)
        damp = _scaled(-gamma_t * math.sqrt(root), u_t)
        spring_size = math.sqrt(_dot(spring, spring))
        capped = spring_size > cap
        if capped:
            spring = _scaled(cap / spring_size, spring)
            xi_new = _scaled(-1.0 / k, spring) if k > 0.0 else (0.0, 0.0, 0.0)
            damp = (0.0, 0.0, 0.0)  # a sliding contact transmits only the Coulomb force
        else:
            total = _plus(spring, damp)
            total_size = math.sqrt(_dot(total, total))
            if total_size > cap:  # a stiff dashpot would exceed Coulomb: shorten it
                damp = _minus(_scaled(cap / total_size, total), spring)
        e_new = 0.5 * _dot(spring, spring) / k if k > 0.0 else 0.0
        loss = -0.5 * _dot(_plus(spring_prev, spring), step) - (e_new - e_prev)
        if capped:  # the loss beyond the stiffness change's is the sliding's
            stiffness_loss = rescale_loss
            sliding_loss = loss - rescale_loss
        else:
            stiffness_loss = loss
        f_t = _plus(spring, damp)
        damp_power = _dot(damp, u_t)
    _write3(hist, H3_SPRING, spring)  # a frictionless contact keeps its history
    _write3(hist, H3_XI, xi_new)
    hist[H3_STIFFNESS] = k
    force = _plus(_scaled(fn, n), f_t)
    arm = _cross(n, f_t)  # r_c x f_t = -R n x f_t on both bodies
    return (force, f_t, _scaled(-r_i, arm), _scaled(-r_j, arm), (fn - fel) * ddot, damp_power,
            sliding_loss, stiffness_loss)


@njit(cache=True, inline="always")
def clear_history3d(hist: np.ndarray) -> None:
    """Forget a contact's tangential history (it opened)."""
    for c in range(HISTORY3_COLUMNS):
        hist[c] = 0.0


@njit(cache=True, inline="always")
def spring_energy3d(hist: np.ndarray, incremental: bool) -> float:
    """The energy stored in a contact's tangential spring: |F_s|^2 / (2 K) (incremental) or
    K |xi|^2 / 2 (total)."""
    k = hist[H3_STIFFNESS]
    if k <= 0.0:
        return 0.0
    if incremental:
        s = _read3(hist, H3_SPRING)
        return 0.5 * _dot(s, s) / k
    xi = _read3(hist, H3_XI)
    return 0.5 * k * _dot(xi, xi)


_ZERO3 = (0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def sphere_sphere3d(x_i: Vec3, x_j: Vec3, v_i: Vec3, v_j: Vec3, w_i: Vec3, w_j: Vec3,
                    v_ih: Vec3, v_jh: Vec3, w_ih: Vec3, w_jh: Vec3, r_i: float, r_j: float,
                    a_coef: float, gamma_n: float, k_t: float, gamma_t: float, mu: float,
                    friction: bool, incremental: bool, dt: float, hist: np.ndarray,
                    laws=None, c=0):
    """Sphere i on sphere j (centres ``x``, velocities ``v``, spins ``w`` at the velocities the
    forces see; ``v_ih`` ... at those that advance the spring): the geometry, Hertz-Tsuji's
    normal force (core.contact.hertz_normal, as core.dem2d's all-Hertz kernel) and
    ``pair_contact3d``. Returns (delta, f_n, then ``pair_contact3d``'s eight results); an
    open pair (delta <= 0) clears ``hist`` and returns zeros. ``laws`` (structs.Chain1dLaws):
    the normal force is contact ``c``'s law's (core.normal_law.law_normal, its state
    advanced) instead of Hertz's from ``a_coef``, ``gamma_n``; None compiles Hertz alone."""
    d_vec = _minus(x_i, x_j)
    d = math.sqrt(_dot(d_vec, d_vec))
    delta = (r_i + r_j) - d
    if delta <= 0.0:
        clear_history3d(hist)
        return delta, 0.0, _ZERO3, _ZERO3, _ZERO3, _ZERO3, 0.0, 0.0, 0.0, 0.0
    n = _scaled(1.0 / d, d_vec)
    dv = _minus(v_i, v_j)
    ddot = -_dot(dv, n)
    if laws is None:
        fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
    else:
        fn, fel = law_normal(laws, c, delta, ddot)
    w = _plus(_scaled(r_i, w_i), _scaled(r_j, w_j))
    w_h = _plus(_scaled(r_i, w_ih), _scaled(r_j, w_jh))
    return (delta, fn) + pair_contact3d(
        delta, ddot, fn, fel, n, dv, w, _minus(v_ih, v_jh), w_h, dt, r_i, r_j, k_t, gamma_t,
        mu, friction, incremental, hist)


@njit(cache=True, inline="always")
def sphere_face3d(x_i: Vec3, v_i: Vec3, w_i: Vec3, v_ih: Vec3, w_ih: Vec3, r_i: float,
                  face_point: Vec3, face_normal: Vec3, face_velocity: Vec3,
                  face_velocity_h: Vec3, a_coef: float, gamma_n: float, k_t: float,
                  gamma_t: float, mu: float, friction: bool, incremental: bool, dt: float,
                  hist: np.ndarray, laws=None, c=0):
    """Sphere i on a flat face (the striker's or the sensor's): a point of the face, its unit
    normal towards the sphere, its (translational, spin-free) velocity at the forces' and at
    the spring's velocities. As ``sphere_sphere3d`` with R_j = 0 (the torque on the face is
    0: a flat face takes no moment from its own contact point's lever); ``laws``, ``c`` as
    there."""
    delta = r_i - _dot(_minus(x_i, face_point), face_normal)
    if delta <= 0.0:
        clear_history3d(hist)
        return delta, 0.0, _ZERO3, _ZERO3, _ZERO3, _ZERO3, 0.0, 0.0, 0.0, 0.0
    dv = _minus(v_i, face_velocity)
    ddot = -_dot(dv, face_normal)
    if laws is None:
        fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
    else:
        fn, fel = law_normal(laws, c, delta, ddot)
    return (delta, fn) + pair_contact3d(
        delta, ddot, fn, fel, face_normal, dv, _scaled(r_i, w_i),
        _minus(v_ih, face_velocity_h), _scaled(r_i, w_ih), dt, r_i, 0.0, k_t, gamma_t, mu,
        friction, incremental, hist)


@njit(cache=True, inline="always")
def ball_face3d(x_i: Vec3, face_point: Vec3, face_normal: Vec3, ball_radius: float
                ) -> tuple[Vec3, Vec3]:
    """The face that a ball of ``ball_radius`` (0: a flat face) presents to sphere i
    (centre ``x_i``): the ball's lowest point along the face's unit normal is ``face_point``
    (its centre at face_point - ball_radius face_normal), and its tangent plane at its point
    nearest x_i is returned as (a point of it, its unit normal towards i). Passed to
    ``sphere_face3d`` with the ball's translational velocity, that plane's contact is
    ``sphere_sphere3d``'s of sphere i on a sphere j of ``ball_radius`` that does not spin:
    delta = R_i + R_j - d, the normal along the line of centres, the tangential rate
    dv - (dv.n) n - R_i w_i x n, the torque on i -R_i n x f_t (a guided ball takes no
    moment and no sideways motion: its guide the rest). A flat face, or a ball at
    infinity (an open contact; the settle's striker), is returned unchanged."""
    if ball_radius > 0.0:
        c = _minus(face_point, _scaled(ball_radius, face_normal))
        d_vec = _minus(x_i, c)
        d = math.sqrt(_dot(d_vec, d_vec))
        if d > 0.0 and d < math.inf:
            n = _scaled(1.0 / d, d_vec)
            return _plus(c, _scaled(ball_radius, n)), n
    return face_point, face_normal
