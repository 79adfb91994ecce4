"""The bead-tube contact in 3-D on a deformed core.beam3d tube (docs/model.md section 15.5;
issue 26 item 1). The dem3d-fe level's bead-tube contact (core.dem3d calls it); dem-fe
keeps core.guide_contact's 2-D bead-guide contact, which this lifts to 3-D.

The tube's centre line inside element e, in the element's axes (core.beam3d: x from node 1
to node 2, y, z across), from its 12 element-local DOF q = (u, v, w, tx, ty, tz) x 2:

    x = xi L + (1 - xi) u1 + xi u2                          (linear axial)
    y = H1 v1 + H2 L tz1 + H3 v2 + H4 L tz2                 (Hermite, theta_z = dv/dx)
    z = H1 w1 - H2 L ty1 + H3 w2 - H4 L ty2                 (Hermite, theta_y = -dw/dx)

and the section's rotation (small, as the frame's) theta = ((1 - xi) tx1 + xi tx2, -z'/L,
y'/L), ' = d/dxi: the twist is linear, as the torsion element's. Global = node 1 + R^T local
(R the element table's direction cosines). On a curved tube (beam3d.build_curved_tube,
section 15.6) the reference slopes of the nodal tangents in the chord axes, sy_n = dy/dx,
sz_n = dz/dx (columns E3_SY1..E3_SZ2, zero on a straight tube), join the rotations as
core.guide_contact's E_SL1, E_SL2 do in 2-D: L tz_n -> L (sy_n + tz_n) in y and
-L ty_n -> L (sz_n - ty_n) in z, so the centre line is the cubic Hermite reference plus the
Hermite displacement, and a bead at rest sees no chord facets.

The bead's contact point is the closest point of that curve to its centre (Newton on the
squared distance, warm-started, walking to neighbour elements: core.guide_contact's search).
The contact is core.contact3d's pair law with the bead as body i and the tube as body j of
radius R_G (its spin the section's rotation rate), so the tube's contact point is the
surface point c + R_G n; the reaction there, -F, and its moment about the centre line,
(R_G n) x (-F), go to the element's 12 DOF through the same shape functions
(work-consistent): a tangential force both bends and twists the tube.

Numpy functions here are set-up; the ``@njit`` ones are hot-path, unit-free and pure.
``tube_contact`` is inlined at numba's IR level into its caller (core.dem3d.dem3d_forces):
an out-of-line call passes some thirty arguments, each array as its seven fields, through
the stack, which cost the step more than the law. ``closest_point`` is not: inlined too it
saved 2 % of the step and cost 5 s of cold compile (docs/performance.md, issue 26).
"""

from __future__ import annotations

import math

from numba import njit

from granchain.core.beam import hermite
from granchain.core.beam3d import (
    E3_L,
    E3_R00,
    E3_SY1,
    E3_SY2,
    E3_SZ1,
    E3_SZ2,
    E3_T1,
    E3_T2,
    E3_X1,
    INDEX_MASK,
    _subtract_nodal,
    _to_local,
)
from granchain.core.contact import hertz_normal
from granchain.core.contact3d import Vec3, clear_history3d, pair_contact3d
from granchain.core.elliptic_hertz import equivalent_radius, sphere_on_tube_curvatures
from granchain.core.guide_contact import walk_to_neighbour
from granchain.core.normal_law import law_normal

__all__ = ["straight_tube_hertz", "element_dofs", "centre_line", "section_rotation",
           "closest_point", "centre_velocity", "element_load", "spread_load", "tube_contact",
           "holder_crossing"]


def straight_tube_hertz(radius: float, tube_radius: float, e_star: float) -> float:
    """A of f = A delta^(3/2) for a sphere on a *straight* cylinder: (4/3) E* sqrt(R_eq),
    R_eq the exact elliptical contact's (core.elliptic_hertz, section 15.1). A bent tube's
    axial curvature (about 1 % for the paper's bend) is not followed here."""
    a_curv, b_curv = sphere_on_tube_curvatures(radius, tube_radius)
    return 4.0 / 3.0 * e_star * math.sqrt(equivalent_radius(a_curv, b_curv))


@njit(cache=True, inline="always")
def _element_dofs(row, n1, n2, u, q):
    q[0], q[1], q[2] = _to_local(row, E3_T1, u[n1], u[n1 + 1], u[n1 + 2])
    q[3], q[4], q[5] = _to_local(row, E3_T1, u[n1 + 3], u[n1 + 4], u[n1 + 5])
    q[6], q[7], q[8] = _to_local(row, E3_T2, u[n2], u[n2 + 1], u[n2 + 2])
    q[9], q[10], q[11] = _to_local(row, E3_T2, u[n2 + 3], u[n2 + 4], u[n2 + 5])


@njit(cache=True)
def element_dofs(e, u, elem_nodes, elem, q):
    """q (12,) <- element e's local DOF from the nodal-frame ``u`` (6 per node)."""
    _element_dofs(elem[e], 6 * elem_nodes[e, 0], 6 * elem_nodes[e, 1], u, q)


@njit(cache=True, inline="always")
def _to_global(row, a: Vec3) -> Vec3:
    """R^T a: an element-axes vector in global coordinates."""
    c = E3_R00
    return (row[c] * a[0] + row[c + 3] * a[1] + row[c + 6] * a[2],
            row[c + 1] * a[0] + row[c + 4] * a[1] + row[c + 7] * a[2],
            row[c + 2] * a[0] + row[c + 5] * a[1] + row[c + 8] * a[2])


@njit(cache=True, inline="always")
def _to_axes(row, a: Vec3) -> Vec3:
    """R a: a global vector in the element's axes."""
    c = E3_R00
    return (row[c] * a[0] + row[c + 1] * a[1] + row[c + 2] * a[2],
            row[c + 3] * a[0] + row[c + 4] * a[1] + row[c + 5] * a[2],
            row[c + 6] * a[0] + row[c + 7] * a[1] + row[c + 8] * a[2])


@njit(cache=True, inline="always")
def _local_curve(xi, row, q, with_reference):
    """The centre line's local (x, y, z) at xi, d/dxi and d2/dxi2 (module docstring) of
    the element table ``row``; ``with_reference`` False: the displacement part alone (a
    velocity from rates q)."""
    length = row[E3_L]
    h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
    a1 = length * q[5]
    a2 = length * q[11]
    b1 = -length * q[4]  # theta_y = -dw/dx
    b2 = -length * q[10]
    if with_reference:  # the curved reference's nodal slopes (zero on a straight tube)
        a1 += length * row[E3_SY1]
        a2 += length * row[E3_SY2]
        b1 += length * row[E3_SZ1]
        b2 += length * row[E3_SZ2]
    x0 = xi * length if with_reference else 0.0
    xp = q[6] - q[0] + (length if with_reference else 0.0)
    pos = (x0 + (1.0 - xi) * q[0] + xi * q[6],
           h1 * q[1] + h2 * a1 + h3 * q[7] + h4 * a2,
           h1 * q[2] + h2 * b1 + h3 * q[8] + h4 * b2)
    tan = (xp, d1 * q[1] + d2 * a1 + d3 * q[7] + d4 * a2,
           d1 * q[2] + d2 * b1 + d3 * q[8] + d4 * b2)
    s1 = 12.0 * xi - 6.0
    s2 = 6.0 * xi - 4.0
    s4 = 6.0 * xi - 2.0
    curv = (0.0, s1 * (q[1] - q[7]) + s2 * a1 + s4 * a2,
            s1 * (q[2] - q[8]) + s2 * b1 + s4 * b2)
    return pos, tan, curv


@njit(cache=True)
def centre_line(e, xi, elem, q):
    """The deformed centre line of element e at xi (element-local DOF ``q``), global: its
    position, d/dxi and d2/dxi2."""
    row = elem[e]
    pos, tan, curv = _local_curve(xi, row, q, True)
    g = _to_global(row, pos)
    return ((row[E3_X1] + g[0], row[E3_X1 + 1] + g[1], row[E3_X1 + 2] + g[2]),
            _to_global(row, tan), _to_global(row, curv))


@njit(cache=True, inline="always")
def _local_rotation(xi, length, q) -> Vec3:
    _h1, _h2, _h3, _h4, d1, d2, d3, d4 = hermite(xi)
    ty = -((d1 * q[2] + d3 * q[8]) / length - d2 * q[4] - d4 * q[10])
    tz = (d1 * q[1] + d3 * q[7]) / length + d2 * q[5] + d4 * q[11]
    return ((1.0 - xi) * q[3] + xi * q[9], ty, tz)


@njit(cache=True)
def section_rotation(e, xi, elem, q) -> Vec3:
    """The section's small rotation at xi, global (twist and both bending rotations)."""
    row = elem[e]
    return _to_global(row, _local_rotation(xi, row[E3_L], q))


@njit(cache=True)
def centre_velocity(e, xi, elem, qv):
    """The centre line's velocity and the section's rotation rate at (e, xi), global, from
    the element-local rates ``qv`` (the same shape functions at fixed xi)."""
    row = elem[e]
    vel, _tan, _curv = _local_curve(xi, row, qv, False)
    return _to_global(row, vel), _to_global(row, _local_rotation(xi, row[E3_L], qv))


@njit(cache=True)
def closest_point(e0, xi0, first, last, s, u, elem_nodes, elem, q):
    """Closest point to ``s`` on the deformed centre line of one tube (elements
    ``first``..``last-1``): core.guide_contact.closest_point in 3-D. Newton on the squared
    distance from (``e0``, ``xi0``), the previous step's answer, walking to a neighbour
    while xi leaves [0, 1]; Gauss-Newton where the curvature term would make it uphill.
    ``q`` (12,) receives the element-local DOF of the returned element.
    Returns (element, xi in [0, 1])."""
    e = e0
    xi = xi0
    came_from = -1
    loaded = e
    for walk in range(last - first + 1):
        row = elem[e]
        _element_dofs(row, (6 * elem_nodes[e, 0]) & INDEX_MASK,
                      (6 * elem_nodes[e, 1]) & INDEX_MASK, u, q)
        loaded = e
        length = row[E3_L]
        p = _to_axes(row, (s[0] - row[E3_X1], s[1] - row[E3_X1 + 1], s[2] - row[E3_X1 + 2]))
        if walk > 0:  # a new element: start from the projection on its chord
            xi = min(1.0, max(0.0, (p[0] - q[0]) / (length + q[6] - q[0])))
        for _it in range(8):
            pos, tan, curv = _local_curve(xi, row, q, True)
            r0 = pos[0] - p[0]
            r1 = pos[1] - p[1]
            r2 = pos[2] - p[2]
            g1 = r0 * tan[0] + r1 * tan[1] + r2 * tan[2]
            gn = tan[0] * tan[0] + tan[1] * tan[1] + tan[2] * tan[2]
            g2 = gn + r1 * curv[1] + r2 * curv[2]
            if g2 < 0.25 * gn:  # far on the concave side: Gauss-Newton keeps it downhill
                g2 = gn
            step = g1 / g2
            xi = min(1.5, max(-0.5, xi - step))  # past an end: the walk takes over
            if abs(step) < 1e-6:  # quadratic convergence: xi is now good to ~1e-12
                break
        e, xi, came_from, done = walk_to_neighbour(e, xi, came_from, first, last)
        if done:
            break
    if xi < 0.0:
        xi = 0.0
    elif xi > 1.0:
        xi = 1.0
    if loaded != e:  # the walk ran out of elements after stepping to a neighbour
        _element_dofs(elem[e], (6 * elem_nodes[e, 0]) & INDEX_MASK,
                      (6 * elem_nodes[e, 1]) & INDEX_MASK, u, q)
    return e, xi


@njit(cache=True)
def element_load(e, xi, force, moment, elem, out):
    """out (12,) <- the element-local generalised forces of a point force and moment
    (global 3-vectors) on the centre line at (e, xi): N^T, the transpose of the shape
    functions of ``_local_curve`` and ``_local_rotation`` (the same virtual work)."""
    row = elem[e]
    length = row[E3_L]
    f = _to_axes(row, force)
    m = _to_axes(row, moment)
    h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
    out[0] = (1.0 - xi) * f[0]
    out[6] = xi * f[0]
    out[3] = (1.0 - xi) * m[0]
    out[9] = xi * m[0]
    out[1] = h1 * f[1] + d1 * m[2] / length
    out[5] = length * h2 * f[1] + d2 * m[2]
    out[7] = h3 * f[1] + d3 * m[2] / length
    out[11] = length * h4 * f[1] + d4 * m[2]
    out[2] = h1 * f[2] - d1 * m[1] / length
    out[4] = -length * h2 * f[2] + d2 * m[1]
    out[8] = h3 * f[2] - d3 * m[1] / length
    out[10] = -length * h4 * f[2] + d4 * m[1]


@njit(cache=True)
def spread_load(e, xi, force, moment, elem_nodes, elem, p, fg):
    """fg += T^T N^T (force, moment): a point load at (e, xi) onto the nodal-frame loads;
    ``p`` (12,) is scratch."""
    element_load(e, xi, force, moment, elem, p)
    row = elem[e]
    n1 = 6 * elem_nodes[e, 0]
    n2 = 6 * elem_nodes[e, 1]
    _subtract_nodal(fg, n1, row, E3_T1, -p[0], -p[1], -p[2])
    _subtract_nodal(fg, n1 + 3, row, E3_T1, -p[3], -p[4], -p[5])
    _subtract_nodal(fg, n2, row, E3_T2, -p[6], -p[7], -p[8])
    _subtract_nodal(fg, n2 + 3, row, E3_T2, -p[9], -p[10], -p[11])


@njit(cache=True, inline="always")
def _local_point(xi, row, hm, q) -> Vec3:
    """``_local_curve``'s position (with the reference) from the basis ``hm`` at xi."""
    length = row[E3_L]
    h1, h2, h3, h4, _d1, _d2, _d3, _d4 = hm
    a1 = length * q[5] + length * row[E3_SY1]
    a2 = length * q[11] + length * row[E3_SY2]
    b1 = -length * q[4] + length * row[E3_SZ1]
    b2 = -length * q[10] + length * row[E3_SZ2]
    return (xi * length + (1.0 - xi) * q[0] + xi * q[6],
            h1 * q[1] + h2 * a1 + h3 * q[7] + h4 * a2,
            h1 * q[2] + h2 * b1 + h3 * q[8] + h4 * b2)


@njit(cache=True, inline="always")
def _centre_rates(xi, row, length, hm, n1, n2, uv):
    """centre_velocity of the nodal rates ``uv`` (element_dofs' transforms, then the
    velocity and rotation-rate sums of ``_local_curve`` and ``_local_rotation``) from the
    basis ``hm`` at xi, in registers."""
    h1, h2, h3, h4, d1, d2, d3, d4 = hm
    q0, q1, q2 = _to_local(row, E3_T1, uv[n1], uv[n1 + 1], uv[n1 + 2])
    q3, q4, q5 = _to_local(row, E3_T1, uv[n1 + 3], uv[n1 + 4], uv[n1 + 5])
    q6, q7, q8 = _to_local(row, E3_T2, uv[n2], uv[n2 + 1], uv[n2 + 2])
    q9, q10, q11 = _to_local(row, E3_T2, uv[n2 + 3], uv[n2 + 4], uv[n2 + 5])
    a1 = length * q5
    a2 = length * q11
    b1 = -length * q4
    b2 = -length * q10
    vel = (0.0 + (1.0 - xi) * q0 + xi * q6, h1 * q1 + h2 * a1 + h3 * q7 + h4 * a2,
           h1 * q2 + h2 * b1 + h3 * q8 + h4 * b2)
    ty = -((d1 * q2 + d3 * q8) / length - d2 * q4 - d4 * q10)
    tz = (d1 * q1 + d3 * q7) / length + d2 * q5 + d4 * q11
    return _to_global(row, vel), _to_global(row, ((1.0 - xi) * q3 + xi * q9, ty, tz))


@njit(cache=True, inline="always")
def _spread(xi, row, length, hm, n1, n2, force, moment, fg):
    """spread_load from the basis ``hm`` at xi, the element loads in registers."""
    h1, h2, h3, h4, d1, d2, d3, d4 = hm
    f = _to_axes(row, force)
    m = _to_axes(row, moment)
    _subtract_nodal(fg, n1, row, E3_T1, -((1.0 - xi) * f[0]),
                    -(h1 * f[1] + d1 * m[2] / length), -(h1 * f[2] - d1 * m[1] / length))
    _subtract_nodal(fg, n1 + 3, row, E3_T1, -((1.0 - xi) * m[0]),
                    -(-length * h2 * f[2] + d2 * m[1]), -(length * h2 * f[1] + d2 * m[2]))
    _subtract_nodal(fg, n2, row, E3_T2, -(xi * f[0]), -(h3 * f[1] + d3 * m[2] / length),
                    -(h3 * f[2] - d3 * m[1] / length))
    _subtract_nodal(fg, n2 + 3, row, E3_T2, -(xi * m[0]),
                    -(-length * h4 * f[2] + d4 * m[1]), -(length * h4 * f[1] + d4 * m[2]))


_ZERO3 = (0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def tube_contact(s, v, w, v_h, w_h, radius, e0, xi0, first, last, u, uv, uv_h, elem_nodes,
                 elem, tube_radius, a_coef, gamma_n, k_t, gamma_t, mu, friction,
                 incremental, dt, hist, q, p, fg, laws=None, k=0):
    """A sphere (centre ``s``, velocity ``v``, spin ``w``; ``v_h``, ``w_h`` the half-step
    ones that advance the spring) on one tube (elements ``first``..``last-1``, nodal
    displacements ``u``, rates ``uv`` and half-step rates ``uv_h``), searched from
    (``e0``, ``xi0``). Hertz-Tsuji normal force with ``a_coef`` (``straight_tube_hertz``),
    then core.contact3d.pair_contact3d with R_j = R_G; the reaction and its moment at the
    tube's surface go to ``fg`` (nodal-frame loads). ``q`` (12,) is scratch (``p`` is no
    longer used: the rates and loads stay in registers).

    Returns (e, xi, delta, f_n, force on the sphere, torque on the sphere, normal damping
    power, tangential damping power, sliding loss, stiffness loss); an open pair clears
    ``hist`` and returns zero forces. ``laws`` (structs.Chain1dLaws): the normal force is
    pair ``k``'s law's (core.normal_law.law_normal, its state advanced) instead of
    Hertz-Tsuji's; None compiles Hertz alone."""
    e, xi = closest_point(e0, xi0, first, last, s, u, elem_nodes, elem, q)
    row = elem[e]
    length = row[E3_L]
    # one basis at xi for the point, both rates and the load (centre_line, centre_velocity
    # and spread_load's sums, term for term: the same floats)
    hm = hermite(xi)
    g = _to_global(row, _local_point(xi, row, hm, q))
    d_vec = (s[0] - (row[E3_X1] + g[0]), s[1] - (row[E3_X1 + 1] + g[1]),
             s[2] - (row[E3_X1 + 2] + g[2]))
    d = math.sqrt(d_vec[0] * d_vec[0] + d_vec[1] * d_vec[1] + d_vec[2] * d_vec[2])
    delta = radius + tube_radius - d
    if delta <= 0.0:
        clear_history3d(hist)
        return e, xi, delta, 0.0, _ZERO3, _ZERO3, 0.0, 0.0, 0.0, 0.0
    n = (d_vec[0] / d, d_vec[1] / d, d_vec[2] / d)
    n1 = (6 * elem_nodes[e, 0]) & INDEX_MASK  # non-negative: no wrap-around code
    n2 = (6 * elem_nodes[e, 1]) & INDEX_MASK
    cv, rate = _centre_rates(xi, row, length, hm, n1, n2, uv)
    if friction and mu > 0.0:  # the half-step rates advance the spring only
        cv_h, rate_h = _centre_rates(xi, row, length, hm, n1, n2, uv_h)
    else:
        cv_h, rate_h = cv, rate
    dv = (v[0] - cv[0], v[1] - cv[1], v[2] - cv[2])
    ddot = -(dv[0] * n[0] + dv[1] * n[1] + dv[2] * n[2])
    if laws is None:
        fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
    else:
        fn, fel = law_normal(laws, k, delta, ddot)
    # the tube is body j: its spin is the section's rotation rate, its lever R_G
    wa = (radius * w[0] + tube_radius * rate[0], radius * w[1] + tube_radius * rate[1],
          radius * w[2] + tube_radius * rate[2])
    wb = (radius * w_h[0] + tube_radius * rate_h[0], radius * w_h[1] + tube_radius * rate_h[1],
          radius * w_h[2] + tube_radius * rate_h[2])
    force, _f_t, torque_i, torque_j, p_n, p_t, slide, stiff = pair_contact3d(
        delta, ddot, fn, fel, n, dv, wa,
        (v_h[0] - cv_h[0], v_h[1] - cv_h[1], v_h[2] - cv_h[2]), wb, dt, radius, tube_radius,
        k_t, gamma_t, mu, friction, incremental, hist)
    # torque_j = (R_G n) x (-f_t): the reaction's moment about the centre line at c
    _spread(xi, row, length, hm, n1, n2, (-force[0], -force[1], -force[2]), torque_j, fg)
    return e, xi, delta, fn, force, torque_i, p_n, p_t, slide, stiff


@njit(cache=True)
def holder_crossing(pos, search_e, search_xi, sides, u, elem_nodes, elem, q):
    """(m, bead, side): how far a bead's centre has passed the line joining the centre lines
    of the two tubes of a side (``sides``: row j the two tube indices of side j), the
    largest over beads and sides: negative while every bead is inside the holder (a
    centred bead of the square holder at about -(R + R_G + clearance) cos theta), positive
    once one has passed between a side's tubes, which then push it out. Measured in the
    cross-section through each bead's closest points on its tubes (the last search's
    ``search_e``, ``search_xi``; pair k = bead x T + tube), outwards from the centre of all
    of them. ``q`` (12,) is scratch."""
    nt = search_e.shape[0] // pos.shape[0]
    worst, worst_bead, worst_side = -math.inf, -1, -1
    for i in range(pos.shape[0]):
        ox = oy = oz = 0.0
        for t in range(nt):
            k = i * nt + t
            element_dofs(search_e[k], u, elem_nodes, elem, q)
            c = centre_line(search_e[k], search_xi[k], elem, q)[0]
            ox += c[0] / nt
            oy += c[1] / nt
            oz += c[2] / nt
        for j in range(sides.shape[0]):
            k1 = i * nt + sides[j, 0]
            k2 = i * nt + sides[j, 1]
            element_dofs(search_e[k1], u, elem_nodes, elem, q)
            a = centre_line(search_e[k1], search_xi[k1], elem, q)[0]
            element_dofs(search_e[k2], u, elem_nodes, elem, q)
            b = centre_line(search_e[k2], search_xi[k2], elem, q)[0]
            cx, cy, cz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
            mx, my, mz = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])
            # the outward normal: from the centre to the chord's midpoint, less its part
            # along the chord
            nx, ny, nz = mx - ox, my - oy, mz - oz
            cc = cx * cx + cy * cy + cz * cz
            if cc > 0.0:
                f = (nx * cx + ny * cy + nz * cz) / cc
                nx, ny, nz = nx - f * cx, ny - f * cy, nz - f * cz
            norm = math.sqrt(nx * nx + ny * ny + nz * nz)
            if norm == 0.0:
                continue
            m = ((pos[i, 0] - mx) * nx + (pos[i, 1] - my) * ny + (pos[i, 2] - mz) * nz) / norm
            if m > worst:
                worst, worst_bead, worst_side = m, i, j
    return worst, worst_bead, worst_side
