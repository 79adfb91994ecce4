"""3-D Euler-Bernoulli frame elements and a straight tube (core.beam3d, docs/model.md
section 15.2): element identities, modes against beam theory, rotation invariance, and
consistency with core.beam's 2-D element. Every test: issue 26 item 1."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import sparse
from scipy.optimize import brentq

from granchain.core import beam, beam3d
from granchain.core.beam3d import (
    Section,
    build_tube,
    circular_section,
    direction_cosines,
    shear_modulus,
)
from granchain.scene import Guides, from_dict
from granchain.units import to_si

PAPER = yaml.safe_load((Path(__file__).parents[2] / "configs" / "paper.yaml").read_text())
_PTFE = PAPER["materials"][PAPER["guides"]["material"]]
E = to_si(_PTFE["youngs_modulus"], "pressure")
NU = float(_PTFE["poisson_ratio"])
RHO = to_si(_PTFE["density"], "density")
# the paper's guide: a solid PTFE rod, its A and I as dem-fe takes them (scene.Guides)
GUIDES = dataclasses.replace(from_dict({}, Guides),
                             radius=to_si(PAPER["guides"]["radius"], "length"))
SECTION = circular_section(GUIDES.area, GUIDES.second_moment)
LENGTH = 0.4  # m, about the paper's 21-bead stack (2 R N = 0.400 m)
CLAMP = ("axial", "lateral", "rotation", "torsion")
PIN = ("lateral",)  # top: both lateral translations held; axial, twist, rotations free
# a direction and a cross-section reference off every global axis
AXIS = np.array([0.3, -0.5, 0.81])
REF = np.array([0.7, 0.2, -0.1])


def beta_l(k: int) -> float:
    """beta_k L of the clamped-pinned Euler-Bernoulli beam: tan(x) = tanh(x)."""
    return brentq(lambda x: math.tan(x) - math.tanh(x), (k + 0.25) * math.pi - 0.3,
                  (k + 0.25) * math.pi + 0.3)


def bending(k: int) -> float:
    return beta_l(k) ** 2 / LENGTH**2 * math.sqrt(E * SECTION.second_moment_z
                                                 / (RHO * SECTION.area))


def rod(k: int, wave_speed: float, fixed_fixed: bool = False) -> float:
    """A bar's k-th axial or torsional mode: clamped-free (2k - 1) pi c / (2 L), or
    clamped-clamped k pi c / L."""
    return (k if fixed_fixed else k - 0.5) * math.pi * wave_speed / LENGTH


def tube(n: int, lumped: bool = False, top: tuple[str, ...] = PIN, **kw) -> beam3d.Tube:
    kw.setdefault("axis", [0.0, 0.0, 1.0])
    return build_tube(np.zeros(3), length=LENGTH, elements=n, youngs_modulus=E,
                      poisson_ratio=NU, section=kw.pop("section", SECTION), density=RHO,
                      lumped=lumped, bottom_fixed=CLAMP, top_fixed=top, **kw)


# DOF classes in a node's frame: axial u; x-y bending (v, theta_z); x-z bending (w,
# theta_y); twist theta_x
CLASSES = {"axial": (0,), "bend_xy": (1, 5), "bend_xz": (2, 4), "torsion": (3,)}


def modes_by_class(t: beam3d.Tube, count: int) -> dict[str, list[float]]:
    """The lowest ``count`` frequencies, sorted by the DOF class holding most of each
    mode's kinetic energy (the classes decouple in a straight tube's nodal frames)."""
    w, vec = t.eigen(count)
    m = t.mass.toarray()
    out: dict[str, list[float]] = {c: [] for c in CLASSES}
    for j in range(count):
        share = {}
        for name, dofs in CLASSES.items():
            mask = np.zeros(t.n_dof, dtype=bool)
            for d in dofs:
                mask[d::6] = True
            v = np.where(mask, vec[:, j], 0.0)
            share[name] = v @ m @ v
        out[max(share, key=share.get)].append(float(w[j]))
    return out


def bending_pairs(m: dict[str, list[float]]) -> np.ndarray:
    """The bending frequencies of both planes, sorted, as (mode, 2) pairs: for a circle
    eigh may mix a degenerate pair's planes, so the pairs, not the planes, are compared."""
    w = sorted(m["bend_xy"] + m["bend_xz"])
    return np.array(w[:len(w) // 2 * 2]).reshape(-1, 2)


def test_the_section_is_the_paper_guides_solid_circle():
    """issue 26 item 1: A and I are scene.Guides' (dem-fe's) for the paper's solid 6.35 mm
    PTFE rod; J = J_p = 2 I (a circle's St-Venant constant); G = E / (2 (1 + nu))."""
    r = 6.35e-3
    assert GUIDES.wall == 0.0 and GUIDES.radius == r
    assert SECTION.area == pytest.approx(math.pi * r**2, rel=1e-15)
    assert SECTION.second_moment_y == SECTION.second_moment_z == GUIDES.second_moment
    assert GUIDES.second_moment == pytest.approx(math.pi * r**4 / 4, rel=1e-15)
    assert SECTION.torsion_constant == SECTION.polar_moment == pytest.approx(
        math.pi * r**4 / 2, rel=1e-15)
    assert shear_modulus(E, NU) == pytest.approx(0.46e9 / 2.92, rel=1e-15)


def test_the_element_has_exactly_six_rigid_body_modes_in_any_orientation():
    """issue 26 item 1: the 12x12 stiffness has six zero eigenvalues and six positive ones;
    rotated to a skew axis, it annihilates the three translations and three rotations of
    the element built from its node positions (u = a + omega x (x - c))."""
    k = beam3d.stiffness_local(1.0, 0.4, 1.3, 0.7, 1.0)  # unit-free: all terms O(1)
    lam = np.linalg.eigvalsh(k)
    assert np.sum(np.abs(lam) < 1e-12 * lam.max()) == 6
    assert np.sum(lam > 1e-6 * lam.max()) == 6
    r = direction_cosines(AXIS, REF)
    t = beam3d.block_rotation(r)
    kg = t.T @ k @ t
    x = np.array([[0.01, 0.02, -0.03], [0.01, 0.02, -0.03]])
    x[1] += r[0]
    c = np.array([0.2, -0.1, 0.4])
    for j in range(6):
        a, om = np.zeros(3), np.zeros(3)
        (a if j < 3 else om)[j % 3] = 1.0
        u = np.concatenate([np.concatenate([a + np.cross(om, xn - c), om]) for xn in x])
        assert np.abs(kg @ u).max() < 1e-12 * np.abs(kg).max() * np.abs(u).max()


def test_constant_curvature_and_uniform_twist_are_reproduced_exactly():
    """issue 26 item 1: a cantilever of 5 elements along a skew axis (global DOF inside)
    under a tip moment about either lateral axis bends at the constant curvature M / (E I)
    (every node on w = kappa s^2 / 2, its rotation kappa s) and under a tip torque twists
    uniformly (T s / (G J)), to round-off, in both bending planes."""
    sec = Section(SECTION.area, 1.3 * SECTION.second_moment_y, 0.7 * SECTION.second_moment_z,
                  SECTION.torsion_constant, SECTION.polar_moment)
    t = tube(5, top=(), section=sec, axis=AXIS, reference=REF, nodal_frames=False)
    r = t.axes
    s = (t.nodes - t.nodes[0]) @ r[0]
    free = t.free
    kff = t.stiffness.toarray()[np.ix_(free, free)]
    g = shear_modulus(E, NU)
    cases = ((5, 1e-3, sec.second_moment_z * E, 1),  # moment about z: v = kappa s^2 / 2
             (4, 1e-3, sec.second_moment_y * E, 2),  # about y: w = -kappa s^2 / 2
             (3, 1e-3, sec.torsion_constant * g, None))
    for dof, moment, rigidity, lateral in cases:
        f = np.zeros(t.n_dof)
        f[6 * (t.nodes.shape[0] - 1) + dof] = moment  # the top node's frame: the tube's axes
        u = np.zeros(t.n_dof)
        u[free] = np.linalg.solve(kff, f[free])
        # every node's displacement and rotation in the tube's axes
        d = np.array([t.node_frames[n].T @ u[6 * n:6 * n + 3] for n in range(s.size)]) @ r.T
        th = np.array([t.node_frames[n].T @ u[6 * n + 3:6 * n + 6] for n in range(s.size)]) @ r.T
        kappa = moment / rigidity
        want_th = np.zeros_like(th)
        want_th[:, dof - 3] = kappa * s
        want_d = np.zeros_like(d)
        if lateral is not None:
            want_d[:, lateral] = (1.0 if lateral == 1 else -1.0) * 0.5 * kappa * s**2
        assert np.abs(th - want_th).max() < 1e-11 * kappa * LENGTH
        assert np.abs(d - want_d).max() < 1e-11 * kappa * LENGTH**2
        # and the energy is (1/2) M^2 L / (E I)
        assert 0.5 * u @ t.stiffness @ u == pytest.approx(0.5 * moment**2 * LENGTH / rigidity,
                                                          rel=1e-12)


def test_clamped_pinned_modes_match_the_analytic_frame_within_1e_4():
    """issue 26 item 1: 40 elements, consistent mass, bottom clamped (all six DOF), top
    pinned (both lateral translations held; bending rotations, axial and twist free): the
    first two bending modes in each plane equal beta_k L = 3.9266, 7.0686 (tan = tanh)
    within 1e-4 and the two planes' to 1e-9 (a circle); the first axial and torsional modes
    the clamped-free bar's (2k - 1) pi / (2 L) sqrt(E / rho), sqrt(G / rho); with the twist
    held at the top too (80 elements), the clamped-clamped k pi / L sqrt(G / rho)."""
    c_axial, c_torsion = math.sqrt(E / RHO), math.sqrt(shear_modulus(E, NU) / RHO)
    m = modes_by_class(tube(40), 14)
    pairs = bending_pairs(m)
    for k in (1, 2):
        assert pairs[k - 1] == pytest.approx([bending(k)] * 2, rel=1e-4)
    assert pairs[:2, 0] == pytest.approx(pairs[:2, 1], rel=1e-9)
    assert len(m["bend_xy"]) >= 2 and len(m["bend_xz"]) >= 2  # both planes found
    assert m["axial"][0] == pytest.approx(rod(1, c_axial), rel=1e-4)
    assert m["torsion"][0] == pytest.approx(rod(1, c_torsion), rel=1e-4)
    # twice the clamped-free frequency: four times its (kh)^2 / 24 error, so 80 elements
    held = modes_by_class(tube(80, top=("lateral", "torsion")), 14)
    assert held["torsion"][0] == pytest.approx(rod(1, c_torsion, fixed_fixed=True), rel=1e-4)


def test_the_modal_errors_converge_at_the_expected_orders():
    """issue 26 item 1: halving h from 4 to 8 to 16 elements, the first bending mode's error
    falls as h^4 with consistent mass (Hermite cubics: ratios 15.8, 15.9), as h^2 with
    the HRZ lumped mass (4.3, 4.05; the rotational inertia m L^2 / 78 is not the
    consistent one), and the first torsional and axial modes' as h^2 with either (linear
    elements: +(kh)^2 / 24 consistent, about -(kh)^2 / 24 lumped, bracketing the exact
    value). The lumped bending error is below the exact value, the consistent above."""
    c_axial, c_torsion = math.sqrt(E / RHO), math.sqrt(shear_modulus(E, NU) / RHO)
    exact = {"bend_a": bending(1), "bend_b": bending(1), "axial": rod(1, c_axial),
             "torsion": rod(1, c_torsion)}
    orders = {(False, "bend"): (15.0, 16.5), (True, "bend"): (3.9, 4.4),
              (False, "rod"): (3.9, 4.1), (True, "rod"): (3.9, 4.1)}
    for lumped in (False, True):
        err = {name: [] for name in exact}
        for n in (4, 8, 16):
            m = modes_by_class(tube(n, lumped=lumped), 16)
            m["bend_a"], m["bend_b"] = [[float(w)] for w in bending_pairs(m)[0]]
            for name, w in exact.items():
                err[name].append(m[name][0] / w - 1.0)
        for name, e in err.items():
            assert all(x < 0 for x in e) if lumped else all(x > 0 for x in e)
            lo, hi = orders[(lumped, "bend" if name.startswith("bend") else "rod")]
            assert lo < e[0] / e[1] < hi and lo < e[1] / e[2] < hi, (lumped, name, e)


def test_a_tube_along_any_direction_is_the_same_tube_rotated():
    """issue 26 item 1: a tube along a skew axis with a skew cross-section reference has
    the eigenfrequencies of the tube along z: identical in nodal frames (its matrices are
    the z tube's, bit for bit), to 1e-11 with global DOF inside (every element matrix
    rotated: dense eigh's round-off); its global-DOF stiffness and consistent mass are the
    z tube's rotated node by node."""
    ref_w = tube(8).eigen(20)[0]
    nodal = tube(8, axis=AXIS, reference=REF)
    assert np.array_equal(nodal.stiffness.toarray(), tube(8).stiffness.toarray())
    assert np.array_equal(nodal.eigen(20)[0], ref_w)
    t = tube(8, axis=AXIS, reference=REF, nodal_frames=False)
    assert t.eigen(20)[0] == pytest.approx(ref_w, rel=1e-11)
    z = tube(8, nodal_frames=False, reference=[1.0, 0.0, 0.0])
    # global = Q^T nodal per node; the z tube's nodal = its own axes' frames
    rot = np.zeros((t.n_dof, t.n_dof))
    for n in range(t.nodes.shape[0]):
        q = z.node_frames[n] @ z.axes.T @ t.axes @ t.node_frames[n].T  # t's DOF -> z's
        for b in (0, 3):
            rot[6 * n + b:6 * n + b + 3, 6 * n + b:6 * n + b + 3] = q
    for a, b in ((t.stiffness, z.stiffness), (t.mass, z.mass)):
        a, b = a.toarray(), b.toarray()
        assert np.abs(a - rot.T @ b @ rot).max() < 1e-12 * np.abs(b).max()


def test_the_bending_planes_are_degenerate_for_a_circle_and_split_as_sqrt_iy_over_iz():
    """issue 26 item 1: for the circle the two planes' frequencies agree to 1e-9; for a
    section with I_z = 2 I_y (the same A) each x-y bending mode is sqrt(I_z / I_y) times
    its x-z partner to 1e-10, and the x-z ones are the circle's scaled by
    sqrt(I_y / I) (the mass unchanged), on a skew tube."""
    circle = modes_by_class(tube(8, axis=AXIS, reference=REF), 16)
    pairs = bending_pairs(circle)[:3]
    assert pairs[:, 0] == pytest.approx(pairs[:, 1], rel=1e-9)
    i = SECTION.second_moment_y
    sec = Section(SECTION.area, 0.8 * i, 1.6 * i, SECTION.torsion_constant,
                  SECTION.polar_moment)
    split = modes_by_class(tube(8, axis=AXIS, reference=REF, section=sec), 16)
    xy, xz = np.array(split["bend_xy"][:3]), np.array(split["bend_xz"][:3])
    assert xy / xz == pytest.approx([math.sqrt(2.0)] * 3, rel=1e-10)
    assert xz == pytest.approx(math.sqrt(0.8) * pairs[:, 0], rel=1e-10)


def test_one_bending_plane_of_the_3d_element_is_the_2d_element():
    """issue 26 item 1: restricted to (u, v, theta_z) the 3-D stiffness, consistent and
    lumped mass are core.beam's 2-D matrices (dem-fe's) exactly; restricted to (u, w,
    theta_y) they are too with theta_y = -dw/dx; and the 3-D tube's Irons bound is the 2-D
    frame's (the twist's, G / E times the axial one, is below it)."""
    L, ea, ei, rho_a = 0.0067, E * SECTION.area, E * SECTION.second_moment_z, RHO * SECTION.area
    gj, rho_jp = shear_modulus(E, NU) * SECTION.torsion_constant, RHO * SECTION.polar_moment
    flip = np.diag([1.0, 1.0, -1.0] * 2)
    pairs = ((beam3d.stiffness_local(ea, gj, ei, ei, L), beam.stiffness_local(ea, ei, L)),
             (beam3d.mass_consistent_local(rho_a, rho_jp, L),
              beam.mass_consistent_local(rho_a, L)),
             (beam3d.mass_lumped_local(rho_a, rho_jp, L), beam.mass_lumped_local(rho_a, L)))
    for m3, m2 in pairs:
        xy = m3[np.ix_((0, 1, 5, 6, 7, 11), (0, 1, 5, 6, 7, 11))]
        xz = m3[np.ix_((0, 2, 4, 6, 8, 10), (0, 2, 4, 6, 8, 10))]
        assert np.array_equal(xy, m2)
        assert np.array_equal(flip @ xz @ flip, m2)
    for lumped in (True, False):
        s = np.linspace(0.0, LENGTH, 41)
        frame = beam.build_frame([(np.column_stack([np.zeros_like(s), s]),
                                   np.full(s.size, math.pi / 2))], E, SECTION.area,
                                 SECTION.second_moment_z, RHO, lumped=lumped)
        t = tube(40, lumped=lumped, axis=AXIS, reference=REF)
        assert t.max_frequency_bound() == pytest.approx(frame.max_frequency_bound(),
                                                        rel=1e-9)


def test_the_element_table_rebuilds_every_element_matrix():
    """issue 26 item 1: the E3_* columns hold all a kernel needs: from L, the direction
    cosines and EA / L, GJ / L, E I_y / L^3, E I_z / L^3 alone, R^T k R is each element's
    stiffness of a skew tube (the interior element, global DOF) to round-off, and rho A,
    rho J_p its consistent mass."""
    t = tube(3, axis=AXIS, reference=REF, nodal_frames=False)
    e = 1  # the interior element: both nodes in global axes
    row = t.elem[e]
    L = row[beam3d.E3_L]
    r = row[beam3d.E3_R00:beam3d.E3_R22 + 1].reshape(3, 3)
    k = beam3d.stiffness_local(row[beam3d.E3_EA_L] * L, row[beam3d.E3_GJ_L] * L,
                               row[beam3d.E3_EIY_L3] * L**3, row[beam3d.E3_EIZ_L3] * L**3,
                               L)
    m = beam3d.mass_consistent_local(row[beam3d.E3_RHO_A], row[beam3d.E3_RHO_JP], L)
    rot = beam3d.block_rotation(r)
    for local, built in ((k, t.element_stiffness[e]), (m, t.element_mass[e])):
        assert np.abs(rot.T @ local @ rot - built).max() < 1e-12 * np.abs(built).max()
    t1 = row[beam3d.E3_T1:beam3d.E3_T1 + 9].reshape(3, 3)
    t2 = row[beam3d.E3_T2:beam3d.E3_T2 + 9].reshape(3, 3)
    assert np.array_equal(t1, r) and np.array_equal(t2, r)  # global frames: T_n = R
    assert t.elem.shape[1] == beam3d.N_ELEM3_COLS
    assert np.allclose(t.elem[:, beam3d.E3_X1:beam3d.E3_Z1 + 1], t.nodes[:-1], rtol=0,
                       atol=1e-15)


def test_bad_geometry_and_end_conditions_are_refused_in_one_line():
    """issue 26 item 1: a cross-section reference along the axis and an unknown end
    condition name are refused with one line naming what was expected and given."""
    with pytest.raises(ValueError, match=r"^reference vector \[0\.0, 0\.0, 2\.0\] is parallel "
                                         r"to the element axis \[0\.0, 0\.0, 1\.0\]: expected "
                                         r"one across it$"):
        direction_cosines([0.0, 0.0, 1.0], [0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match=r"^end condition 'twist': expected one of axial, "
                                         r"lateral, torsion, rotation$"):
        tube(2, top=("twist",))


def test_the_kernel_internal_force_is_the_assembled_stiffness():
    """issue 26 item 1: the njit f -= K u from the element table equals the assembled K
    applied to a random u to 1e-12 of |K| |u|, with nodal frames and with global DOF
    inside, on a skew tube of a non-circular section (all four DOF groups, both planes)."""
    sec = Section(SECTION.area, 0.8 * SECTION.second_moment_y, 1.6 * SECTION.second_moment_z,
                  SECTION.torsion_constant, SECTION.polar_moment)
    rng = np.random.default_rng(26)
    for nodal in (True, False):
        t = tube(6, axis=AXIS, reference=REF, section=sec, nodal_frames=nodal)
        u = rng.standard_normal(t.n_dof) * 1e-4
        load = rng.standard_normal(t.n_dof)
        f = load.copy()
        beam3d.internal_force(u, t.elem_nodes, t.elem, f)
        want = load - t.stiffness @ u
        scale = abs(t.stiffness).max() * np.abs(u).max()
        assert np.abs(f - want).max() < 1e-12 * scale


def test_the_vectorised_internal_force_is_the_kernels_bit_for_bit():
    """docs/performance.md "Issue 26: the dem3d-fe step": internal_force_lanes (the element
    table as structure of arrays, the loads vectorised across elements, then subtracted in
    the kernel's order) gives internal_force's f bit for bit, and so the assembled K u to
    1e-12 of |K| |u|: a skew tube of a non-circular section with nodal frames and with
    global DOF inside, 6 elements (one block of LANES, padded) and 37 (three); two such
    tubes numbered one after the other (a node gap between them, as assemble_tubes'); twice
    on the same table (its scratch rows overwritten)."""
    sec = Section(SECTION.area, 0.8 * SECTION.second_moment_y, 1.6 * SECTION.second_moment_z,
                  SECTION.torsion_constant, SECTION.polar_moment)
    rng = np.random.default_rng(27)
    for nodal in (True, False):
        for n in (6, 37):
            t = tube(n, axis=AXIS, reference=REF, section=sec, nodal_frames=nodal)
            other = tube(n + 3, axis=REF, reference=AXIS, section=sec, nodal_frames=nodal)
            k = t.stiffness
            cases = [(t.elem_nodes, t.elem, t.n_dof, k),
                     (np.vstack([t.elem_nodes, other.elem_nodes + t.nodes.shape[0]]),
                      np.vstack([t.elem, other.elem]), t.n_dof + other.n_dof,
                      sparse.block_diag([k, other.stiffness]).tocsr())]
            for elem_nodes, elem, n_dof, stiffness in cases:
                lanes = beam3d.element_lanes(elem, elem_nodes)
                assert lanes.size % (beam3d.LANES * beam3d.LANE_ROWS) == 0
                for _ in range(2):
                    u = rng.standard_normal(n_dof) * 1e-4
                    load = rng.standard_normal(n_dof)
                    want, got = load.copy(), load.copy()
                    beam3d.internal_force(u, elem_nodes, elem, want)
                    beam3d.internal_force_lanes(u, elem_nodes, lanes, got)
                    assert np.array_equal(got, want)
                    scale = abs(stiffness).max() * np.abs(u).max()
                    assert np.abs(got - (load - stiffness @ u)).max() < 1e-12 * scale
    with pytest.raises(ValueError, match="element_lanes: expected 6 elements") as err:
        beam3d.element_lanes(t.elem[:6], t.elem_nodes[:5])
    assert "\n" not in str(err.value)
