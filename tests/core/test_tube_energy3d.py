"""The 3-D tubes' strain energy by mechanism (core.beam3d.strain_energy_by_mechanism,
docs/model.md section 15.10): the four parts sum to the assembled 1/2 u^T K u, each pure
deformation puts its closed-form energy in its one part, and a tube turned about the chain
axis swaps the two bending parts. Every test: issue 26 item 4."""

from __future__ import annotations

import math

import numpy as np

from granchain import geometry3d
from granchain.core import beam3d
from granchain.core.beam3d import (
    STRAIN3_AXIAL,
    STRAIN3_BENDING_IN_PLANE,
    STRAIN3_BENDING_OUT_OF_PLANE,
    STRAIN3_TORSION,
    Section,
    build_curved_tube,
    build_tube,
    circular_section,
    shear_modulus,
    strain_energy_by_mechanism,
)

R, R_G = 9.53e-3, 6.35e-3  # the paper's bead and PTFE rod (configs/paper.yaml)
N, DELTA = 21, 40.5e-3
E, NU, RHO = 0.5e9, 0.46, 2200.0  # any: the tests compare energies
AREA, SECOND = math.pi * R_G**2, math.pi * R_G**4 / 4.0
SECTION = circular_section(AREA, SECOND)
# an elliptical-like section: unequal bending stiffnesses, for the exactness of the sum
SKEW_SECTION = Section(AREA, 0.6 * SECOND, 1.7 * SECOND, 1.9 * SECOND, 2.3 * SECOND)
PLANE_NORMAL = np.array([0.0, 0.0, 1.0])  # the chain's plane x-y
CHAIN_AXIS = np.array([0.0, 1.0, 0.0])


def _parts(tube: beam3d.Tube, u: np.ndarray) -> np.ndarray:
    out = np.full(beam3d.N_STRAIN3, np.nan)
    strain_energy_by_mechanism(u, tube.elem_nodes, tube.elem, PLANE_NORMAL, out)
    return out


def _quadratic(tube: beam3d.Tube, u: np.ndarray) -> float:
    return 0.5 * float(u @ (tube.stiffness @ u))


def _holder_tube(per_side: int, section: Section, k: int = 0) -> beam3d.Tube:
    holder = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, 12, per_side,
                                     math.radians(45.0) if per_side == 2 else 0.0)
    return geometry3d.tube_from_line(holder.tubes[k], E, NU, section, RHO)


def _block_energies(tube: beam3d.Tube, u: np.ndarray) -> tuple[float, float]:
    """The x-y and x-z bending blocks' 1/2 d^T k d summed over the elements, d = T u in
    element axes (numpy, from stiffness_local: independent of the njit function)."""
    xy = xz = 0.0
    for e, (a, b) in enumerate(tube.elem_nodes):
        row = tube.elem[e]
        t = beam3d.block_rotation_pair(
            row[beam3d.E3_T1:beam3d.E3_T1 + 9].reshape(3, 3),
            row[beam3d.E3_T2:beam3d.E3_T2 + 9].reshape(3, 3))
        d = t @ np.concatenate([u[6 * a:6 * a + 6], u[6 * b:6 * b + 6]])
        k = beam3d.stiffness_local(row[beam3d.E3_EA], row[beam3d.E3_GJ], row[beam3d.E3_EIY],
                                   row[beam3d.E3_EIZ], row[beam3d.E3_L])
        for idx, plane in ((beam3d.PLANE_XY, "xy"), (beam3d.PLANE_XZ, "xz")):
            idx = list(idx)
            energy = 0.5 * float(d[idx] @ k[np.ix_(idx, idx)] @ d[idx])
            if plane == "xy":
                xy += energy
            else:
                xz += energy
    return xy, xz


def test_the_four_parts_sum_to_the_assembled_strain_energy():
    """issue 26 item 4: on random displacements of geometry3d's curved holder tubes (the
    paper's sine at 40.5 mm; the 45 deg tubes, whose section axes are skewed to the chain's
    plane, and the in-plane ones), with a circular and a non-circular section, axial +
    torsion + in-plane + out-of-plane bending = 1/2 u^T K u of Tube.stiffness to 1e-12
    relative, every part >= 0 for the circular section; where the element's local z axis
    is the plane's normal (the in-plane tubes), the two bending parts are the x-y and x-z
    blocks' energies (numpy, stiffness_local) for either section."""
    rng = np.random.default_rng(26_4)
    for per_side in (2, 1):
        for section in (SECTION, SKEW_SECTION):
            tube = _holder_tube(per_side, section)
            for _ in range(3):
                u = rng.standard_normal(tube.n_dof) * 1e-3
                parts = _parts(tube, u)
                total = _quadratic(tube, u)
                assert abs(parts.sum() - total) <= 1e-12 * total
                if section is SECTION:
                    assert (parts >= 0.0).all()
                if per_side == 1:
                    xy, xz = _block_energies(tube, u)
                    assert abs(parts[STRAIN3_BENDING_IN_PLANE] - xy) <= 1e-12 * total
                    assert abs(parts[STRAIN3_BENDING_OUT_OF_PLANE] - xz) <= 1e-12 * total
                else:  # the skewed tubes: both bending parts carry energy
                    assert min(parts[STRAIN3_BENDING_IN_PLANE],
                               parts[STRAIN3_BENDING_OUT_OF_PLANE]) > 0.05 * total


def _straight_tube(reference: np.ndarray) -> beam3d.Tube:
    return build_tube(np.zeros(3), CHAIN_AXIS, 0.4, 8, E, NU, SECTION, RHO,
                      reference=reference)


def _dofs(tube: beam3d.Tube, disp, rot) -> np.ndarray:
    """Nodal-frame DOF of the global displacement disp(s) and rotation rot(s), s = y."""
    u = np.zeros(tube.n_dof)
    for n, (x, q) in enumerate(zip(tube.nodes, tube.node_frames, strict=True)):
        u[6 * n:6 * n + 3] = q @ disp(x[1])
        u[6 * n + 3:6 * n + 6] = q @ rot(x[1])
    return u


def test_pure_deformations_put_their_closed_form_energy_in_their_one_part():
    """issue 26 item 4: a straight tube of length L along the chain axis y, its section's
    reference axes along the plane's normal and skewed to it (reference (0.6, 0, 0.8):
    local y, z at 37 deg to x, z): a uniform stretch u = eps s e_y puts EA eps^2 L / 2 in
    the axial part, a uniform twist theta = k s e_y GJ k^2 L / 2 in the torsion part, a
    constant-curvature bending towards x (u = kappa s^2 / 2 e_x, theta = -kappa s e_z; the
    chain's plane) EI kappa^2 L / 2 in the in-plane part and the same towards z (u =
    kappa s^2 / 2 e_z, theta = kappa s e_x) in the out-of-plane part, each to 1e-10
    relative, the three other parts below 1e-10 of it (the cubic Hermite element is exact
    for these fields)."""
    length, eps, twist, kappa = 0.4, 1e-3, 0.05, 0.2
    g = shear_modulus(E, NU)
    zero = np.zeros(3)
    cases = (
        (STRAIN3_AXIAL, lambda s: eps * s * CHAIN_AXIS, lambda s: zero,
         E * AREA * eps**2 * length / 2.0),
        (STRAIN3_TORSION, lambda s: zero, lambda s: twist * s * CHAIN_AXIS,
         g * SECTION.torsion_constant * twist**2 * length / 2.0),
        (STRAIN3_BENDING_IN_PLANE, lambda s: np.array([kappa * s * s / 2.0, 0.0, 0.0]),
         lambda s: np.array([0.0, 0.0, -kappa * s]), E * SECOND * kappa**2 * length / 2.0),
        (STRAIN3_BENDING_OUT_OF_PLANE, lambda s: np.array([0.0, 0.0, kappa * s * s / 2.0]),
         lambda s: np.array([kappa * s, 0.0, 0.0]), E * SECOND * kappa**2 * length / 2.0),
    )
    for reference in (np.array([1.0, 0.0, 0.0]), np.array([0.6, 0.0, 0.8])):
        tube = _straight_tube(reference)
        for index, disp, rot, exact in cases:
            parts = _parts(tube, _dofs(tube, disp, rot))
            assert abs(parts[index] - exact) <= 1e-10 * exact
            assert np.abs(np.delete(parts, index)).max() <= 1e-10 * exact


def test_a_tube_turned_about_the_chain_axis_swaps_the_bending_parts():
    """issue 26 item 4: geometry3d's left 45 deg holder tube and the same tube turned by
    90 deg about the chain axis y (nodes, nodal frames and element axes turned by Q; the
    same nodal-frame DOF are the deformation turned by Q): the axial and torsion parts are
    unchanged and the in-plane and out-of-plane bending parts swap, to 1e-12 of the total,
    on random displacements."""
    holder = geometry3d.build_holder("sine", DELTA, N, R, R_G, 0.0, 12, 2,
                                     math.radians(45.0))
    line = holder.tubes[0]
    q = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # 90 deg about y
    tube = geometry3d.tube_from_line(line, E, NU, SECTION, RHO)
    turned = build_curved_tube(line.nodes @ q.T, line.frames @ q.T, E, NU, SECTION, RHO,
                               element_axes=line.element_frames() @ q.T)
    rng = np.random.default_rng(264)
    for _ in range(3):
        u = rng.standard_normal(tube.n_dof) * 1e-3
        a, b = _parts(tube, u), _parts(turned, u)
        tol = 1e-12 * a.sum()
        assert min(a[STRAIN3_BENDING_IN_PLANE], a[STRAIN3_BENDING_OUT_OF_PLANE]) > 0.05 * a.sum()
        for i, j in ((STRAIN3_AXIAL, STRAIN3_AXIAL), (STRAIN3_TORSION, STRAIN3_TORSION),
                     (STRAIN3_BENDING_IN_PLANE, STRAIN3_BENDING_OUT_OF_PLANE),
                     (STRAIN3_BENDING_OUT_OF_PLANE, STRAIN3_BENDING_IN_PLANE)):
            assert abs(b[i] - a[j]) <= tol


def test_an_element_along_the_normal_counts_all_its_bending_in_plane():
    """issue 26 item 4: a straight tube along the plane's normal z (its cross-section lies
    in the chain's plane, so every bending curvature is parallel to it): on random
    displacements the out-of-plane part is exactly 0 and the in-plane part is the whole
    bending energy, 1/2 u^T K u minus the axial and torsion parts, to 1e-12."""
    tube = build_tube(np.zeros(3), PLANE_NORMAL, 0.4, 6, E, NU, SECTION, RHO)
    u = np.random.default_rng(2604).standard_normal(tube.n_dof) * 1e-3
    parts = _parts(tube, u)
    total = _quadratic(tube, u)
    assert parts[STRAIN3_BENDING_OUT_OF_PLANE] == 0.0
    bending = total - parts[STRAIN3_AXIAL] - parts[STRAIN3_TORSION]
    assert abs(parts[STRAIN3_BENDING_IN_PLANE] - bending) <= 1e-12 * total
