"""The four-tube holder's reference geometry in 3-D (granchain/geometry3d.py, docs/model.md
section 15.4): today's 2-D guides as its theta = 0 limit, every bead d from every tube,
the square at 45 deg, core.beam3d's straight tube, interference and the out-of-plane
profile, the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from granchain import geometry, geometry3d
from granchain.core import beam3d

R, R_G = 9.53e-3, 6.35e-3  # the paper's bead and PTFE rod (configs/paper.yaml)
N, DELTA = 21, 40.5e-3
SQUARE = math.radians(45.0)


def polyline_distance(p: np.ndarray, nodes: np.ndarray) -> float:
    """Distance from ``p`` to the straight elements between ``nodes``."""
    a, ab = nodes[:-1], np.diff(nodes, axis=0)
    u = np.clip(((p - a) * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * ab - p, axis=1)))


def curve_distance(holder: geometry3d.Holder3D, k: int, p: np.ndarray, s: float) -> float:
    """Distance from ``p`` to tube k's exact reference axis, minimised near parameter s."""
    res = minimize_scalar(lambda t: float(np.linalg.norm(holder.tube_point(k, t) - p)),
                          bounds=(s - 0.02, s + 0.02), method="bounded",
                          options={"xatol": 1e-12})
    return float(res.fun)


def test_one_tube_per_side_is_todays_two_guides():
    """issue 26 item 1: with tubes_per_side 1 (theta = 0) and no imperfection the tubes'
    nodes are geometry.build_geometry's two guides at z = 0, bit for bit, their tangents its
    nodal angles, and the bead centres today's (z = 0); also for a sine of unequal beads."""
    for shape, offset, radius, clearance in (("sine", DELTA, R, 0.0),
                                             ("arc", 24.1e-3, R, 0.2e-3),
                                             ("sine", 11.4e-3, (9.53e-3, 8e-3) * 5, 0.0)):
        count = 10 if isinstance(radius, tuple) else N
        flat = geometry.build_geometry(shape, offset, count, radius, R_G, clearance, 20)
        holder = geometry3d.build_holder(shape, offset, count, radius, R_G, clearance, 20)
        assert len(holder.tubes) == 2
        np.testing.assert_array_equal(holder.beads[:, :2], flat.beads)
        np.testing.assert_array_equal(holder.beads[:, 2], 0.0)
        assert holder.height == flat.height and holder.top == flat.top
        for tube, (nodes, angles) in zip(holder.tubes, flat.guides, strict=True):
            np.testing.assert_array_equal(tube.nodes[:, :2], nodes)
            np.testing.assert_array_equal(tube.nodes[:, 2], 0.0)
            np.testing.assert_array_equal(tube.tangents[:, :2],
                                          np.column_stack([np.cos(angles), np.sin(angles)]))
            # the section's y axis is in the plane, from the chain to the guide
            np.testing.assert_array_equal(tube.references[:, 2], 0.0)
            np.testing.assert_allclose(np.einsum("ij,ij->i", tube.references, tube.tangents),
                                       0.0, atol=1e-15)
        # guide 0 is the left one: its offset direction is -x
        assert holder.tubes[0].references[0, 0] < 0 < holder.tubes[1].references[0, 0]


def test_four_tubes_hold_every_bead_at_d_and_project_to_section_15s_guide_line():
    """issue 26 item 1: tubes_per_side 2 at 45 deg on the paper's most curved chain: each
    bead centre is d = R + R_G from the exact axis of each of its four tubes to round-off,
    and from the meshed tube (straight elements) within the chord's sag cos(theta) kappa L^2
    / 8, which falls as h^2 (10 -> 80 elements); a side's tubes mirror each other in the
    bending plane; their projection is the in-plane offset curve at d cos(theta), the guide
    line docs/model.md section 15 gives dem-fe (geometry.build_geometry with tube_cos)."""
    cos = math.cos(SQUARE)
    errors, bounds = [], []
    for elements in (10, 80):
        holder = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, elements, 2, SQUARE)
        d = R + R_G
        assert holder.reach == d and holder.plane_reach == pytest.approx(d * cos, rel=1e-15)
        kappa = geometry.max_curvature("sine", DELTA, holder.height)
        worst, bound = 0.0, 0.0
        for k, tube in enumerate(holder.tubes):
            length = float(np.max(np.linalg.norm(np.diff(tube.nodes, axis=0), axis=1)))
            inner = kappa / (1.0 - kappa * holder.plane_reach)  # the concave tube's bend
            bound = max(bound, cos * inner * length**2 / 8.0)
            for bead, s in zip(holder.beads, holder.bead_s, strict=True):
                if elements == 10:  # the exact axis: the mesh does not enter
                    assert np.linalg.norm(holder.tube_point(k, s) - bead) == pytest.approx(
                        d, rel=1e-14)
                    assert curve_distance(holder, k, bead, s) == pytest.approx(d, rel=1e-13)
                worst = max(worst, abs(polyline_distance(bead, tube.nodes) - d))
            # every node lies on the exact axis: d cos(theta) from the centre line in the
            # plane, at z = +-d sin(theta)
            for node in tube.nodes[::max(1, elements // 10)]:
                near = node[1] - holder.bottom
                res = minimize_scalar(
                    lambda t, node=node, holder=holder: float(np.linalg.norm(
                        holder.centre(t)[0][0, :2] - node[:2])),
                    bounds=(near - 0.02, near + 0.02), method="bounded",
                    options={"xatol": 1e-13})
                assert res.fun == pytest.approx(d * cos, rel=1e-9)
            assert np.all(tube.nodes[:, 2] == tube.sign * d * math.sin(SQUARE))
        errors.append(worst)
        bounds.append(bound)
        assert worst <= bound
        left_up, left_down, right_up, right_down = holder.tubes
        for up, down in ((left_up, left_down), (right_up, right_down)):
            np.testing.assert_array_equal(up.nodes[:, :2], down.nodes[:, :2])
            np.testing.assert_array_equal(up.nodes[:, 2], -down.nodes[:, 2])
            np.testing.assert_array_equal(up.references * [1, 1, -1], down.references)
        # the projection is dem-fe's guide line of section 15 ((R + R_G) cos(theta))
        flat = geometry.build_geometry("sine", DELTA, N, R, R_G, 0.0, elements, cos)
        assert geometry.guide_reach(R, R_G, 0.0, cos) == holder.plane_reach
        for tube in holder.tubes:
            np.testing.assert_array_equal(tube.nodes[:, :2], flat.guides[(tube.side + 1) // 2][0])
    assert bounds[1] < bounds[0] / 50 and errors[1] < errors[0] / 50  # (1/8)^2 = 1/64


def test_a_straight_chain_sits_in_four_parallel_tubes_at_a_squares_corners():
    """issue 26 item 1: Delta = 0 at 45 deg: four straight vertical tubes through
    (+-d cos(theta), +-d sin(theta)), the corners of a square of half-diagonal d (side
    d sqrt 2), spanning y = 0 to the top bead's top; core.beam3d.build_tube along +y from the
    bottom node, with a node's offset direction as its reference, has the same nodes (1e-17
    m) and the same nodal and element frames to round-off."""
    d = R + R_G
    holder = geometry3d.build_holder("sine", 0.0, N, R, R_G, 0.0, 12, 2, SQUARE)
    assert holder.top == 2 * R * N
    corners = np.array([t.nodes[0, [0, 2]] for t in holder.tubes])
    np.testing.assert_allclose(np.linalg.norm(corners, axis=1), d, rtol=1e-15)
    np.testing.assert_allclose(np.abs(corners), d / math.sqrt(2.0), rtol=1e-15)
    assert np.linalg.norm(corners[0] - corners[1]) == pytest.approx(d * math.sqrt(2), 1e-15)
    section = beam3d.circular_section(math.pi * R_G**2, math.pi * R_G**4 / 4)
    for tube in holder.tubes:
        np.testing.assert_array_equal(tube.nodes[:, [0, 2]],
                                      np.broadcast_to(tube.nodes[0, [0, 2]], (13, 2)))
        assert tube.nodes[0, 1] == pytest.approx(0.0, abs=1e-17)
        assert tube.nodes[-1, 1] == pytest.approx(holder.top, rel=1e-15)
        straight = beam3d.build_tube(tube.nodes[0], np.array([0.0, 1.0, 0.0]), holder.top,
                                     12, 0.5e9, 0.46, section, 2200.0,
                                     reference=tube.references[0])
        np.testing.assert_allclose(straight.nodes, tube.nodes, rtol=0, atol=1e-16)
        np.testing.assert_allclose(straight.node_frames, tube.frames, rtol=0, atol=1e-15)
        element = straight.elem[:, beam3d.E3_R00:beam3d.E3_R22 + 1].reshape(-1, 3, 3)
        np.testing.assert_allclose(element, tube.element_frames(), rtol=0, atol=1e-15)
        # y: from the chain's axis to the tube's
        np.testing.assert_allclose(tube.frames[:, 1, [0, 2]] * d, tube.nodes[:, [0, 2]],
                                   rtol=0, atol=1e-17)


def test_interference_moves_the_tubes_in_and_the_profile_moves_only_the_beads():
    """issue 26 item 1: clearance -0.1 mm on the straight chain moves every node of every
    tube by 0.1 mm along its offset direction towards the chain (1e-17 m); on the curved
    chain every bead centre is R + R_G - 0.1 mm from each tube's exact axis (an overlap of
    0.1 mm on every tube). beads.out_of_plane's profile, amplitude 0.5 mm: z = A sin(pi s /
    H) (half-sine) or A sin(2 pi s / H), the beads' x, y and every tube bit for bit
    unchanged."""
    squeeze = -0.1e-3
    loose = geometry3d.build_holder("sine", 0.0, N, R, R_G, 0.0, 8, 2, SQUARE)
    tight = geometry3d.build_holder("sine", 0.0, N, R, R_G, squeeze, 8, 2, SQUARE)
    for a, b in zip(loose.tubes, tight.tubes, strict=True):
        np.testing.assert_allclose(b.nodes - a.nodes, squeeze * a.references, rtol=0,
                                   atol=1e-17)
    curved = geometry3d.build_holder("sine", DELTA, N, R, R_G, squeeze, 10, 2, SQUARE)
    assert curved.reach == R + R_G + squeeze
    for k in range(4):
        for bead, s in list(zip(curved.beads, curved.bead_s, strict=True))[::5]:
            assert curve_distance(curved, k, bead, s) == pytest.approx(R + R_G + squeeze,
                                                                       rel=1e-13)
    plain = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, 10, 2, SQUARE)
    amplitude = 0.5e-3
    for mode, shape in ((1, np.sin(math.pi * plain.bead_s / plain.height)),
                        (2, np.sin(2 * math.pi * plain.bead_s / plain.height))):
        bent = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, 10, 2, SQUARE,
                                       out_of_plane_amplitude=amplitude, out_of_plane_mode=mode)
        np.testing.assert_array_equal(bent.beads[:, :2], plain.beads[:, :2])
        np.testing.assert_allclose(bent.beads[:, 2], amplitude * shape, rtol=1e-15, atol=1e-19)
        for a, b in zip(plain.tubes, bent.tubes, strict=True):
            np.testing.assert_array_equal(a.nodes, b.nodes)
            np.testing.assert_array_equal(a.frames, b.frames)
    assert abs(bent.beads[N // 2, 2]) < 1e-3 * amplitude  # mode 2: a node at mid-chain
    custom = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, 10, 2, SQUARE,
                                     out_of_plane_amplitude=amplitude,
                                     out_of_plane_mode=lambda u: u * (1 - u))
    np.testing.assert_allclose(custom.beads[:, 2],
                               amplitude * plain.bead_s / plain.height
                               * (1 - plain.bead_s / plain.height), rtol=0, atol=1e-19)


def test_bad_holders_are_refused_in_one_line():
    """issue 26 item 1: a clearance that puts a tube's axis across the chain's centre line,
    an angle outside (0, 90) deg with two tubes per side (or any angle with one),
    tubes_per_side other than 1 or 2, an offset whose inner tubes fold, a bad profile mode:
    one-line ValueErrors naming the quantity, what was expected and what was given."""
    cases = [
        (dict(clearance=-20e-3), "guides.clearance: expected above -(R + R_G) = -15.88 mm "
         "(else a tube's axis crosses the chain's centre line), got -20 mm"),
        (dict(tubes_per_side=2, tube_angle=math.radians(90.0)),
         "guides.tube_angle: expected an angle in (0, 90) deg with guides.tubes_per_side: 2 "
         "(tubes at +-tube_angle out of the bending plane), got 90 deg"),
        (dict(tubes_per_side=2, tube_angle=0.0),
         "guides.tube_angle: expected an angle in (0, 90) deg with guides.tubes_per_side: 2 "
         "(tubes at +-tube_angle out of the bending plane), got 0 deg"),
        (dict(tubes_per_side=1, tube_angle=SQUARE),
         "guides.tube_angle: expected 0 with guides.tubes_per_side: 1 (one tube per side "
         "lies in the bending plane), got 45 deg"),
        (dict(tubes_per_side=4, tube_angle=SQUARE),
         "guides.tubes_per_side: expected 1 or 2 on the 3-D holder (two tubes in the "
         "bending plane, or four at +-tube_angle), got 4"),
        (dict(shape="clamped", count=5, offset=20e-3),
         "offset: expected one whose clamped centre line turns no tighter than 1 / 15.9 mm "
         "(the tubes' in-plane reach: the inner tubes would fold over themselves), got 20 mm"),
        (dict(out_of_plane_amplitude=1e-3, out_of_plane_mode=0),
         "beads.out_of_plane mode: expected a half-wave count k >= 1 (sin(k pi s / H)), "
         "got 0"),
    ]
    for change, message in cases:
        args = dict(shape="sine", offset=DELTA, count=N, radius=R, guide_radius=R_G,
                    clearance=0.0, elements=8) | change
        with pytest.raises(ValueError) as err:
            geometry3d.build_holder(**args)
        assert str(err.value) == message
        assert "\n" not in message


def test_curved_element_frames_turn_about_the_binormal_by_half_the_chords_arc():
    """issue 26 item 1: on an arc chain (Delta = 24.1 mm) each tube's in-plane axis is a
    circle concentric with the centre line's (radius rho -+ d cos(theta), inner on the -x
    side), so the chord of an element and a node's tangent make the angle
    asin(chord / (2 rho_t)) exactly; the element frames of TubeLine.element_frames are the
    nodal frames turned about b by that angle (b's components equal in both, 1e-15), each
    an orthonormal right-handed frame."""
    offset = 24.1e-3
    holder = geometry3d.build_holder("arc", offset, N, R, R_G, 0.0, 16, 2, SQUARE)
    rho = (0.25 * holder.height**2 + offset**2) / (2 * offset)
    for tube in holder.tubes:
        rho_t = rho + tube.side * holder.plane_reach
        elements = tube.element_frames()
        chord = np.linalg.norm(np.diff(tube.nodes, axis=0), axis=1)
        expected = np.arcsin(chord / (2 * rho_t))
        for e, frame in enumerate(elements):
            np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-15)
            assert np.linalg.det(frame) == pytest.approx(1.0, abs=1e-15)
            for node in (e, e + 1):
                nodal = tube.frames[node]
                np.testing.assert_allclose(frame @ [0, 0, 1.0], nodal @ [0, 0, 1.0], atol=1e-15)
                turn = math.atan2(float(np.linalg.norm(np.cross(frame[0], nodal[0]))),
                                  float(frame[0] @ nodal[0]))
                assert turn == pytest.approx(expected[e], rel=1e-10)
                t = frame @ nodal.T  # core.beam3d's T_n: a rotation about b by that angle
                assert math.acos(min(1.0, 0.5 * (np.trace(t) - 1.0))) == pytest.approx(
                    expected[e], rel=1e-6)


def test_a_radial_clearance_is_an_in_plane_gap_of_clearance_over_cos_theta():
    """issue 26 item 1: the 3-D clearance c is the radial gap between a bead and each tube
    (issue 26 item 2); moved in the plane towards a side by a, a bead centre first touches
    that side's two tubes (distance R + R_G to their axes, here found by bisection on the
    3-D geometry) at a = d cos(theta) - sqrt((R + R_G)^2 - d^2 sin^2(theta)) = c / cos(theta)
    + O(c^2): dem-fe's in-plane gap (section 15's guides.clearance) is c / cos(theta) to
    first order, and its guide line (R + R_G) cos(theta) + c2 is not the projection
    d cos(theta) unless c = 0."""
    from scipy.optimize import brentq

    cos = math.cos(SQUARE)
    for c in (0.05e-3, 0.2e-3):
        holder = geometry3d.build_holder("sine", 0.0, N, R, R_G, c, 8, 2, SQUARE)
        bead = holder.beads[N // 2]
        tube = holder.tubes[2]  # right side, above the plane
        axis = tube.nodes[0]  # straight: the same x, z all along

        def gap(a, bead=bead, axis=axis):
            moved = bead + [a, 0.0, 0.0]
            return math.hypot(*(moved - axis)[[0, 2]]) - (R + R_G)

        a = brentq(gap, 0.0, 10 * c, xtol=1e-18)
        d = R + R_G + c
        closed = d * cos - math.sqrt((R + R_G) ** 2 - (d * math.sin(SQUARE)) ** 2)
        assert a == pytest.approx(closed, rel=1e-9)
        assert a == pytest.approx(c / cos, rel=2 * c / (R + R_G))
        assert holder.plane_reach != geometry.guide_reach(R, R_G, c / cos, cos)
