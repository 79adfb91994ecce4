"""dem3d-fe's consistent tube mass (core.mass3d; docs/model.md section 15.14): the assembled
tubes' banded factor against the tubes' own M, the modes it gives against beam theory and
the lumped mass's, and the kernel's helpers against dense algebra. Every test: issue 26
item 1."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numba import njit
from scipy import sparse

from granchain.core.beam import guide_acceleration, held_mass, mass_solve
from granchain.core.beam3d import shear_modulus
from granchain.core.mass3d import (
    TUBE_MASS_BANDWIDTH,
    subtract_mass_damping,
    tube_kinetic,
)
from granchain.core.structs3d import assemble_tubes, grow_massless_dof
from tests.core.test_beam3d import NU, RHO, E, bending, bending_pairs, modes_by_class, rod, tube


def dense_mass(low: np.ndarray) -> np.ndarray:
    """L L^T from scipy's lower banded form."""
    n = low.shape[1]
    lower = np.zeros((n, n))
    for i in range(low.shape[0]):
        lower[np.arange(i, n), np.arange(n - i)] = low[i, :n - i]
    return lower @ lower.T


def kernel_tube(n: int, lumped: bool):
    """Two held tubes (tube(): clamped bottom, pinned top) assembled for the kernel, and the
    first as a Tube whose M is the one the kernel integrates (the factor's L L^T, or the
    diagonal)."""
    t = tube(n, lumped=lumped)
    a = assemble_tubes([t, t], [False, False])
    nd = t.n_dof
    m = np.diag(a.mass_diagonal[:nd]) if lumped else dense_mass(a.mass_cholesky)[:nd, :nd]
    return t, a, dataclasses.replace(t, mass=sparse.csr_matrix(m))


def test_the_kernels_consistent_mass_has_the_clamped_pinned_frames_modes():
    """issue 26 item 1: two held tubes of 40 elements with consistent mass, assembled as
    dem3d-fe's kernel takes them (core.mass3d's banded factor, half-bandwidth 11: one
    element's two nodes): L L^T is each tube's M on its free DOF (1e-12), the fixed DOF
    decoupled, nothing between the tubes; its first two bending modes in both planes equal
    beta_k L = 3.9266, 7.0686 within 1e-4 (measured 7e-8 and 7e-7), and the first axial and
    torsional modes the clamped-free bar's within 1e-4 (measured 6.4e-5), as
    tests/core/test_beam3d.py's modes test does for the tube's own M."""
    t, a, held = kernel_tube(40, lumped=False)
    nd = t.n_dof
    assert a.mass_cholesky.shape == (TUBE_MASS_BANDWIDTH + 1, 2 * nd)
    assert a.mass_cholesky.flags["C_CONTIGUOUS"]  # one numba type with the empty (0, 0)
    m = dense_mass(a.mass_cholesky)
    own = t.mass.toarray()
    own[~t.free] = 0.0
    own[:, ~t.free] = 0.0
    own[~t.free, ~t.free] = 1.0
    scale = np.abs(own).max()
    for block in (m[:nd, :nd], m[nd:, nd:]):
        assert np.abs(block - own).max() <= 1e-12 * scale
    assert np.abs(m[:nd, nd:]).max() == 0.0
    c_axial, c_torsion = math.sqrt(E / RHO), math.sqrt(shear_modulus(E, NU) / RHO)
    modes = modes_by_class(held, 14)
    pairs = bending_pairs(modes)
    for k in (1, 2):
        assert pairs[k - 1] == pytest.approx([bending(k)] * 2, rel=1e-4)
    assert len(modes["bend_xy"]) >= 2 and len(modes["bend_xz"]) >= 2  # both planes found
    assert modes["axial"][0] == pytest.approx(rod(1, c_axial), rel=1e-4)
    assert modes["torsion"][0] == pytest.approx(rod(1, c_torsion), rel=1e-4)


def test_the_consistent_bending_modes_converge_faster_than_the_lumped_ones():
    """issue 26 item 1: the kernel's mass at 8 and 16 elements: the first bending mode's
    error falls as h^4 with consistent mass (ratio above 15; measured 15.9) and as h^2 with
    the lumped diagonal (below 4.5; measured 4.05), and at 16 elements the consistent error
    is below a hundredth of the lumped one (measured 2.5e-6 against -5.8e-4). The axial and
    torsional modes (linear elements) converge as h^2 with either, with errors of the same
    size and opposite sign (+-(kh)^2 / 24): consistent mass does not speed those up."""
    c_axial, c_torsion = math.sqrt(E / RHO), math.sqrt(shear_modulus(E, NU) / RHO)
    err: dict[bool, list[np.ndarray]] = {False: [], True: []}
    for lumped in (False, True):
        for n in (8, 16):
            modes = modes_by_class(kernel_tube(n, lumped)[2], 14)
            err[lumped].append(np.array([bending_pairs(modes)[0, 0] / bending(1),
                                         modes["axial"][0] / rod(1, c_axial),
                                         modes["torsion"][0] / rod(1, c_torsion)]) - 1.0)
    consistent, lumped = err[False], err[True]
    assert consistent[0][0] / consistent[1][0] > 15.0
    assert 3.5 < lumped[0][0] / lumped[1][0] < 4.5
    assert abs(consistent[1][0]) < 1e-2 * abs(lumped[1][0])
    for k in (1, 2):  # axial, torsion: the same order, opposite signs
        assert 3.9 < consistent[0][k] / consistent[1][k] < 4.1
        assert consistent[1][k] == pytest.approx(-lumped[1][k], rel=1e-2)


def test_the_kernels_mass_helpers_are_the_dense_algebra():
    """issue 26 item 1: on two held consistent tubes of 6 elements with two massless slips
    appended (the top sliders'), against the dense M: the acceleration M_ff^-1 f on the free
    DOF and exactly zero on the others, (1/2) v^T M v, alpha M v and its power, and the
    held mass 1 / (M_ff^-1)_aa a stick spring sees (above 1 / M_aa's share: M_aa would
    understate its frequency); lumped (an empty factor) the diagonal's, exactly."""
    t = tube(6)
    a = grow_massless_dof(assemble_tubes([t, t], [False, False]), 2)
    low, minv = a.mass_cholesky, a.inverse_mass
    nd = minv.size
    free = minv > 0.0
    m = dense_mass(low)[np.ix_(free, free)]
    rng = np.random.default_rng(3)
    f = rng.standard_normal(nd)
    ga = np.zeros(nd)
    guide_acceleration(f, minv, low, False, ga)
    assert np.abs(ga[~free]).max() == 0.0
    np.testing.assert_allclose(ga[free], np.linalg.solve(m, f[free]), rtol=1e-10, atol=0.0)
    v = np.where(free, rng.standard_normal(nd), 0.0)
    y = np.zeros(nd)
    assert tube_kinetic(a.mass_diagonal, low, v, y) == pytest.approx(
        0.5 * v[free] @ m @ v[free], rel=1e-12)
    fg = f.copy()
    power = subtract_mass_damping(low, 0.3, v, y, fg)
    np.testing.assert_allclose(fg[free], f[free] - 0.3 * m @ v[free], rtol=1e-12, atol=1e-12)
    assert np.abs(fg[~free] - f[~free]).max() == 0.0
    assert power == pytest.approx(0.3 * v[free] @ m @ v[free], rel=1e-12)
    top = t.n_dof - 6  # tube 0's top node's axial DOF (free)
    held = held_mass(a.mass_diagonal, low, [top])
    index = int(np.flatnonzero(free).searchsorted(top))
    assert held[top] == pytest.approx(1.0 / np.linalg.inv(m)[index, index], rel=1e-12)
    assert held[top] < a.mass_diagonal[top]
    assert np.array_equal(np.delete(held, top), np.delete(a.mass_diagonal, top))
    lumped = assemble_tubes([tube(6, lumped=True)], [False])
    assert held_mass(lumped.mass_diagonal, lumped.mass_cholesky, [top]) is lumped.mass_diagonal
    v = np.where(lumped.inverse_mass > 0.0, rng.standard_normal(lumped.inverse_mass.size), 0.0)
    assert tube_kinetic(lumped.mass_diagonal, lumped.mass_cholesky, v, np.zeros(v.size)) == (
        sum(0.5 * lumped.mass_diagonal[k] * v[k] * v[k] for k in range(v.size)))


@njit(cache=True)
def _solve_by_rows(low, b):
    """core.beam.mass_solve before its forward pass went by columns: each row's dot
    product, then the back substitution."""
    n = b.shape[0]
    w = low.shape[0] - 1
    for j in range(n):
        s = b[j]
        for k in range(max(0, j - w), j):
            s -= low[j - k, k] * b[k]
        b[j] = s / low[0, j]
    for j in range(n - 1, -1, -1):
        s = b[j]
        for k in range(j + 1, min(n, j + w + 1)):
            s -= low[k - j, j] * b[k]
        b[j] = s / low[0, j]


def test_the_banded_solve_by_columns_is_the_solve_by_rows_bit_for_bit():
    """issue 26 item 1: core.beam.mass_solve's forward pass by columns does each entry's
    subtractions in the rows' order, so dem-fe's solve is unchanged: on dem-fe's consistent
    guides (half-bandwidth 5, scipy's Fortran-ordered factor) and on dem3d-fe's four
    consistent tubes (11, C-ordered), random loads give the same floats bit for bit."""
    from granchain.models import dem
    from granchain.models.dem3d_setup import holder_setup
    from tests.scenes import reduced_scene

    two = dem.setup(reduced_scene("dem-fe", guides__mass_matrix="consistent"), "dem-fe")
    three = holder_setup(reduced_scene("dem3d-fe", guides__mass_matrix="consistent"))
    rng = np.random.default_rng(7)
    for low in (two.model.guides.mass_cholesky, three.model.mass_cholesky):
        for _ in range(3):
            b = rng.standard_normal(low.shape[1])
            mine, rows = b.copy(), b.copy()
            mass_solve(low, mine)
            _solve_by_rows(low, rows)
            assert np.array_equal(mine, rows)
