"""The curved reference of a 3-D tube (core.beam3d.build_curved_tube / geometry3d.tube_from_line and
core.tube_contact on it; docs/model.md section 15.6): the 3-D twin of section 4.2's curved
Hermite reference, on geometry3d's holder tubes."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar

from granchain import geometry, geometry3d
from granchain.core import beam, beam3d, guide_contact
from granchain.core.contact import hertz_normal
from granchain.core.contact3d import HISTORY3_COLUMNS, pair_contact3d
from granchain.core.tube_contact import (
    centre_line,
    centre_velocity,
    closest_point,
    element_dofs,
    spread_load,
    tube_contact,
)

R, R_G = 9.53e-3, 6.35e-3  # the paper's bead and PTFE rod (configs/paper.yaml)
N, DELTA = 21, 40.5e-3
SQUARE = math.radians(45.0)
E, NU, RHO = 0.5e9, 0.46, 2200.0  # any: the tests compare geometry and linear algebra
AREA, SECOND = math.pi * R_G**2, math.pi * R_G**4 / 4.0
SECTION = beam3d.circular_section(AREA, SECOND)
A_COEF = 1e9  # Hertz coefficient (any)


def _holder(elements: int, per_side: int = 2) -> geometry3d.Holder3D:
    return geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, elements, per_side,
                                   SQUARE if per_side == 2 else 0.0)


def _tube(line: geometry3d.TubeLine, **kw) -> beam3d.Tube:
    return geometry3d.tube_from_line(line, E, NU, SECTION, RHO, **kw)


def _chord(tube: beam3d.Tube) -> np.ndarray:
    """The element table with the reference slopes zeroed: the straight-chord tube."""
    elem = tube.elem.copy()
    elem[:, beam3d.E3_SY1:beam3d.E3_SZ2 + 1] = 0.0
    return elem


def _exact_distance(holder: geometry3d.Holder3D, k: int, p: np.ndarray) -> float:
    """Distance from ``p`` to tube k's exact reference axis (geometry3d.tube_point)."""
    s0 = p[1] - holder.bottom
    res = minimize_scalar(lambda t: float(np.linalg.norm(holder.tube_point(k, t) - p)),
                          bounds=(s0 - 0.01, s0 + 0.01), method="bounded",
                          options={"xatol": 1e-13})
    # the part of p - c across the axis' tangent: Brent's parameter error (~1e-9 m, its
    # relative tolerance) enters only at second order, not as the distance itself
    h = 1e-6
    tan = holder.tube_point(k, res.x + h) - holder.tube_point(k, res.x - h)
    tan /= np.linalg.norm(tan)
    r = p - holder.tube_point(k, res.x)
    return float(np.linalg.norm(r - (r @ tan) * tan))


def _rigid_dofs(tube: beam3d.Tube, a: np.ndarray, w: np.ndarray, x0: np.ndarray
                ) -> np.ndarray:
    """Nodal-frame DOF of the small rigid motion a + w x (x - x0), rotation w."""
    u = np.zeros(tube.n_dof)
    for n, (x, q) in enumerate(zip(tube.nodes, tube.node_frames, strict=True)):
        u[6 * n:6 * n + 3] = q @ (a + np.cross(w, x - x0))
        u[6 * n + 3:6 * n + 6] = q @ w
    return u


def test_in_the_bending_plane_the_curved_tube_is_dem_fes_curved_guide():
    """issue 26 item 1: geometry3d's in-plane tubes (tubes_per_side 1) of the paper's sine
    at 40.5 mm as curved 3-D tubes, with in-plane DOF only (u, v, theta_z <- axial,
    lateral, rotation; the right tube's y and z axes are -n and -e_z): the reference centre
    line, the deformed one, the closest points of bead centres, the nodal loads of a point
    force and moment, and the internal force equal core.beam.build_frame's curved guides
    (dem-fe's, on geometry.build_geometry's nodes and angles) with core.guide_contact, to
    round-off; nothing leaves the plane."""
    elements = 12
    holder = _holder(elements, per_side=1)
    flat = geometry.build_geometry("sine", DELTA, N, R, R_G, 0.0, elements)
    frame = beam.build_frame(flat.guides, E, AREA, SECOND, RHO)
    rng = np.random.default_rng(7)
    n_nodes = elements + 1
    for k, sign in ((0, 1.0), (1, -1.0)):  # left: y = n, z = e_z; right: y = -n, z = -e_z
        tube = _tube(holder.tubes[k])
        base = k * n_nodes
        u2 = np.zeros(3 * 2 * n_nodes)
        u2[3 * base:3 * (base + n_nodes)] = rng.normal(size=3 * n_nodes) * np.tile(
            [1e-4, 1e-3, 1e-2], n_nodes)
        u3 = np.zeros(tube.n_dof)
        for a, b, f in ((0, 0, 1.0), (1, 1, sign), (2, 5, sign)):
            u3[b::6] = f * u2[3 * base + a:3 * (base + n_nodes):3]
        q6, q12, zero6, zero12 = np.zeros(6), np.zeros(12), np.zeros(6), np.zeros(12)
        scale = float(np.abs(tube.nodes).max())
        for e in range(elements):
            e2 = k * elements + e
            beam.element_local_dofs(e2, u2, frame.elem_nodes, frame.elem, q6)
            element_dofs(e, u3, tube.elem_nodes, tube.elem, q12)
            for xi in (0.0, 0.3, 0.71, 1.0):
                for a2, a3 in ((zero6, zero12), (q6, q12)):
                    c2 = guide_contact.curve_position(e2, xi, frame.elem, a2)
                    c3 = centre_line(e, xi, tube.elem, a3)[0]
                    assert np.abs(np.array(c3) - [*c2, 0.0]).max() < 1e-15 * scale * 4
        first, last = frame.guide_elems[k]
        fg3 = np.zeros(tube.n_dof)
        fg2 = np.zeros(frame.n_dof)
        for i, bead in enumerate(holder.beads[2:-2:3]):
            s = bead + [sign * -2e-4, 1e-3, 0.0]
            e2, xi2 = guide_contact.closest_point(first + 1, 0.5, first, last, s[0], s[1], u2,
                                                  True, frame.elem_nodes, frame.elem, q6)
            e3, xi3 = closest_point(1, 0.5, 0, elements, s, u3, tube.elem_nodes, tube.elem,
                                    q12)
            assert e3 == e2 - first and abs(xi3 - xi2) < 1e-12
            force = np.array([0.3 + i, -1.1, 0.0])
            moment = 0.02 * (i - 2)
            guide_contact.spread_point_load(e2, xi2, force[0], force[1], moment,
                                            frame.elem_nodes, frame.elem, fg2)
            spread_load(e3, xi3, tuple(force), (0.0, 0.0, moment), tube.elem_nodes,
                        tube.elem, np.zeros(12), fg3)
        beam.internal_force(u2, frame.elem_nodes, frame.elem, fg2)
        beam3d.internal_force(u3, tube.elem_nodes, tube.elem, fg3)
        f2 = fg2[3 * base:3 * (base + n_nodes)]
        big = np.abs(f2).max()
        for a, b, f in ((0, 0, 1.0), (1, 1, sign), (2, 5, sign)):
            assert np.abs(fg3[b::6] - f * f2[a::3]).max() < 1e-11 * big
        for b in (2, 3, 4):
            assert np.abs(fg3[b::6]).max() < 1e-13 * big


def test_the_reference_centre_line_converges_as_h4_and_the_chord_as_h2():
    """issue 26 item 1: on a tube at +45 deg of the paper's sine at 40.5 mm (the concave
    one, the tightest bend), the largest distance from the Hermite reference centre line
    (5 points per element) to the exact axis (geometry3d.tube_point) falls as h^4, the
    chord's as h^2 (the sag L^2 / (8 rho)): orders measured on 8 -> 16 -> 32 elements."""
    errors, chord = [], []
    for elements in (8, 16, 32):
        holder = _holder(elements)
        k = 0  # the left tube above the plane
        tube = _tube(holder.tubes[k])
        flat = _chord(tube)
        worst, worst_chord = 0.0, 0.0
        for e in range(elements):
            for xi in (0.1, 0.3, 0.5, 0.7, 0.9):
                p = np.array(centre_line(e, xi, tube.elem, np.zeros(12))[0])
                assert np.allclose(p, beam3d.reference_point(tube.elem, e, xi)[0], rtol=0,
                                   atol=1e-15)
                worst = max(worst, _exact_distance(holder, k, p))
                pc = np.array(centre_line(e, xi, flat, np.zeros(12))[0])
                worst_chord = max(worst_chord, _exact_distance(holder, k, pc))
        errors.append(worst)
        chord.append(worst_chord)
    order = np.log2(np.array(errors[:-1]) / errors[1:])
    order_chord = np.log2(np.array(chord[:-1]) / chord[1:])
    assert np.all((order > 3.7) & (order < 4.3)), (errors, order)
    assert np.all((order_chord > 1.9) & (order_chord < 2.1)), (chord, order_chord)
    assert errors[-1] < 1e-3 * chord[-1]


def test_a_bead_at_rest_on_the_curved_tubes_has_no_overlap_where_the_chord_gives_one():
    """issue 26 item 1: the paper's 21 beads at d = R + R_G from the exact axes of the four
    tubes at 45 deg (sine, 40.5 mm, the default mesh 3 (N - 1) = 60 elements): the overlap
    R + R_G - |s - c| of tube_contact against the curved reference is below 1e-9 m for every
    bead and tube; against the straight chords it is up to 1.1e-5 m (gap or overlap: the
    sag at the beads' places), above 5e-6 m."""
    holder = _holder(3 * (N - 1))
    worst, worst_chord = 0.0, 0.0
    for line in holder.tubes:
        tube = _tube(line)
        n_el = tube.elem_nodes.shape[0]
        u = np.zeros(tube.n_dof)
        for elem, is_chord in ((tube.elem, False), (_chord(tube), True)):
            for bead in holder.beads:
                out = tube_contact(tuple(bead), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                                   (0.0,) * 3, R, n_el // 2, 0.5, 0, n_el, u, u, u,
                                   tube.elem_nodes, elem, R_G, A_COEF, 0.0, 1e6, 0.0, 0.5,
                                   True, True, 1e-6, np.zeros(HISTORY3_COLUMNS), np.zeros(12),
                                   np.zeros(12), np.zeros(tube.n_dof))
                if is_chord:
                    worst_chord = max(worst_chord, abs(out[2]))
                else:
                    worst = max(worst, abs(out[2]))
    assert worst < 1e-9, worst  # 6.9e-10 measured (the h^4 error at 60 elements)
    assert worst_chord > 5e-6, worst_chord  # 1.1e-5 measured


def test_the_curved_tube_is_stress_free_at_its_reference_and_under_rigid_motion():
    """issue 26 item 1: a curved tube at 45 deg (12 elements, all DOF free): zero internal
    force at the reference (u = 0) and, to round-off, under a small rigid motion (nodal
    DOF Q_n (a + w x (x_n - x0)), rotations Q_n w); six zero eigenvalues (the seventh
    mode is a bending one); and the shallow element's exact behaviour: the centre line
    moves as the chord does, c(u) - c(0) = a + w x (r_chord - x0), so the rigidly moved
    reference is missed by exactly w x (r_ref - r_chord), |w| times the sag."""
    holder = _holder(12)
    tube = _tube(holder.tubes[0])
    rng = np.random.default_rng(11)
    a, w = rng.normal(size=3) * 1e-4, rng.normal(size=3) * 1e-3
    x0 = tube.nodes[5] + [0.01, 0.02, -0.03]
    u = _rigid_dofs(tube, a, w, x0)
    f = np.zeros(tube.n_dof)
    beam3d.internal_force(u, tube.elem_nodes, tube.elem, f)
    kmax = np.abs(tube.stiffness).max()
    assert np.abs(f).max() < 1e-13 * kmax * np.abs(u).max()
    assert np.abs(tube.stiffness @ u).max() < 1e-13 * kmax * np.abs(u).max()
    f0 = np.zeros(tube.n_dof)
    beam3d.internal_force(np.zeros(tube.n_dof), tube.elem_nodes, tube.elem, f0)
    assert np.all(f0 == 0.0)
    omega, _modes = tube.eigen(7)
    assert np.all(omega[:6] < 1e-5 * omega[6])
    q, z = np.zeros(12), np.zeros(12)
    sag = 0.0
    for e in (0, 6, 11):
        element_dofs(e, u, tube.elem_nodes, tube.elem, q)
        row = tube.elem[e]
        chord_axis = row[beam3d.E3_R00:beam3d.E3_R00 + 3]
        for xi in (0.25, 0.5, 0.8):
            ref = np.array(centre_line(e, xi, tube.elem, z)[0])
            moved = np.array(centre_line(e, xi, tube.elem, q)[0])
            # 1e-15: a few ulps of the 0.2 m coordinates
            chord_point = row[beam3d.E3_X1:beam3d.E3_Z1 + 1] + xi * row[beam3d.E3_L] \
                * chord_axis
            assert np.abs(moved - ref - a - np.cross(w, chord_point - x0)).max() < 1e-15
            missed = a + np.cross(w, ref - x0) - (moved - ref)
            assert np.abs(missed - np.cross(w, ref - chord_point)).max() < 1e-15
            sag = max(sag, float(np.linalg.norm(ref - chord_point)))
    assert sag > 1e-4  # a real sag: not a trivial check


def test_the_rotated_curved_tube_gives_the_rotated_contact():
    """issue 26 item 1: a curved tube at 45 deg with random DOF (nodal frames) and a
    sliding, spinning bead near it, and the whole scene (nodes, nodal frames, element axes,
    the bead) turned by a random rotation Q: the same element, xi, overlap and f_n, Q times
    the force and torque on the bead, and the same nodal-frame loads, to 1e-12."""
    holder = _holder(10)
    line = holder.tubes[2]  # the right tube above the plane
    rng = np.random.default_rng(5)
    a, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = a * np.sign(np.linalg.det(a))
    tube = _tube(line)
    turned = beam3d.build_curved_tube(line.nodes @ rot.T, line.frames @ rot.T, E, NU, SECTION,
                                      RHO, element_axes=line.element_frames() @ rot.T)
    u = rng.normal(size=tube.n_dof) * np.tile([1e-4] * 3 + [1e-3] * 3, tube.nodes.shape[0])
    uv = rng.normal(size=tube.n_dof) * np.tile([0.1] * 3 + [1.0] * 3, tube.nodes.shape[0])
    bead = holder.beads[8] + [1e-4, 0.0, 2e-4]
    v, w = np.array([0.3, -0.2, 0.5]), np.array([10.0, 4.0, -7.0])
    n_el = tube.elem_nodes.shape[0]

    def contact(t, s, vel, spin):
        fg = np.zeros(t.n_dof)
        out = tube_contact(tuple(s), tuple(vel), tuple(spin), tuple(vel), tuple(spin), R, 3,
                           0.5, 0, n_el, u, uv, uv, t.elem_nodes, t.elem, R_G, A_COEF, 0.0,
                           1e6, 0.0, 0.5, True, True, 1e-6, np.zeros(HISTORY3_COLUMNS),
                           np.zeros(12), np.zeros(12), fg)
        return out, fg

    out, fg = contact(tube, bead, v, w)
    out_q, fg_q = contact(turned, rot @ bead, rot @ v, rot @ w)
    assert out[2] > 1e-5  # a real overlap
    assert out[0] == out_q[0] and abs(out[1] - out_q[1]) < 1e-12
    assert abs(out[2] - out_q[2]) < 1e-12 * out[2] and abs(out[3] - out_q[3]) < 1e-12 * out[3]
    for k in (4, 5):
        assert np.abs(rot @ np.array(out[k]) - np.array(out_q[k])).max() < 1e-12 * out[3]
    assert np.abs(fg - fg_q).max() < 1e-12 * np.abs(fg).max()


def test_the_section_frame_is_the_nodal_frame_at_the_nodes_and_refusals_are_one_line():
    """issue 26 item 1: beam3d.reference_frame is each node's frame at xi = 0 and 1 (to
    round-off) and its x axis the reference tangent between them; a curved tube whose node
    tangent turns 90 deg from its chord is refused in one line."""
    holder = _holder(6)
    tube = _tube(holder.tubes[1])
    for e in range(6):
        for xi, n in ((0.0, e), (1.0, e + 1)):
            assert np.abs(beam3d.reference_frame(tube, e, xi) - tube.node_frames[n]).max() \
                < 1e-14
        frame = beam3d.reference_frame(tube, e, 0.4)
        _p, tan = beam3d.reference_point(tube.elem, e, 0.4)
        assert np.abs(frame[0] - tan).max() < 1e-15
        assert abs(frame[1] @ tube.node_frames[e, 1]) > 0.99
    nodes = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    frames = np.array([beam3d.direction_cosines([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])] * 2)
    try:
        beam3d.build_curved_tube(nodes, frames, E, NU, SECTION, RHO)
    except ValueError as err:
        assert str(err) == ("curved tube: node tangents turn by 90 deg or more from element "
                            "0's chord: expected a finer mesh")
    else:
        raise AssertionError("not refused")


def test_the_curved_tubes_mass_carries_its_whole_mass_and_lumped_stays_diagonal():
    """issue 26 item 1: a curved tube at 45 deg (10 elements): a rigid translation a
    (nodal DOF Q_n a) has a^T M a = rho A (sum of the chords) |a|^2 for the consistent and
    the lumped mass (1e-13), the lumped M is diagonal in the nodal frames (section 15.6:
    each node's twist inertia about its own tangent), and a bottom clamp and a top
    [lateral] fix exactly the end nodes' DOF of their own (tilted) frames."""
    holder = _holder(10)
    line = holder.tubes[3]
    a = np.array([0.3, -1.2, 0.7])
    for lumped in (True, False):
        tube = _tube(line, lumped=lumped, bottom_fixed=("axial", "lateral", "rotation",
                                                        "torsion"), top_fixed=("lateral",))
        u = _rigid_dofs(tube, a, np.zeros(3), np.zeros(3))
        total = RHO * AREA * float(tube.elem[:, beam3d.E3_L].sum())
        assert abs(u @ (tube.mass @ u) - total * (a @ a)) < 1e-13 * total * (a @ a)
        if lumped:
            off = tube.mass - beam3d.sparse.diags(tube.mass.diagonal())
            assert abs(off).max() == 0.0
        fixed = np.flatnonzero(~tube.free)
        top = 6 * (tube.nodes.shape[0] - 1)
        assert fixed.tolist() == [0, 1, 2, 3, 4, 5, top + 1, top + 2]
    # the top's free u is along its own tilted tangent (the sine's end slope), not global y
    assert np.abs(tube.node_frames[-1] - line.frames[-1]).max() == 0.0
    assert np.abs(tube.node_frames[-1, 0] - line.tangents[-1]).max() < 1e-15
    assert abs(line.tangents[-1, 0]) > 0.2


def _composed_contact(s, v, w, v_h, w_h, e0, xi0, n_el, u, uv, uv_h, elem_nodes, elem, law,
                      friction, dt, hist, fg):
    """tube_contact as the composition of its public building blocks, in Python floats
    (the kernel before issue 26's fused evaluation): closest_point, centre_line,
    element_dofs and centre_velocity for each rate, hertz_normal, pair_contact3d,
    spread_load."""
    a_coef, gamma_n, k_t, gamma_t, mu = law
    q, p = np.zeros(12), np.zeros(12)
    e, xi = closest_point(e0, xi0, 0, n_el, s, u, elem_nodes, elem, q)
    c = centre_line(e, xi, elem, q)[0]
    d_vec = (s[0] - c[0], s[1] - c[1], s[2] - c[2])
    d = math.sqrt(d_vec[0] * d_vec[0] + d_vec[1] * d_vec[1] + d_vec[2] * d_vec[2])
    delta = R + R_G - d
    n = (d_vec[0] / d, d_vec[1] / d, d_vec[2] / d)
    element_dofs(e, uv, elem_nodes, elem, p)
    cv, rate = centre_velocity(e, xi, elem, p)
    element_dofs(e, uv_h, elem_nodes, elem, p)
    cv_h, rate_h = centre_velocity(e, xi, elem, p)
    dv = (v[0] - cv[0], v[1] - cv[1], v[2] - cv[2])
    ddot = -(dv[0] * n[0] + dv[1] * n[1] + dv[2] * n[2])
    fn, fel = hertz_normal(delta, ddot, a_coef, gamma_n)
    wa = tuple(R * w[k] + R_G * rate[k] for k in range(3))
    wb = tuple(R * w_h[k] + R_G * rate_h[k] for k in range(3))
    force, _f_t, torque_i, torque_j, p_n, p_t, slide, stiff = pair_contact3d(
        delta, ddot, fn, fel, n, dv, wa, tuple(v_h[k] - cv_h[k] for k in range(3)), wb, dt,
        R, R_G, k_t, gamma_t, mu, friction, True, hist)
    spread_load(e, xi, (-force[0], -force[1], -force[2]), torque_j, elem_nodes, elem, p, fg)
    return e, xi, delta, fn, force, torque_i, p_n, p_t, slide, stiff


def _close(got: float | tuple, want: float | tuple, tol: float) -> bool:
    """|got - want| <= tol |want| (a vector: in its largest component)."""
    if isinstance(want, tuple):
        worst = max(abs(g - w) for g, w in zip(got, want, strict=True))
        return worst <= tol * max(abs(w) for w in want)
    return abs(got - want) <= tol * abs(want)


def test_the_fused_contact_is_its_building_blocks_to_round_off():
    """issue 26: tube_contact evaluates one Hermite basis at the contact's xi for the point,
    both rates and the load, the rates' transforms in registers, and the half-step rates
    only with friction (benchmarks/bench_dem3d_step.py, docs/performance.md): on a curved
    holder tube, displaced and moving, at the forces' and the half-step rates, sticking,
    sliding and frictionless, its results, nodal loads and history are those of the
    building blocks composed: the same element and xi, the overlap to 1e-15 (R + R_G), the
    rest to 1e-10 relative (measured, while the step's kernels had FMA contraction, since
    removed: 3e-16 (R + R_G) in the overlap (R + R_G - d, a 2 um overlap: 4e-12 of itself),
    6e-12 in the forces and nodal loads, 2e-11 in the stiffness loss, a difference of nearly
    equal energies)."""
    holder = _holder(8)
    tube = _tube(holder.tubes[0])
    n_el = tube.elem_nodes.shape[0]
    rng = np.random.default_rng(26)
    cases = [(0.5, True), (1e-3, True), (0.0, False)]  # sticking, sliding, frictionless
    slid = 0
    for mu, friction in cases:
        for bead in (5, 12):
            u = rng.normal(scale=1e-6, size=tube.n_dof)
            uv, uv_h = (rng.normal(scale=0.05, size=tube.n_dof) for _ in range(2))
            # the bead 2 um into the tube, moving and spinning
            c = np.array(centre_line(*closest_point(0, 0.5, 0, n_el, tuple(holder.beads[bead]),
                                                    u, tube.elem_nodes, tube.elem,
                                                    np.zeros(12)), tube.elem, np.zeros(12))[0])
            out = holder.beads[bead] - c
            s = tuple(c + (R + R_G - 2e-6) * out / np.linalg.norm(out))
            v, w, v_h, w_h = (tuple(rng.normal(scale=0.1, size=3)) for _ in range(4))
            law = (A_COEF, 5.0, 1e9, 3.0, mu)
            hist0 = np.zeros(HISTORY3_COLUMNS)
            hist0[:6] = rng.normal(scale=1e-3, size=6)
            hist0[6] = 1e6
            got_fg, want_fg = np.zeros(tube.n_dof), np.zeros(tube.n_dof)
            got_hist, want_hist = hist0.copy(), hist0.copy()
            got = tube_contact(s, v, w, v_h, w_h, R, 0, 0.5, 0, n_el, u, uv, uv_h,
                               tube.elem_nodes, tube.elem, R_G, *law, friction, True, 1e-7,
                               got_hist, np.zeros(12), np.zeros(12), got_fg)
            want = _composed_contact(s, v, w, v_h, w_h, 0, 0.5, n_el, u, uv, uv_h,
                                     tube.elem_nodes, tube.elem, law, friction, 1e-7,
                                     want_hist, want_fg)
            assert got[2] > 0.0  # closed
            slid += got[8] > 0.0  # the sliding loss: capped
            assert got[:2] == want[:2]  # the element and xi
            assert abs(got[2] - want[2]) <= 1e-15 * (R + R_G)
            assert all(_close(g, w, 1e-10) for g, w in zip(got[3:], want[3:], strict=True))
            assert np.abs(got_fg - want_fg).max() <= 1e-10 * np.abs(want_fg).max()
            assert np.abs(got_hist - want_hist).max() <= 1e-10 * np.abs(want_hist).max()
    assert slid >= 1
