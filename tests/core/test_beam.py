"""Euler-Bernoulli frame elements: statics and dynamics against beam theory
(docs/model.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.beam import (
    LANE_ROWS,
    build_frame,
    element_lanes,
    hermite,
    internal_force,
    internal_force_lanes,
    quadratic_energy,
)
from granchain.core.lanes import LANES, NO_LANES

E, R_G, RHO = 0.46e9, 6.35e-3, 4302.0
AREA = math.pi * R_G**2
INERTIA = 0.25 * math.pi * R_G**4


def line(length: float, elements: int, angle: float = 0.0, bow: float = 0.0):
    """Nodes and tangent angles of a straight (or gently bowed) line at ``angle``."""
    s = np.linspace(0.0, length, elements + 1)
    off = bow * np.sin(np.pi * s / length)
    slope = bow * np.pi / length * np.cos(np.pi * s / length)
    c, sn = math.cos(angle), math.sin(angle)
    nodes = np.column_stack([c * s - sn * off, sn * s + c * off])
    return nodes, angle + np.arctan(slope)


def solve_static(frame, load):
    f = frame.free
    u = np.zeros(frame.n_dof)
    u[f] = np.linalg.solve(frame.stiffness.toarray()[np.ix_(f, f)], load[f])
    return u


@pytest.mark.parametrize("angle", [0.0, 0.3, math.pi / 2])
@pytest.mark.parametrize("lumped", [True, False])
def test_cantilever_tip_load_matches_beam_theory(angle, lumped):
    length, n, p = 0.4, 10, 0.1
    frame = build_frame([line(length, n, angle)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=[(0, 0), (0, 1), (0, 2)])
    load = np.zeros(frame.n_dof)
    load[3 * n + 1] = p  # lateral (nodal frame) at the tip
    u = solve_static(frame, load)
    assert u[3 * n + 1] == pytest.approx(p * length**3 / (3 * E * INERTIA), rel=1e-9)
    assert u[3 * n + 2] == pytest.approx(p * length**2 / (2 * E * INERTIA), rel=1e-9)
    # the element-by-element kernels agree with the assembled matrix
    f = np.zeros(frame.n_dof)
    internal_force(u, frame.elem_nodes, frame.elem, f)
    assert np.allclose(-f, frame.stiffness @ u, atol=1e-12)
    strain = quadratic_energy(u, frame.element_stiffness, frame.elem_nodes)
    assert strain == pytest.approx(0.5 * u @ load)


def test_simply_supported_midspan_load():
    length, n, p = 0.4, 8, 0.2
    frame = build_frame([line(length, n)], E, AREA, INERTIA, RHO,
                        fixed=[(0, 0), (0, 1), (n, 1)])
    load = np.zeros(frame.n_dof)
    load[3 * (n // 2) + 1] = -p
    u = solve_static(frame, load)
    assert -u[3 * (n // 2) + 1] == pytest.approx(p * length**3 / (48 * E * INERTIA), rel=1e-9)


@pytest.mark.parametrize("lumped", [True, False])
def test_cantilever_first_frequency(lumped):
    length, n = 0.4, 40
    frame = build_frame([line(length, n, 0.7)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=[(0, 0), (0, 1), (0, 2)])
    w, _ = frame.eigen(1)
    exact = 1.875104069**2 / length**2 * math.sqrt(E * INERTIA / (RHO * AREA))
    assert w[0] == pytest.approx(exact, rel=1e-2)


def test_clamped_guided_first_frequency():
    """Default guide ends: bottom clamped; top held sideways, free axially and in rotation."""
    length, n = 0.4, 40
    frame = build_frame([line(length, n, math.pi / 2)], E, AREA, INERTIA, RHO,
                        fixed=[(0, 0), (0, 1), (0, 2), (n, 1)])
    w, _ = frame.eigen(1)
    exact = 3.926602312**2 / length**2 * math.sqrt(E * INERTIA / (RHO * AREA))
    assert w[0] == pytest.approx(exact, rel=1e-2)


def test_lumped_mass_and_rigid_body_modes():
    length, n = 0.4, 12
    frame = build_frame([line(length, n, 0.4, bow=0.02)], E, AREA, INERTIA, RHO)
    m = frame.mass.toarray()
    assert np.allclose(m, np.diag(np.diag(m)))  # HRZ: diagonal
    # a global translation costs no strain and carries the whole mass
    phi = frame.node_angle
    for dx, dy in ((1.0, 0.0), (0.0, 1.0)):
        u = np.zeros(frame.n_dof)
        u[0::3] = dx * np.cos(phi) + dy * np.sin(phi)  # nodal frames: axial, lateral
        u[1::3] = -dx * np.sin(phi) + dy * np.cos(phi)
        assert np.abs(frame.stiffness @ u).max() < 1e-9 * abs(frame.stiffness).max()
        total = RHO * AREA * np.hypot(*np.diff(frame.nodes, axis=0).T).sum()
        assert u @ m @ u == pytest.approx(total)


def test_hermite_shape_functions():
    for xi in np.linspace(0.0, 1.0, 11):
        h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
        assert h1 + h3 == pytest.approx(1.0)
        assert d1 + d3 == pytest.approx(0.0, abs=1e-12)
        assert h2 + h3 + h4 == pytest.approx(xi)  # linear field x = xi is interpolated exactly
    assert hermite(0.0)[:4] == (1.0, 0.0, 0.0, 0.0)
    assert hermite(1.0)[:4] == (0.0, 0.0, 1.0, 0.0)


def test_curved_reference_has_no_facets():
    """The Hermite reference line of a meshed arc stays on the arc (chords would sag ~ L^2/8rho)."""
    from granchain.core.guide_contact import curve_position

    rho_c, n = 0.36, 40
    ang = np.linspace(-0.5, 0.5, n + 1)
    nodes = np.column_stack([rho_c * np.cos(ang), rho_c * np.sin(ang)])
    frame = build_frame([(nodes, ang + math.pi / 2)], E, AREA, INERTIA, RHO)
    q = np.zeros(6)
    worst = 0.0
    for e in range(n):
        for xi in np.linspace(0, 1, 9):
            x, y = curve_position(e, xi, frame.elem, q)
            worst = max(worst, abs(math.hypot(x, y) - rho_c))
    chord_sag = (rho_c * 1.0 / n) ** 2 / (8 * rho_c)
    assert worst < 1e-4 * chord_sag


def _two_guides(lumped: bool, n: int = 12):
    """A curved and a straight guide in one frame, ends fixed as the dem-fe defaults."""
    fixed = [(0, 0), (0, 1), (0, 2), (n, 1), (n + 1, 0), (n + 1, 1), (n + 1, 2), (2 * n + 1, 1)]
    return build_frame([line(0.4, n, math.pi / 2, bow=0.03), line(0.35, n, 1.2)], E, AREA,
                       INERTIA, RHO, lumped=lumped, fixed=fixed)


def _dense_assembly(frame, ae):
    """The old dense assembly, element by element."""
    out = np.zeros((frame.n_dof, frame.n_dof))
    for e, (a, b) in enumerate(frame.elem_nodes):
        idx = np.r_[3 * a:3 * a + 3, 3 * b:3 * b + 3]
        out[np.ix_(idx, idx)] += ae[e]
    return out


@pytest.mark.parametrize("lumped", [True, False])
def test_sparse_assembly_equals_the_dense_one(lumped):
    frame = _two_guides(lumped)
    for sp, ae in ((frame.stiffness, frame.element_stiffness), (frame.mass, frame.element_mass)):
        assert sp.format == "csr"
        dense = _dense_assembly(frame, ae)
        assert np.allclose(sp.toarray(), dense, rtol=0, atol=1e-14 * np.abs(dense).max())
        assert sp.nnz <= 36 * frame.elem_nodes.shape[0]  # O(n_dof) storage
    if lumped:  # HRZ: only the diagonal is stored
        assert frame.mass.nnz == frame.n_dof
        assert np.array_equal(frame.mass_diagonal(),
                              np.diag(_dense_assembly(frame, frame.element_mass)))


@pytest.mark.parametrize("lumped", [True, False])
def test_sparse_eigen_matches_dense_and_beam_theory(lumped):
    """eigsh (shift-invert about 0) against dense eigh, and the cantilever's beta L."""
    from granchain.core.beam import DENSE_EIGEN_MAX

    length = 0.4
    fixed = [(0, 0), (0, 1), (0, 2)]
    # 30 elements: dense eigh is good to eps * w_max^2 / w^2 ~ 1e-9 here (it degrades with
    # the mesh: the shift-invert modes do not), so the two must agree
    small = build_frame([line(length, 30, 0.7)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=fixed)
    w_sparse, v_sparse = small.eigen(3, method="sparse")
    w_dense, v_dense = small.eigen(3, method="dense")
    assert np.allclose(w_sparse, w_dense, rtol=2e-8)
    m = small.mass.toarray()
    for k in range(3):  # the same modes (up to sign), M-normalised, zero on fixed DOF
        assert abs(v_sparse[:, k] @ m @ v_dense[:, k]) == pytest.approx(1.0, rel=1e-7)
        assert np.all(v_sparse[~small.free, k] == 0.0)
    # 200 elements (600 DOF): auto takes the sparse path; bending modes 1 to 3
    frame = build_frame([line(length, 200, 0.7)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=fixed)
    assert frame.free.sum() > DENSE_EIGEN_MAX
    w = frame.eigen(3)[0]
    assert np.array_equal(w, frame.eigen(3, method="sparse")[0])
    c = math.sqrt(E * INERTIA / (RHO * AREA)) / length**2
    for wk, beta_l in zip(w, (1.875104069, 4.694091133, 7.854757438), strict=True):
        assert wk == pytest.approx(beta_l**2 * c, rel=2e-4)
    # the highest frequency: sparse (shift just above Irons' bound) = dense <= the bound
    top = frame.max_frequency(method="sparse")
    assert top == pytest.approx(frame.max_frequency(method="dense"), rel=1e-9)
    assert frame.max_frequency_bound() >= top


def test_sparse_eigen_of_a_clamped_pinned_guide_per_guide():
    """Two guides in one frame: each guide's lowest mode on its own DOF (beta L = 3.9266)."""
    n = 150
    fixed = [(0, 0), (0, 1), (0, 2), (n, 1), (n + 1, 0), (n + 1, 1), (n + 1, 2), (2 * n + 1, 1)]
    frame = build_frame([line(0.4, n, math.pi / 2), line(0.3, n, math.pi / 2)], E, AREA,
                        INERTIA, RHO, fixed=fixed)
    for g, length in enumerate((0.4, 0.3)):
        w, vec = frame.eigen(1, guide=g)
        exact = 3.926602312**2 / length**2 * math.sqrt(E * INERTIA / (RHO * AREA))
        assert w[0] == pytest.approx(exact, rel=2e-4)
        other = slice(3 * (n + 1), None) if g == 0 else slice(0, 3 * (n + 1))
        assert np.all(vec[other] == 0.0)


def test_vectorised_irons_bound_equals_the_per_element_eigenvalues():
    from scipy.linalg import eigh

    for lumped in (True, False):
        frame = _two_guides(lumped)
        ref = max(eigh(k, m, eigvals_only=True)[-1]
                  for k, m in zip(frame.element_stiffness, frame.element_mass, strict=True))
        assert frame.max_frequency_bound() == pytest.approx(math.sqrt(ref), rel=1e-12)


def test_banded_consistent_mass_solve_equals_the_dense_solve():
    from granchain.core.beam import MASS_BANDWIDTH, guide_acceleration, mass_solve

    frame = _two_guides(lumped=False)
    low = frame.mass_cholesky_banded()
    assert low.shape == (MASS_BANDWIDTH + 1, frame.n_dof)
    f = np.random.default_rng(3).normal(size=frame.n_dof)
    m = frame.mass.toarray()
    free = frame.free
    ref = np.zeros(frame.n_dof)
    ref[free] = np.linalg.solve(m[np.ix_(free, free)], f[free])
    ga = np.zeros(frame.n_dof)
    guide_acceleration(f, frame.inverse_mass_diagonal(), low, False, ga)
    assert np.allclose(ga, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.all(ga[~free] == 0.0)  # fixed DOF do not accelerate
    x = np.where(free, f, 0.0)
    mass_solve(low, x)
    assert np.array_equal(x, ga)
    # lumped: the same kernel entry point is the diagonal
    lumped = _two_guides(lumped=True)
    guide_acceleration(f, lumped.inverse_mass_diagonal(), np.zeros((1, 1)), True, ga)
    assert np.allclose(ga[free], f[free] / lumped.mass_diagonal()[free], rtol=1e-15)


@pytest.mark.parametrize("lumped", [True, False])
def test_element_mass_products_equal_the_assembled_matrix(lumped):
    """Kinetic energy 1/2 v^T M v and the Rayleigh force alpha M v, element by element."""
    from granchain.core.dem2d import _rayleigh

    frame = _two_guides(lumped)
    v = np.random.default_rng(4).normal(size=frame.n_dof)
    mv = frame.mass @ v
    assert quadratic_energy(v, frame.element_mass, frame.elem_nodes) == pytest.approx(0.5 * v @ mv,
                                                                        rel=1e-13)
    alpha = 3.0
    fg = np.zeros(frame.n_dof)
    power = _rayleigh(v, np.array([alpha, 0.0, 0.0]), frame.element_stiffness, frame.elem_nodes,
                      frame.mass_diagonal(), frame.element_mass, lumped, fg)
    assert np.allclose(fg, -alpha * mv, rtol=0, atol=1e-13 * np.abs(alpha * mv).max())
    assert power == pytest.approx(alpha * v @ mv, rel=1e-13)


def test_internal_force_in_element_axes_equals_the_assembled_stiffness():
    # a curved guide pair (nodal frames turn against each chord): the element-axes kernel
    # applies exactly the assembled K, including the rotations of tilted guide ends
    from granchain.models import dem
    from tests.conftest import make_scene

    s = dem.setup(make_scene({}, mass=28.2e-3, offset=40.5e-3), "dem-fe")
    u = np.random.default_rng(3).normal(size=s.frame.n_dof) * 1e-4
    f = np.zeros(s.frame.n_dof)
    internal_force(u, s.frame.elem_nodes, s.frame.elem, f)
    expected = s.frame.stiffness @ u
    assert np.abs(-f - expected).max() < 1e-12 * np.abs(expected).max()


def _wide_values(rng, n):
    """n floats of either sign over 10^-310 (subnormal) to 10^100, with zeros of both signs."""
    out = rng.choice([-1.0, 1.0], n) * rng.uniform(1.0, 10.0, n) * 10.0 ** rng.integers(
        -310, 100, n).astype(float)
    out[rng.integers(0, n, max(1, n // 20))] = 0.0
    out[rng.integers(0, n, max(1, n // 20))] = -0.0
    return out


def test_the_vectorised_internal_force_is_the_kernels_bit_for_bit():
    """docs/performance.md "The guides' internal force vectorised across elements":
    internal_force_lanes (the element table as structure of arrays, the end loads
    vectorised across elements, then subtracted in the kernel's order) gives
    internal_force's f bit for bit (signed zeros and subnormals included) on the paper
    frame's table as the kernels' work arrays hold it (dem2d_work: 120 elements, 7.5 blocks
    of LANES, the last one padded), on a two-guide frame of 2 x 8 (one full block) and
    2 x 13 elements (26: the second block padded), the same elements in reverse (no node
    shared by consecutive elements: the scatter holds nothing over) and one element alone;
    u and the loads f starts from random over 10^-310 to 10^100 of either sign, twice on
    the same table (its scratch rows overwritten). A table shorter than its elements need,
    and node indices that are not two an element, are refused in one line."""
    from granchain.core.dem2d import dem2d_work
    from granchain.models import dem
    from tests.conftest import make_scene

    s = dem.setup(make_scene({}, mass=28.2e-3, offset=40.5e-3), "dem-fe")
    paper = s.frame
    assert paper.elem.shape[0] == 120 and 120 % LANES
    work = dem2d_work(s.geometry.beads.shape[0], paper.n_dof, s.model.guides)
    cases = [(paper.elem_nodes, paper.elem, work.guide_lanes)]
    for n in (8, 13):
        frame = _two_guides(True, n)
        cases.append((frame.elem_nodes, frame.elem, None))
        cases.append((frame.elem_nodes[::-1].copy(), frame.elem[::-1].copy(), None))
        cases.append((frame.elem_nodes[3:4].copy(), frame.elem[3:4].copy(), None))
    rng = np.random.default_rng(25)
    for elem_nodes, elem, lanes in cases:
        if lanes is None:
            lanes = element_lanes(elem, elem_nodes)
        n_el = elem.shape[0]
        assert lanes.size == -(-n_el // LANES) * LANES * LANE_ROWS
        n_dof = 3 * int(elem_nodes.max()) + 3
        for _ in range(2):
            u = _wide_values(rng, n_dof)
            load = _wide_values(rng, n_dof)
            want, got = load.copy(), load.copy()
            internal_force(u, elem_nodes, elem, want)
            internal_force_lanes(u, elem_nodes, lanes, got)
            assert np.all(np.isfinite(want)) and np.any(want != load)
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    with pytest.raises(ValueError, match="expected core.beam.element_lanes") as err:
        internal_force_lanes(u, elem_nodes, NO_LANES, got)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="element_lanes: expected two node indices") as err:
        element_lanes(paper.elem[:2], paper.elem_nodes[:3])
    assert "\n" not in str(err.value)
