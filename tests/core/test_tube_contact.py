"""The bead-tube contact in 3-D on a deformed core.beam3d tube (docs/model.md section 15.5;
issue 26 item 1): the closest point against a dense search, the forces against the
potential's gradient and the surface point's virtual work, the reduction to
core.guide_contact's 2-D contact, and rotation invariance. Unit-free scenes."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from granchain.core import beam, beam3d, dem2d, guide_contact
from granchain.core.by_contact import SPLIT_BEAD_GUIDE
from granchain.core.contact import hertz_normal
from granchain.core.contact3d import HISTORY3_COLUMNS
from granchain.core.structs import POWER_ALL_ENTRIES, TANGENTIAL_COLUMNS
from granchain.core.tube_contact import (
    centre_line,
    centre_velocity,
    closest_point,
    element_dofs,
    straight_tube_hertz,
    tube_contact,
)

R, RG = 0.3, 0.2  # bead and tube radii
A_COEF = 2.0  # Hertz coefficient (any: unit-free)
SECTION = beam3d.circular_section(1e-2, 1e-5)


def _tube(axis, reference=None, start=(0.0, 0.0, 0.0), elements=3, length=1.2,
          nodal_frames=False, section=SECTION, density=1.0) -> beam3d.Tube:
    return beam3d.build_tube(np.asarray(start, float), np.asarray(axis, float), length,
                             elements, 1.0, 0.3, section, density, reference=reference,
                             nodal_frames=nodal_frames)


def _random_dofs(tube, rng, amp=0.01, rot=0.03):
    u = rng.normal(size=tube.n_dof)
    scale = np.tile([amp] * 3 + [rot] * 3, tube.nodes.shape[0])
    return u * scale


def _np_curve(tube, e, xi, u):
    """Independent numpy centre line of element e: position, d/dxi and the section's
    rotation (global), from the tube's axes and nodal frames (not the element table)."""
    n1, n2 = tube.elem_nodes[e]
    r = tube.axes
    q = np.concatenate([r @ tube.node_frames[n].T @ u[6 * n + 3 * k:6 * n + 3 * k + 3]
                        for n in (n1, n2) for k in (0, 1)])
    length = float(np.linalg.norm(tube.nodes[n2] - tube.nodes[n1]))
    h = np.array([1 - 3 * xi**2 + 2 * xi**3, xi - 2 * xi**2 + xi**3, 3 * xi**2 - 2 * xi**3,
                  xi**3 - xi**2])
    dh = np.array([6 * xi**2 - 6 * xi, 1 - 4 * xi + 3 * xi**2, 6 * xi - 6 * xi**2,
                   3 * xi**2 - 2 * xi])
    yv = np.array([q[1], length * q[5], q[7], length * q[11]])
    zv = np.array([q[2], -length * q[4], q[8], -length * q[10]])
    local = np.array([xi * length + (1 - xi) * q[0] + xi * q[6], h @ yv, h @ zv])
    dlocal = np.array([length + q[6] - q[0], dh @ yv, dh @ zv])
    rot = np.array([(1 - xi) * q[3] + xi * q[9], -(dh @ zv) / length, (dh @ yv) / length])
    return tube.nodes[n1] + r.T @ local, r.T @ dlocal, r.T @ rot


def _contact(tube, s, u, e0=0, xi0=0.5, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), uv=None,
             friction=False, mu=0.5, k_t=50.0, dt=1e-3):
    """tube_contact on one fresh contact; returns its results and the nodal loads."""
    n_el = tube.elem_nodes.shape[0]
    uv = np.zeros(tube.n_dof) if uv is None else uv
    fg = np.zeros(tube.n_dof)
    hist = np.zeros(HISTORY3_COLUMNS)
    out = tube_contact(tuple(s), tuple(v), tuple(w), tuple(v), tuple(w), R, e0, xi0, 0, n_el,
                       u, uv, uv, tube.elem_nodes, tube.elem, RG, A_COEF, 0.0, k_t, 0.0, mu,
                       friction, True, dt, hist, np.zeros(12), np.zeros(12), fg)
    return out, fg


def _near_point(tube, arc, offset_dir, distance):
    """A point ``distance`` from the reference axis at arc length ``arc``, across it."""
    ax = tube.axes[0]
    d = np.asarray(offset_dir, float)
    d = d - ax * (d @ ax)
    return tube.nodes[0] + arc * ax + distance * d / np.linalg.norm(d)


def test_closest_point_equals_a_dense_search_and_the_warm_start_walks_the_tube():
    """issue 26 item 1: on a deformed skew tube (4 elements, random small DOF, global DOF
    inside) the Newton search from the far end's element equals a dense search over every
    element refined by a root find of (c - s).c' = 0, to 1e-10 in xi, same element."""
    rng = np.random.default_rng(26)
    tube = _tube((0.3, 1.0, -0.4), elements=4)
    u = _random_dofs(tube, rng)
    n_el = 4
    q = np.zeros(12)
    grid = np.linspace(0.0, 1.0, 401)
    walked = 0
    for trial in range(8):
        target = trial % n_el
        arc = (target + rng.uniform(0.25, 0.75)) * 0.3
        s = _near_point(tube, arc, rng.normal(size=3), rng.uniform(0.3, 0.6))
        e0 = n_el - 1 if target < 2 else 0
        e, xi = closest_point(e0, rng.uniform(0, 1), 0, n_el, s, u, tube.elem_nodes,
                              tube.elem, q)
        walked += e != e0
        best = min((float(np.sum((_np_curve(tube, k, x, u)[0] - s) ** 2)), k, x)
                   for k in range(n_el) for x in grid)
        _d2, k, x = best

        def g(t, k=k, s=s):
            c, dc, _rot = _np_curve(tube, k, t, u)
            return float((c - s) @ dc)

        lo, hi = max(0.0, x - 1 / 400), min(1.0, x + 1 / 400)
        ref = brentq(g, lo, hi, xtol=1e-15, rtol=1e-15)
        assert e == k
        assert abs(xi - ref) < 1e-10
        pos = centre_line(e, xi, tube.elem, q)[0]
        assert np.allclose(pos, _np_curve(tube, e, xi, u)[0], rtol=0, atol=1e-14)
    assert walked == 8  # every search crossed element ends to get there


def _potential(tube, s, u):
    q = np.zeros(12)
    e, xi = closest_point(1, 0.5, 0, tube.elem_nodes.shape[0], s, u, tube.elem_nodes,
                          tube.elem, q)
    c = np.array(centre_line(e, xi, tube.elem, q)[0])
    delta = R + RG - float(np.linalg.norm(s - c))
    return 0.4 * A_COEF * max(delta, 0.0) ** 2.5


def test_the_forces_are_minus_the_gradient_of_the_hertz_potential():
    """issue 26 item 1: elastic Hertz, tangential off: the force on the sphere and the
    generalised forces on the 12 DOF of the loaded element (both nodes' frames global: T
    is the element's rotation) are minus the gradient of (2/5) A delta^(5/2) with respect to
    the sphere centre and those DOF, by central differences, to 1e-6 relative; every other
    DOF gets nothing."""
    rng = np.random.default_rng(7)
    tube = _tube((0.2, 0.1, 1.0), elements=3)
    u = _random_dofs(tube, rng)
    s = _near_point(tube, 0.55, (1.0, 0.3, 0.0), R + RG - 0.02)
    out, fg = _contact(tube, s, u, e0=1)
    e, xi, delta, fn, force = out[0], out[1], out[2], out[3], np.array(out[4])
    assert e == 1 and 0.1 < xi < 0.9 and delta > 0.0
    h = 1e-6
    grad_s = np.array([(_potential(tube, s + h * d, u) - _potential(tube, s - h * d, u))
                       / (2 * h) for d in np.eye(3)])
    assert np.abs(-grad_s - force).max() <= 1e-6 * np.abs(force).max()
    dofs = np.arange(6, 18)  # element 1: nodes 1 and 2
    grad_u = np.zeros(12)
    for j, k in enumerate(dofs):
        du = np.zeros(tube.n_dof)
        du[k] = h
        grad_u[j] = (_potential(tube, s, u + du) - _potential(tube, s, u - du)) / (2 * h)
    assert np.abs(-grad_u - fg[dofs]).max() <= 1e-6 * np.abs(fg[dofs]).max()
    assert np.abs(fg[dofs[3:6]]).max() > 1e-3 * fn  # the bending rotations are loaded
    rest = np.setdiff1d(np.arange(tube.n_dof), dofs)
    assert np.all(fg[rest] == 0.0)


def test_a_tangential_force_at_the_surface_does_the_work_of_the_nodal_loads():
    """issue 26 item 1: with friction on (a sliding sphere spinning about a skew axis) the
    reaction -F acts at the tube's surface point c + R_G n; for random virtual DOF du the
    nodal loads' work fg.du equals -F . (dc + dtheta x R_G n), dc and dtheta from an
    independent numpy evaluation of the shape functions, to 1e-12; the twist DOF carry the
    moment's axial part."""
    rng = np.random.default_rng(11)
    tube = _tube((0.2, 0.1, 1.0), elements=3)
    u = _random_dofs(tube, rng)
    uv = _random_dofs(tube, rng, amp=0.5, rot=1.0)
    ax = tube.axes[0]
    s = _near_point(tube, 0.55, (1.0, 0.3, 0.0), R + RG - 0.02)
    # sliding round the tube (the moment's twist) and along it, with spin
    v = 0.7 * np.cross(ax, s - tube.nodes[0]) + 0.4 * ax
    out, fg = _contact(tube, s, u, e0=1, v=v, w=(0.3, -1.1, 0.8), uv=uv, friction=True)
    e, xi, fn, force = out[0], out[1], out[3], np.array(out[4])
    c = _np_curve(tube, e, xi, u)[0]
    n = (s - c) / np.linalg.norm(s - c)
    f_t = force - fn * n
    assert np.linalg.norm(f_t) > 0.05 * fn  # a real tangential force
    for _ in range(5):
        du = rng.normal(size=tube.n_dof)
        c1, _d, rot1 = _np_curve(tube, e, xi, u + du)
        dc = c1 - c  # the centre line is affine in the DOF at fixed xi
        dtheta = _np_curve(tube, e, xi, du)[2]
        work = -force @ (dc + np.cross(dtheta, RG * n))
        assert abs(fg @ du - work) <= 1e-12 * np.abs(fg).sum() * np.abs(du).max()
    # the moment's part along the tube is the twist's load: theta_x's shape functions sum
    # to 1, so the two nodes' moments along the axis add up to it (global frames inside)
    axial_moment = ax @ np.cross(RG * n, -force)
    assert abs(ax @ (fg[9:12] + fg[15:18]) - axial_moment) <= 1e-12 * abs(axial_moment)
    assert abs(axial_moment) > 0.1 * RG * fn


def test_in_the_bending_plane_it_is_the_2d_guide_contact():
    """issue 26 item 1: a tube in the plane z = 0 (element y in the plane, z = e_z) with its
    DOF restricted to (u, v, theta_z) and a sphere in the plane: the element and xi of
    core.guide_contact.closest_point, its contact point and rates (curve_velocity), the
    overlap, normal, f_n, and the force and torque of dem2d's _pair_contact on the bead,
    and the nodal loads of spread_point_load (the reaction and the moment -R_G f_t, as
    dem2d_forces spreads them) equal the 3-D ones to round-off, for the same Hertz A and
    tangential law; every out-of-plane load is exactly 0."""
    rng = np.random.default_rng(3)
    beta = 0.7
    ax = np.array([math.cos(beta), math.sin(beta), 0.0])
    n_el, length = 3, 1.2
    nodes2 = np.linspace(0.0, length, n_el + 1)[:, None] * ax[None, :2] + [0.1, -0.2]
    frame = beam.build_frame([(nodes2, np.full(n_el + 1, beta))], 1.0, 1e-2, 1e-5, 1.0)
    tube = _tube(ax, reference=(-ax[1], ax[0], 0.0), start=(0.1, -0.2, 0.0), elements=n_el,
                 length=length, nodal_frames=True)
    u2 = rng.normal(size=3 * (n_el + 1)) * np.tile([0.01, 0.01, 0.03], n_el + 1)
    uv2 = rng.normal(size=3 * (n_el + 1)) * np.tile([0.5, 0.5, 1.0], n_el + 1)
    u3 = np.zeros(tube.n_dof)
    uv3 = np.zeros(tube.n_dof)
    for a, b in ((0, 0), (1, 1), (2, 5)):  # (axial, lateral, rotation) -> (u, v, theta_z)
        u3[b::6] = u2[a::3]
        uv3[b::6] = uv2[a::3]
    normal2 = np.array([-ax[1], ax[0], 0.0])
    for arc, side, v in ((0.5, 1.0, (0.3, -0.4, 0.0)), (0.95, -1.0, (-0.2, 0.6, 0.0))):
        s = np.array([0.1, -0.2, 0.0]) + arc * ax + side * (R + RG - 0.015) * normal2
        out, fg3 = _contact(tube, s, u3, e0=0, xi0=0.2, v=v, w=(0.0, 0.0, 2.0), uv=uv3,
                            friction=True)
        e, xi, delta, fn, force = out[0], out[1], out[2], out[3], np.array(out[4])
        q6 = np.zeros(6)
        e2, xi2 = guide_contact.closest_point(0, 0.2, 0, n_el, s[0], s[1], u2, True,
                                              frame.elem_nodes, frame.elem, q6)
        assert e == e2 and abs(xi - xi2) < 1e-13
        cx, cy = guide_contact.curve_position(e2, xi2, frame.elem, q6)
        q = np.zeros(12)
        element_dofs(e, u3, tube.elem_nodes, tube.elem, q)
        c = np.array(centre_line(e, xi, tube.elem, q)[0])
        assert np.abs(c - [cx, cy, 0.0]).max() < 1e-14
        d2 = math.hypot(s[0] - cx, s[1] - cy)
        assert abs(delta - (R + RG - d2)) < 1e-14
        n = np.array([(s[0] - cx) / d2, (s[1] - cy) / d2, 0.0])
        qv6 = np.zeros(6)
        beam.element_local_dofs(e2, uv2, frame.elem_nodes, frame.elem, qv6)
        cvx, cvy, rate = guide_contact.curve_velocity(e2, xi2, frame.elem, qv6)
        element_dofs(e, uv3, tube.elem_nodes, tube.elem, q)
        cv, rot = centre_velocity(e, xi, tube.elem, q)
        assert np.abs(np.array(cv) - [cvx, cvy, 0.0]).max() < 1e-14
        assert np.abs(np.array(rot) - [0.0, 0.0, rate]).max() < 1e-14
        # dem2d's bead-guide contact (tube_cos 1): its normal force and _pair_contact
        rvx, rvy = v[0] - cvx, v[1] - cvy
        ddot = dem2d._closing_rate(rvx, rvy, n[0], n[1])
        fn2, fel2 = hertz_normal(R + RG - d2, ddot, A_COEF, 0.0)
        assert abs(fn - fn2) <= 1e-14 * fn
        spin = R * 2.0 + RG * rate
        tan = np.zeros((1, TANGENTIAL_COLUMNS))
        fb, tb, pw = np.zeros((1, 2)), np.zeros(1), np.zeros(POWER_ALL_ENTRIES)
        _fn, fx, fy, ft = dem2d._pair_contact(
            0, R + RG - d2, ddot, fn2, fel2, n[0], n[1], rvx, rvy, spin, rvx, rvy, spin, 1e-3,
            R, 50.0, 0.0, 0.5, True, True, tan, 0, fb, tb, pw, SPLIT_BEAD_GUIDE)
        assert np.abs(force - [fx, fy, 0.0]).max() <= 1e-14 * fn and abs(ft) > 0.05 * fn
        assert abs(out[5][2] - tb[0]) <= 1e-14 * R * fn  # the torque on the bead
        fg2 = np.zeros(3 * (n_el + 1))
        guide_contact.spread_point_load(e2, xi2, -fx, -fy, -RG * ft, frame.elem_nodes,
                                        frame.elem, fg2)
        scale = np.abs(fg2).max()
        for a, b in ((0, 0), (1, 1), (2, 5)):
            assert np.abs(fg3[b::6] - fg2[a::3]).max() <= 1e-14 * scale
        assert np.all(fg3[2::6] == 0.0) and np.all(fg3[3::6] == 0.0)
        assert np.all(fg3[4::6] == 0.0) and force[2] == 0.0


def test_the_rotated_scene_gives_the_rotated_contact():
    """issue 26 item 1: a skew tube with random DOF (nodal frames: the DOF are in the
    tube's axes) and a sliding, spinning sphere, and the same scene turned by a random
    rotation Q: the same element, xi, overlap and f_n, Q times the force and torque on the
    sphere, and the same nodal loads, to 1e-12 (the sphere slides: |torque| = mu f_n R)."""
    rng = np.random.default_rng(5)
    a, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = a * np.sign(np.linalg.det(a))
    axis, ref, start = np.array([0.2, 1.0, 0.3]), np.array([1.0, 0.0, 0.2]), np.ones(3)
    tube = _tube(axis, ref, start, nodal_frames=True)
    turned = _tube(rot @ axis, rot @ ref, rot @ start, nodal_frames=True)
    u = _random_dofs(tube, rng)
    uv = _random_dofs(tube, rng, amp=0.5, rot=1.0)
    s = _near_point(tube, 0.7, (1.0, -0.5, 0.2), R + RG - 0.02)
    v, w = np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.4, -0.7])
    out, fg = _contact(tube, s, u, v=v, w=w, uv=uv, friction=True)
    out_q, fg_q = _contact(turned, rot @ s, u, v=rot @ v, w=rot @ w, uv=uv, friction=True)
    assert out[0] == out_q[0] and abs(out[1] - out_q[1]) < 1e-12
    assert abs(out[2] - out_q[2]) < 1e-12 * out[2] and abs(out[3] - out_q[3]) < 1e-12 * out[3]
    for k in (4, 5):
        assert np.abs(rot @ np.array(out[k]) - np.array(out_q[k])).max() < 1e-12 * out[3]
    assert np.abs(fg - fg_q).max() < 1e-12 * np.abs(fg).max()
    assert abs(np.linalg.norm(out[5]) - 0.5 * R * out[3]) < 1e-12 * out[3]  # sliding: mu f_n


def test_the_straight_tube_hertz_coefficient_is_johnsons_ellipse():
    """issue 26 item 1: the straight tube's A = (4/3) E* sqrt(R_eq), R_eq the exact
    ellipse's: 0.654625 R for the paper's bead (R 9.53 mm on R_G 6.35 mm, section 15.1)."""
    e_star = 0.582e9
    a = straight_tube_hertz(9.53e-3, 6.35e-3, e_star)
    assert abs((3 * a / (4 * e_star)) ** 2 / 9.53e-3 - 0.654625) < 5e-7


def test_at_a_kink_the_search_stops_on_the_node_and_beyond_an_end_on_the_end_point():
    """issue 26 item 1: two straight elements meeting at an angle (a polygon tube, DOF at
    rest): a centre on the outside of the kink, where both elements point at their shared
    node, gets the node (from either side's element); a centre beyond the tube's end gets
    the end point (xi = 1 on the last element) and the overlap R + R_G - |s - end|."""
    a = _tube((0.0, 1.0, 0.0), start=(0.0, 0.0, 0.0), elements=1, length=0.5,
              nodal_frames=True)
    b = _tube((0.6, 0.8, 0.0), start=(0.0, 0.5, 0.0), elements=1, length=0.5,
              nodal_frames=True)
    elem = np.vstack([a.elem, b.elem])
    elem_nodes = np.array([[0, 1], [1, 2]], dtype=np.int64)
    u = np.zeros(18)
    q = np.zeros(12)
    node = np.array([0.0, 0.5, 0.0])
    outside = node + 0.45 * np.array([-0.949, 0.316, 0.0])  # between the two normals
    for e0, xi0 in ((0, 0.2), (1, 0.8)):
        e, xi = closest_point(e0, xi0, 0, 2, outside, u, elem_nodes, elem, q)
        pos = np.array(centre_line(e, xi, elem, q)[0])
        assert np.abs(pos - node).max() < 1e-15
    end = np.array([0.3, 0.9, 0.0])
    beyond = end + 0.48 * np.array([0.6, 0.8, 0.0]) + 0.01 * np.array([0.0, 0.0, 1.0])
    fg = np.zeros(18)
    out = tube_contact(tuple(beyond), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, R, 0,
                       0.5, 0, 2, u, u, u, elem_nodes, elem, RG, A_COEF, 0.0, 50.0, 0.0, 0.5,
                       False, True, 1e-3, np.zeros(HISTORY3_COLUMNS), np.zeros(12),
                       np.zeros(12), fg)
    assert out[0] == 1 and out[1] == 1.0
    assert abs(out[2] - (R + RG - np.linalg.norm(beyond - end))) < 1e-15
    # all of it on the end node (its DOF in the element's axes: nodal frames), no moment
    assert np.abs(fg[:12]).max() == 0.0 and np.abs(fg[15:]).max() == 0.0
    assert np.abs(fg[12:15] + b.axes @ np.array(out[4])).max() < 1e-15


def _bounce_energy_error(dt: float) -> tuple[float, float]:
    """A bead (mass 0.01) thrown obliquely at a clamped-clamped skew tube (4 elements, HRZ
    mass, nodal frames: a diagonal M), elastic Hertz, no friction, velocity Verlet with
    beam3d.internal_force: the largest relative deviation of the total energy over the
    bounce and the tube's share of the energy at the end."""
    # EI and rho A 100 times SECTION's: the same frequencies, the tube's bend under the
    # bead far from concentric with it (a bend radius near R + R_G makes the distance flat
    # along the tube, where the search's Gauss-Newton fallback may stop short; section 15.5)
    tube = _tube((0.3, 1.0, -0.4), reference=(1.0, 0.0, 0.0), elements=4, length=1.0,
                 nodal_frames=True, section=beam3d.circular_section(1e-2, 1e-3),
                 density=100.0)
    free = np.ones(tube.n_dof, dtype=bool)
    free[:6] = free[-6:] = False
    inv_m = np.where(free, 1.0 / np.where(free, tube.mass.diagonal(), 1.0), 0.0)
    mass = 0.01
    ax, across = tube.axes[0], tube.axes[1] + 0.5 * tube.axes[2]
    across /= np.linalg.norm(across)
    s = _near_point(tube, 0.45, across, R + RG + 0.01)
    v = -0.05 * across + 0.02 * ax
    u = np.zeros(tube.n_dof)
    uv = np.zeros(tube.n_dof)

    def forces(s, u):
        fg = np.zeros(tube.n_dof)
        out = tube_contact(tuple(s), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, R, 1,
                           0.5, 0, 4, u, uv, uv, tube.elem_nodes, tube.elem, RG, A_COEF, 0.0,
                           0.0, 0.0, 0.0, False, True, dt, np.zeros(HISTORY3_COLUMNS),
                           np.zeros(12), np.zeros(12), fg)
        beam3d.internal_force(u, tube.elem_nodes, tube.elem, fg)
        return np.array(out[4]), fg, 0.4 * A_COEF * max(out[2], 0.0) ** 2.5

    def energy(s, v, u, uv, contact):
        tube_e = 0.5 * uv @ (tube.mass @ uv) + 0.5 * u @ (tube.stiffness @ u)
        return 0.5 * mass * v @ v + contact + tube_e, tube_e

    fb, fg, contact = forces(s, u)
    e0 = energy(s, v, u, uv, contact)[0]
    worst = 0.0
    for _ in range(int(round(2.5 / dt))):
        v = v + 0.5 * dt * fb / mass
        uv = uv + 0.5 * dt * inv_m * fg
        s = s + dt * v
        u = u + dt * uv
        fb, fg, contact = forces(s, u)
        v = v + 0.5 * dt * fb / mass
        uv = uv + 0.5 * dt * inv_m * fg
        total, tube_e = energy(s, v, u, uv, contact)
        worst = max(worst, abs(total - e0) / e0)
    assert contact == 0.0  # the bead has left the tube
    return worst, tube_e / e0


def test_a_bead_bouncing_off_a_flexible_tube_keeps_the_energy_to_second_order():
    """issue 26 item 1: with beam3d's own stiffness and HRZ mass, a bead's oblique bounce on a
    clamped-clamped skew tube (elastic Hertz, no friction) keeps the total energy to the
    integrator's order: the largest deviation over the bounce falls by 4 (3.5-4.5) as dt
    halves and stays below 1e-3, and the tube keeps a share of it (the coupling acts)."""
    coarse, tube_share = _bounce_energy_error(0.004)
    fine, _ = _bounce_energy_error(0.002)
    assert coarse < 1e-3 and 3.5 < coarse / fine < 4.5
    assert tube_share > 0.01
