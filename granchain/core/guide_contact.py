"""Bead-guide contact geometry on the Hermite centre line of a guide (docs/model.md section 3).

The guide's centre line inside element e is x = xi L + (1 - xi) u1 + xi u2 (linear axial) and
y = H1 w1 + H2 L t1 + H3 w2 + H4 L t2 (Hermite lateral) in the element's axes, where the
slopes t include the stress-free reference slopes (``beam.E_SL1``, ``beam.E_SL2``): rigid
guides are the same curve with zero displacement. A bead's contact point is the closest
point of that curve (a local Newton search, warm-started from the previous step), and the
reaction goes back to the element's nodes through the same shape functions (so the load is
work-consistent with the contact's geometry).
"""

from __future__ import annotations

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
    subtract_local,
)

__all__ = ["closest_point", "curve_position", "curve_velocity", "spread_point_load"]


@njit(cache=True, inline="always")
def walk_to_neighbour(e, xi, came_from, first, last):
    """After Newton on element ``e`` (of ``first``..``last-1``) left xi outside [0, 1]: the
    neighbour to search next, or done. At a kink where both neighbours point at their
    shared node (the walk would go back to ``came_from``) the answer is that node; past the
    guide's end, or inside [0, 1], done as it stands. Returns (element, xi, came_from,
    done); the closest-point searches of core.guide_contact and core.tube_contact share it."""
    if xi < 0.0 and e > first:
        if came_from == e - 1:
            return e, 0.0, came_from, True
        return e - 1, xi, e, False
    if xi > 1.0 and e < last - 1:
        if came_from == e + 1:
            return e, 1.0, came_from, True
        return e + 1, xi, e, False
    return e, xi, came_from, True


@njit(cache=True, inline="always")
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
        e, xi, came_from, done = walk_to_neighbour(e, xi, came_from, first, last)
        if done:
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
def curve_position(e, xi, elem, q):
    """Global position of the guide centre line at (e, xi), element-local DOF ``q``."""
    return _element_point(e, xi, elem, elem[e, E_X1], elem[e, E_Y1], xi * elem[e, E_L], q[0],
                          q[1], elem[e, E_SL1] + q[2], q[3], q[4], elem[e, E_SL2] + q[5])


@njit(cache=True, inline="always")
def curve_velocity(e, xi, elem, qv):
    """Global velocity and rotation rate of the centre line at (e, xi), local rates ``qv``."""
    vx, vy = _element_point(e, xi, elem, 0.0, 0.0, 0.0, qv[0], qv[1], qv[2], qv[3], qv[4],
                            qv[5])
    _h1, _h2, _h3, _h4, d1, d2, d3, d4 = hermite(xi)
    rate = (d1 * qv[1] + d3 * qv[4]) / elem[e, E_L] + d2 * qv[2] + d4 * qv[5]
    return vx, vy, rate


@njit(cache=True, inline="always")
def spread_point_load(e, xi, fx, fy, m, elem_nodes, elem, fg):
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
