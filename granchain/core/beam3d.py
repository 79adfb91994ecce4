"""3-D Euler-Bernoulli frame elements and a tube of them, straight (docs/model.md section
15.2) or along a curved reference centre line (section 15.6: build_curved_tube, and
geometry3d.tube_from_line for a holder's tube; core.beam's nodal frames and curved Hermite
reference in 3-D); issue 26 item 1. The dem3d-fe level's tubes; dem-fe keeps core.beam's
2-D element.

Conventions follow core.beam: SI floats in, arrays out, no units; element properties in a
float table ``elem`` (columns E3_*); element matrices in *nodal-frame* DOF, so the end
conditions of a tube along any direction are plain fixed DOF.

Each node carries six DOF (u, v, w, theta_x, theta_y, theta_z). In element axes x runs
from node 1 to node 2, y is the reference vector's part across x, z = x cross y. Bending
in the x-y plane (v, theta_z = dv/dx) uses E I_z and has core.beam's sign pattern; in the
x-z plane (w, theta_y = -dw/dx, right-handed) E I_y, with the coupling terms' signs
flipped. Torsion theta_x: G J / L; no bending rotary inertia (Euler-Bernoulli, as core.beam),
the torsional rotary inertia rho J_p L is kept (without it torsion would have no mass).

Numpy functions here are set-up (run once per scene); ``internal_force`` is the hot path
the dem3d-fe level will call (njit, from the E3_* columns alone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import sparse

from granchain.core.fused import fma
from granchain.core.lanes import INDEX_MASK, LANES, gather_node_dofs

# Columns of the float element table ``elem``: node 1's position, the length, the element
# axes' direction cosines (row-major, rows = x, y, z axes in global coordinates), the
# section stiffnesses and masses per length, the stiffnesses divided once by L or L^3 (as
# core.beam's E_EA_L, E_EI_L3: for a kernel working in element axes), and from E3_T1, E3_T2
# on the 3x3 rotations (row-major) from node 1's and node 2's frame to the element axes
# (R Q_n^T; core.beam's E_RC1..E_RS2): local = T_n nodal, for translations and rotations;
# from E3_SY1 the curved reference's slopes in the chord axes at node 1 and node 2, dy/dx
# and dz/dx of the nodal tangent (core.beam's E_SL1, E_SL2 in both bending planes; zero on
# a straight tube: section 15.6).
(E3_X1, E3_Y1, E3_Z1, E3_L, E3_R00, E3_R01, E3_R02, E3_R10, E3_R11, E3_R12, E3_R20, E3_R21,
 E3_R22, E3_EA, E3_GJ, E3_EIY, E3_EIZ, E3_RHO_A, E3_RHO_JP, E3_EA_L, E3_GJ_L, E3_EIY_L3,
 E3_EIZ_L3) = range(23)
E3_T1 = 23
E3_T2 = 32
E3_SY1, E3_SZ1, E3_SY2, E3_SZ2 = 41, 42, 43, 44
N_ELEM3_COLS = 45

DOF_PER_NODE = 6
# End conditions by name, as DOF indices of a node's frame (axial along the tube):
# guides.bottom_fixed / top_fixed of dem-fe in 3-D terms.
END_DOFS: dict[str, tuple[int, ...]] = {
    "axial": (0,),  # u along the tube
    "lateral": (1, 2),  # both translations across it
    "torsion": (3,),  # theta_x, the twist
    "rotation": (4, 5),  # both bending rotations
}


@dataclass(frozen=True)
class Section:
    """A beam cross-section: m^2, m^4 (principal second moments about local y and z, the
    St-Venant torsion constant J and the polar moment J_p = I_y + I_z of the rotary
    inertia)."""

    area: float
    second_moment_y: float
    second_moment_z: float
    torsion_constant: float
    polar_moment: float


def circular_section(area: float, second_moment: float) -> Section:
    """A solid or hollow circular section from its A and I (scene.Guides.area and
    .second_moment, the same dem-fe's beams take): I_y = I_z = I, and J = J_p = 2 I, exact
    St-Venant torsion for a circle or a circular tube (no warping)."""
    return Section(area, second_moment, second_moment, 2.0 * second_moment,
                   2.0 * second_moment)


def shear_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """G = E / (2 (1 + nu)) of an isotropic material."""
    return youngs_modulus / (2.0 * (1.0 + poisson_ratio))


def _bending_block(k: float, length: float, sign: float) -> np.ndarray:
    """(EI / L^3) times the Hermite bending stiffness of DOF (w1, t1, w2, t2); ``sign`` -1
    where the rotation is -dw/dx (the x-z plane)."""
    L = length
    s = sign
    return k * np.array([[12.0, s * 6 * L, -12.0, s * 6 * L],
                         [s * 6 * L, 4 * L * L, -s * 6 * L, 2 * L * L],
                         [-12.0, -s * 6 * L, 12.0, -s * 6 * L],
                         [s * 6 * L, 2 * L * L, -s * 6 * L, 4 * L * L]])


def _hermite_mass_block(m: float, length: float, sign: float) -> np.ndarray:
    """(m / 420) times the Hermite consistent mass of DOF (w1, t1, w2, t2), m = rho A L."""
    L = length
    s = sign
    return m / 420.0 * np.array([[156.0, s * 22 * L, 54.0, -s * 13 * L],
                                 [s * 22 * L, 4 * L * L, s * 13 * L, -3 * L * L],
                                 [54.0, s * 13 * L, 156.0, -s * 22 * L],
                                 [-s * 13 * L, -3 * L * L, -s * 22 * L, 4 * L * L]])


# Local DOF of the two bending planes, (w1, t1, w2, t2) in each: x-y (v, theta_z), sign +1;
# x-z (w, theta_y), sign -1; and the two-node pairs of the axial and torsion DOF.
PLANE_XY = (1, 5, 7, 11)
PLANE_XZ = (2, 4, 8, 10)
AXIAL = (0, 6)
TORSION = (3, 9)


def stiffness_local(ea: float, gj: float, eiy: float, eiz: float, length: float
                    ) -> np.ndarray:
    """12x12 Euler-Bernoulli frame stiffness in element-local DOF (u, v, w, tx, ty, tz) x 2."""
    L = length
    k = np.zeros((12, 12))
    for idx, c in ((AXIAL, ea / L), (TORSION, gj / L)):
        k[np.ix_(idx, idx)] = c * np.array([[1.0, -1.0], [-1.0, 1.0]])
    k[np.ix_(PLANE_XY, PLANE_XY)] = _bending_block(eiz / L**3, L, 1.0)
    k[np.ix_(PLANE_XZ, PLANE_XZ)] = _bending_block(eiy / L**3, L, -1.0)
    return k


def mass_consistent_local(rho_a: float, rho_jp: float, length: float) -> np.ndarray:
    """12x12 consistent mass: linear axial and torsion (rho J_p L / 6 [[2, 1], [1, 2]]),
    Hermite cubic in both bending planes; no bending rotary inertia (as core.beam)."""
    L = length
    m = np.zeros((12, 12))
    for idx, c in ((AXIAL, rho_a * L / 6.0), (TORSION, rho_jp * L / 6.0)):
        m[np.ix_(idx, idx)] = c * np.array([[2.0, 1.0], [1.0, 2.0]])
    m[np.ix_(PLANE_XY, PLANE_XY)] = _hermite_mass_block(rho_a * L, L, 1.0)
    m[np.ix_(PLANE_XZ, PLANE_XZ)] = _hermite_mass_block(rho_a * L, L, -1.0)
    return m


def mass_lumped_local(rho_a: float, rho_jp: float, length: float) -> np.ndarray:
    """HRZ lumped mass, core.beam's extended to 3-D: m/2 per node in each translation,
    m L^2 / 78 in each bending rotation, rho J_p L / 2 in the twist (HRZ scaling of the
    consistent torsion diagonal to the element's whole rotary inertia).

    Translations and the two bending rotations are isotropic across the axis, so the
    matrix is the same in any frame that shares the element's x axis.
    """
    m = rho_a * length
    rot = m * length**2 / 78.0
    node = [0.5 * m, 0.5 * m, 0.5 * m, 0.5 * rho_jp * length, rot, rot]
    return np.diag(node * 2)


def direction_cosines(axis: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """3x3 R whose rows are the element axes x, y, z in global coordinates (local = R
    global): x along ``axis``, y the part of ``reference`` across x (the cross-section's
    orientation: the I_z bending plane is x-y), z = x cross y.

    ``reference`` None: the global axis most nearly perpendicular to x (the first of the
    ties), so the choice is deterministic.
    """
    ex = np.asarray(axis, float)
    ex = ex / np.linalg.norm(ex)
    if reference is None:
        reference = np.eye(3)[int(np.argmin(np.abs(ex)))]
    ref = np.asarray(reference, float)
    ey = ref - ex * float(ref @ ex)
    norm = float(np.linalg.norm(ey))
    if norm <= 1e-8 * float(np.linalg.norm(ref)):
        raise ValueError(f"reference vector {ref.tolist()} is parallel to the element axis "
                         f"{ex.tolist()}: expected one across it")
    ey = ey / norm
    return np.vstack([ex, ey, np.cross(ex, ey)])


def block_rotation(r: np.ndarray) -> np.ndarray:
    """12x12 blockdiag(r, r, r, r): the translations and rotations of both nodes."""
    t = np.zeros((12, 12))
    for k in range(4):
        t[3 * k:3 * k + 3, 3 * k:3 * k + 3] = r
    return t


@dataclass
class Tube:
    """A 3-D tube of frame elements (build_tube: straight; build_curved_tube: curved),
    ready for eigen problems and for a kernel.

    Node DOF are in each node's frame ``node_frames[n]`` (rows = its axes in global
    coordinates): the tube's axes (nodal frames, core.beam's convention) or, with
    ``nodal_frames=False``, the global axes at interior nodes and the tube's at the two end
    nodes (where the end conditions are fixed DOF).
    """

    nodes: np.ndarray  # (n_nodes, 3) reference positions
    axes: np.ndarray  # (3, 3) the tube's axes (direction_cosines); curved: node 0's frame
    node_frames: np.ndarray  # (n_nodes, 3, 3) rows: a node's axes in global coordinates
    elem_nodes: np.ndarray  # (n_el, 2) int
    elem: np.ndarray  # (n_el, N_ELEM3_COLS) float table
    element_stiffness: np.ndarray  # (n_el, 12, 12) in nodal-frame DOF
    element_mass: np.ndarray  # (n_el, 12, 12) in nodal-frame DOF (lumped or consistent)
    stiffness: sparse.csr_matrix
    mass: sparse.csr_matrix
    free: np.ndarray  # (n_dof,) bool
    lumped: bool

    @property
    def n_dof(self) -> int:
        return DOF_PER_NODE * self.nodes.shape[0]

    def eigen(self, count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The lowest ``count`` (None: all) angular frequencies (rad/s, ascending) and mode
        shapes (M-orthonormal, zero on fixed DOF), by dense eigh on the free DOF (set-up
        sizes: a tube of 60 elements has 366 DOF)."""
        from scipy.linalg import eigh

        idx = np.flatnonzero(self.free)
        k = self.stiffness[idx][:, idx].toarray()
        m = self.mass[idx][:, idx].toarray()
        count = idx.size if count is None else min(count, idx.size)
        w2, vec = eigh(k, m, subset_by_index=(0, count - 1))
        full = np.zeros((self.n_dof, count))
        full[idx] = vec
        return np.sqrt(np.maximum(w2, 0.0)), full

    def max_frequency_bound(self) -> float:
        """Irons' bound on omega_max (rad/s): the largest element eigenvalue, as
        core.beam.Frame.max_frequency_bound."""
        low = np.linalg.cholesky(self.element_mass)
        a = np.linalg.solve(low, self.element_stiffness)
        a = np.linalg.solve(low, np.swapaxes(a, 1, 2))
        w2 = np.linalg.eigvalsh(0.5 * (a + np.swapaxes(a, 1, 2)))
        return math.sqrt(max(float(w2.max()), 0.0))


def end_dofs(names: tuple[str, ...] | list[str]) -> tuple[int, ...]:
    """The node-frame DOF indices of the named end conditions (keys of END_DOFS)."""
    out: list[int] = []
    for name in names:
        if name not in END_DOFS:
            raise ValueError(f"end condition {name!r}: expected one of "
                             f"{', '.join(END_DOFS)}")
        out.extend(END_DOFS[name])
    return tuple(sorted(set(out)))


def build_tube(
    start: np.ndarray,
    axis: np.ndarray,
    length: float,
    elements: int,
    youngs_modulus: float,
    poisson_ratio: float,
    section: Section,
    density: float,
    lumped: bool = True,
    reference: np.ndarray | None = None,
    bottom_fixed: tuple[str, ...] = (),
    top_fixed: tuple[str, ...] = (),
    nodal_frames: bool = True,
) -> Tube:
    """A straight tube from ``start`` along ``axis`` of ``elements`` equal elements.

    ``bottom_fixed`` / ``top_fixed``: END_DOFS names held at the start and end node, in the
    tube's axes (e.g. a clamp: all four; dem-fe's default top: ("lateral",)).
    """
    if elements < 1:
        raise ValueError(f"elements: expected at least 1, got {elements}")
    r = direction_cosines(axis, reference)
    n_nodes = elements + 1
    s = np.linspace(0.0, length, n_nodes)
    nodes = np.asarray(start, float)[None, :] + s[:, None] * r[0][None, :]
    frames = np.repeat((r if nodal_frames else np.eye(3))[None], n_nodes, axis=0)
    frames[0] = frames[-1] = r  # end conditions are the tube's DOF
    e_mod, g_mod = youngs_modulus, shear_modulus(youngs_modulus, poisson_ratio)
    ea, gj = e_mod * section.area, g_mod * section.torsion_constant
    eiy, eiz = e_mod * section.second_moment_y, e_mod * section.second_moment_z
    rho_a, rho_jp = density * section.area, density * section.polar_moment
    kes, mes, rows = [], [], []
    for e in range(elements):
        x1 = nodes[e]
        le = float(s[e + 1] - s[e])
        re = r  # straight: every element has the tube's axes, exactly (no round-off in T)
        # local = R_e global = R_e Q_n^T nodal: T maps nodal-frame DOF to element axes
        # a node in the tube's axes: T_n = I exactly, so a lumped matrix stays diagonal
        t1, t2 = (np.eye(3) if np.array_equal(q, re) else re @ q.T
                  for q in (frames[e], frames[e + 1]))
        t = block_rotation_pair(t1, t2)
        kl = stiffness_local(ea, gj, eiy, eiz, le)
        ml = (mass_lumped_local if lumped else mass_consistent_local)(rho_a, rho_jp, le)
        kes.append(t.T @ kl @ t)
        mes.append(t.T @ ml @ t)
        rows.append([*x1, le, *re.ravel(), ea, gj, eiy, eiz, rho_a, rho_jp, ea / le,
                     gj / le, eiy / le**3, eiz / le**3, *t1.ravel(), *t2.ravel(), 0.0, 0.0,
                     0.0, 0.0])
    return _finish_tube(nodes, r, frames, rows, kes, mes, lumped, bottom_fixed, top_fixed)


def _finish_tube(nodes: np.ndarray, axes: np.ndarray, frames: np.ndarray, rows: list,
                 kes: list, mes: list, lumped: bool, bottom_fixed: tuple[str, ...],
                 top_fixed: tuple[str, ...]) -> Tube:
    """Assemble a line of elements (node e to node e + 1) into a Tube; the end conditions
    in the end nodes' frames."""
    n_nodes = nodes.shape[0]
    elements = n_nodes - 1
    elem_nodes = np.column_stack([np.arange(elements), np.arange(1, n_nodes)]).astype(np.int64)
    k_el, m_el = np.array(kes), np.array(mes)
    n_dof = DOF_PER_NODE * n_nodes
    dofs = (DOF_PER_NODE * elem_nodes[:, :, None] + np.arange(DOF_PER_NODE)).reshape(-1, 12)
    r_idx = np.repeat(dofs, 12, axis=1).ravel()
    c_idx = np.tile(dofs, (1, 12)).ravel()
    free = np.ones(n_dof, dtype=bool)
    for node, names in ((0, bottom_fixed), (n_nodes - 1, top_fixed)):
        for d in end_dofs(names):
            free[DOF_PER_NODE * node + d] = False
    return Tube(nodes=nodes, axes=axes, node_frames=frames, elem_nodes=elem_nodes,
                elem=np.array(rows), element_stiffness=k_el, element_mass=m_el,
                stiffness=_assemble(k_el, r_idx, c_idx, n_dof),
                mass=_assemble(m_el, r_idx, c_idx, n_dof), free=free, lumped=lumped)


def _assemble(ae: np.ndarray, rows: np.ndarray, cols: np.ndarray, n: int
              ) -> sparse.csr_matrix:
    return sparse.coo_matrix((ae.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def build_curved_tube(
    nodes: np.ndarray,
    frames: np.ndarray,
    youngs_modulus: float,
    poisson_ratio: float,
    section: Section,
    density: float,
    lumped: bool = True,
    element_axes: np.ndarray | None = None,
    bottom_fixed: tuple[str, ...] = (),
    top_fixed: tuple[str, ...] = (),
) -> Tube:
    """A tube along a curved reference centre line (docs/model.md section 15.6): nodes
    (n, 3) and their frames (n, 3, 3; rows: the tangent, the section's reference vector,
    their cross product), the 3-D twin of core.beam.build_frame's nodal frames and curved
    Hermite reference.

    Element e runs along its chord; its axes are ``element_axes[e]`` (x along the chord;
    None: y the mean of the two nodes' reference vectors made perpendicular to it), so the
    section's orientation follows the nodal frames. Its reference centre line is the cubic
    Hermite interpolant of the nodal positions and tangents: in the chord axes the slopes
    dy/dx, dz/dx of each node's tangent (columns E3_SY1..E3_SZ2). The stiffness is the
    straight element's in the chord axes (the shallow-element approximation, as core.beam),
    rotated into the nodal frames by T_n = R_e Q_n^T; a lumped mass stays diagonal in the
    nodal frames (each node's twist inertia about its own tangent), as core.beam keeps the
    HRZ diagonal. End conditions are END_DOFS names in the end nodes' frames.
    """
    nodes = np.asarray(nodes, float)
    frames = np.asarray(frames, float)
    n_nodes = nodes.shape[0]
    if n_nodes < 2 or frames.shape != (n_nodes, 3, 3):
        raise ValueError(f"curved tube: expected n >= 2 nodes (n, 3) and their frames "
                         f"(n, 3, 3), got {nodes.shape} and {frames.shape}")
    e_mod, g_mod = youngs_modulus, shear_modulus(youngs_modulus, poisson_ratio)
    ea, gj = e_mod * section.area, g_mod * section.torsion_constant
    eiy, eiz = e_mod * section.second_moment_y, e_mod * section.second_moment_z
    rho_a, rho_jp = density * section.area, density * section.polar_moment
    kes, mes, rows = [], [], []
    for e in range(n_nodes - 1):
        chord = nodes[e + 1] - nodes[e]
        le = float(np.linalg.norm(chord))
        if element_axes is None:
            re = direction_cosines(chord, frames[e, 1] + frames[e + 1, 1])
        else:
            re = np.asarray(element_axes[e], float)
        t1, t2 = re @ frames[e].T, re @ frames[e + 1].T
        slopes = []
        for tn in (t1, t2):  # the node's tangent in the chord axes: column 0 of T_n
            if tn[0, 0] <= 0.0:
                raise ValueError(f"curved tube: node tangents turn by 90 deg or more from "
                                 f"element {e}'s chord: expected a finer mesh")
            slopes += [tn[1, 0] / tn[0, 0], tn[2, 0] / tn[0, 0]]
        t = block_rotation_pair(t1, t2)
        kl = stiffness_local(ea, gj, eiy, eiz, le)
        kes.append(t.T @ kl @ t)
        mes.append(mass_lumped_local(rho_a, rho_jp, le) if lumped
                   else t.T @ mass_consistent_local(rho_a, rho_jp, le) @ t)
        rows.append([*nodes[e], le, *re.ravel(), ea, gj, eiy, eiz, rho_a, rho_jp, ea / le,
                     gj / le, eiy / le**3, eiz / le**3, *t1.ravel(), *t2.ravel(), *slopes])
    return _finish_tube(nodes, frames[0].copy(), frames.copy(), rows, kes, mes, lumped,
                        bottom_fixed, top_fixed)


def block_rotation_pair(t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """12x12 blockdiag(t1, t1, t2, t2): node 1's and node 2's translations and rotations."""
    t = np.zeros((12, 12))
    for k, q in enumerate((t1, t1, t2, t2)):
        t[3 * k:3 * k + 3, 3 * k:3 * k + 3] = q
    return t


def reference_point(elem: np.ndarray, e: int, xi: float) -> tuple[np.ndarray, np.ndarray]:
    """The reference centre line of element e at xi (global) and its unit tangent: the
    cubic Hermite interpolant of the nodes' positions and tangents (section 15.6)."""
    row = elem[e]
    length = row[E3_L]
    r = row[E3_R00:E3_R22 + 1].reshape(3, 3)
    x2, x3 = xi * xi, xi * xi * xi
    h2, h4 = xi - 2 * x2 + x3, x3 - x2
    d2, d4 = 1 - 4 * xi + 3 * x2, 3 * x2 - 2 * xi
    local = np.array([xi * length, length * (h2 * row[E3_SY1] + h4 * row[E3_SY2]),
                      length * (h2 * row[E3_SZ1] + h4 * row[E3_SZ2])])
    tan = np.array([length, length * (d2 * row[E3_SY1] + d4 * row[E3_SY2]),
                    length * (d2 * row[E3_SZ1] + d4 * row[E3_SZ2])])
    return row[E3_X1:E3_Z1 + 1] + r.T @ local, r.T @ tan / np.linalg.norm(tan)


def reference_frame(tube: Tube, e: int, xi: float) -> np.ndarray:
    """The section's reference axes at (e, xi), rows as a node's frame: x the reference
    centre line's tangent, y the linear blend of the two nodes' reference vectors made
    perpendicular to it, so it is the nodal frame at either node (a circular section's
    stiffness does not depend on it; a non-circular one's bending planes do)."""
    _point, tan = reference_point(tube.elem, e, xi)
    n1, n2 = tube.elem_nodes[e]
    ref = (1.0 - xi) * tube.node_frames[n1, 1] + xi * tube.node_frames[n2, 1]
    return direction_cosines(tan, ref)


# --- hot path ------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _to_local(row, c, a0, a1, a2):
    """The 3-vector (a0, a1, a2) of a node's frame in element axes: T_n a, T_n from column
    ``c`` of the element table row."""
    return (fma(row[c], a0, fma(row[c + 1], a1, row[c + 2] * a2)),
            fma(row[c + 3], a0, fma(row[c + 4], a1, row[c + 5] * a2)),
            fma(row[c + 6], a0, fma(row[c + 7], a1, row[c + 8] * a2)))


@njit(cache=True, inline="always")
def _subtract_nodal(f, i, row, c, b0, b1, b2):
    """f[i:i + 3] -= T_n^T (b0, b1, b2): an element-axes 3-vector back to the node's frame."""
    f[i] -= fma(row[c], b0, fma(row[c + 3], b1, row[c + 6] * b2))
    f[i + 1] -= fma(row[c + 1], b0, fma(row[c + 4], b1, row[c + 7] * b2))
    f[i + 2] -= fma(row[c + 2], b0, fma(row[c + 5], b1, row[c + 8] * b2))


@njit(cache=True, inline="always")
def element_end_loads(row, u, n1, n2):
    """k_local (T u) of one element (its table row, its nodes' DOF from n1 and n2), in
    element axes: the axial force, the twist, the two shears and the end moments
    (axial, twist, shear_y, shear_z, my1, mz1, my2, mz2), node 1's; node 2's are the
    negated force and twist and its own moments."""
    length = row[E3_L]
    u1, v1, w1 = _to_local(row, E3_T1, u[n1], u[n1 + 1], u[n1 + 2])
    x1, y1, z1 = _to_local(row, E3_T1, u[n1 + 3], u[n1 + 4], u[n1 + 5])
    u2, v2, w2 = _to_local(row, E3_T2, u[n2], u[n2 + 1], u[n2 + 2])
    x2, y2, z2 = _to_local(row, E3_T2, u[n2 + 3], u[n2 + 4], u[n2 + 5])
    axial = row[E3_EA_L] * (u1 - u2)
    twist = row[E3_GJ_L] * (x1 - x2)
    # x-y plane (v, theta_z = dv/dx): core.beam's internal_force
    k = row[E3_EIZ_L3]
    d = v1 - v2
    shear_y = k * (12.0 * d + 6.0 * length * (z1 + z2))
    mz1 = k * length * (6.0 * d + length * (4.0 * z1 + 2.0 * z2))
    mz2 = k * length * (6.0 * d + length * (2.0 * z1 + 4.0 * z2))
    # x-z plane (w, theta_y = -dw/dx): the same with theta -> -theta_y
    k = row[E3_EIY_L3]
    d = w1 - w2
    shear_z = k * (12.0 * d - 6.0 * length * (y1 + y2))
    my1 = -k * length * (6.0 * d - length * (4.0 * y1 + 2.0 * y2))
    my2 = -k * length * (6.0 * d - length * (2.0 * y1 + 4.0 * y2))
    return axial, twist, shear_y, shear_z, my1, mz1, my2, mz2


@njit(cache=True)
def internal_force(u, elem_nodes, elem, f):
    """f -= K u, element by element (f holds the external loads on entry), u and f in the
    nodes' frames, six DOF per node.

    The same K as the assembled ``element_stiffness = T^T k_local T``, applied as
    T^T (k_local (T u)) with k_local's structure (axial and torsion pairs, two 4x4 bending
    blocks), from the element table alone, as core.beam.internal_force.
    """
    for e in range(elem_nodes.shape[0]):
        row = elem[e]
        n1 = 6 * elem_nodes[e, 0]
        n2 = 6 * elem_nodes[e, 1]
        axial, twist, shear_y, shear_z, my1, mz1, my2, mz2 = element_end_loads(row, u, n1, n2)
        _subtract_nodal(f, n1, row, E3_T1, axial, shear_y, shear_z)
        _subtract_nodal(f, n1 + 3, row, E3_T1, twist, my1, mz1)
        _subtract_nodal(f, n2, row, E3_T2, -axial, -shear_y, -shear_z)
        _subtract_nodal(f, n2 + 3, row, E3_T2, -twist, my2, mz2)


# --- the same internal force, vectorised across elements ----------------------------------
#
# internal_force is scalar code, about 19 ns an element on the AMD EPYC of
# docs/performance.md (section "Issue 26: the dem3d-fe step"). ``internal_force_lanes``
# computes the same f -= K u bit for bit in three passes over a structure-of-arrays copy of
# the element table (``element_lanes``, built once at set-up): (1) each element's nodal DOF
# gathered into the table's lanes, (2) every element's twelve nodal-frame end loads, each
# with exactly internal_force's operations in its order (so the same floats), in a loop
# over lanes that LLVM vectorises across elements (no index is read from memory in it, and
# every row is one array at a constant distance, so it needs no run-time alias check), (3)
# the loads subtracted from f element by element in internal_force's order (each entry of
# f gets the same subtractions in the same order: the same floats).
#
# The flat table: blocks of LANES elements, each block's rows LANES long (element e is lane
# e % LANES of block e // LANES; the last block padded with zero elements, whose loads are
# zero and never subtracted): the columns of ``elem`` the force reads, then the gathered
# DOF (node 1's six, node 2's six), then the end loads (node 1's six, node 2's six).
(LANE_L, LANE_EA_L, LANE_GJ_L, LANE_EIY_L3, LANE_EIZ_L3) = range(5)
LANE_T1 = 5
LANE_T2 = 14
LANE_DOF = 23
LANE_LOAD = 35
LANE_ROWS = 47
_LANE_COLUMNS = (E3_L, E3_EA_L, E3_GJ_L, E3_EIY_L3, E3_EIZ_L3, *range(E3_T1, E3_T1 + 9),
                 *range(E3_T2, E3_T2 + 9))
_LANE_BLOCK = LANE_ROWS * LANES


def element_lanes(elem: np.ndarray, elem_nodes: np.ndarray) -> np.ndarray:
    """The flat structure-of-arrays table (and scratch) of ``internal_force_lanes`` for the
    element table ``elem`` (columns E3_*) of elements ``elem_nodes`` (set-up, once)."""
    n_el = elem.shape[0]
    if elem_nodes.shape != (n_el, 2) or (n_el and (int(elem_nodes.min()) < 0 or 6 * int(
            elem_nodes.max()) + 12 >= 2**31)):
        raise ValueError(f"element_lanes: expected {n_el} elements' two node indices in "
                         f"[0, 2**31 / 6), got {elem_nodes.shape}")
    blocks = -(-n_el // LANES)
    table = np.zeros((blocks * LANES, LANE_ROWS))
    table[:n_el, :len(_LANE_COLUMNS)] = elem[:, list(_LANE_COLUMNS)]
    return np.ascontiguousarray(table.reshape(blocks, LANES, LANE_ROWS).transpose(0, 2, 1)
                                ).ravel()


@njit(cache=True, inline="always")
def _lane_to_local(t, o, c, a0, a1, a2):
    """_to_local of lane row offset ``o`` (T_n from lane row ``c``)."""
    return (fma(t[o + c * LANES], a0, fma(t[o + (c + 1) * LANES], a1,
                                          t[o + (c + 2) * LANES] * a2)),
            fma(t[o + (c + 3) * LANES], a0, fma(t[o + (c + 4) * LANES], a1,
                                                t[o + (c + 5) * LANES] * a2)),
            fma(t[o + (c + 6) * LANES], a0, fma(t[o + (c + 7) * LANES], a1,
                                                t[o + (c + 8) * LANES] * a2)))


@njit(cache=True, inline="always")
def _lane_nodal(t, o, c, k, b0, b1, b2):
    """Lane rows LANE_LOAD + k .. + 2 = T_n^T (b0, b1, b2): _subtract_nodal's operand."""
    t[o + (LANE_LOAD + k) * LANES] = fma(t[o + c * LANES], b0, fma(
        t[o + (c + 3) * LANES], b1, t[o + (c + 6) * LANES] * b2))
    t[o + (LANE_LOAD + k + 1) * LANES] = fma(t[o + (c + 1) * LANES], b0, fma(
        t[o + (c + 4) * LANES], b1, t[o + (c + 7) * LANES] * b2))
    t[o + (LANE_LOAD + k + 2) * LANES] = fma(t[o + (c + 2) * LANES], b0, fma(
        t[o + (c + 5) * LANES], b1, t[o + (c + 8) * LANES] * b2))


@njit(cache=True)
def internal_force_lanes(u, elem_nodes, lanes, f):
    """``internal_force(u, elem_nodes, elem, f)`` bit for bit (f -= K u), from
    ``lanes = element_lanes(elem, elem_nodes)``, whose scratch rows it overwrites. A table
    too short for ``elem_nodes`` (Dem3dModel.elem_lanes left empty) raises ValueError."""
    ne = elem_nodes.shape[0]
    if lanes.shape[0] < (ne + LANES - 1) // LANES * _LANE_BLOCK:
        raise ValueError("internal_force_lanes: the lanes table is shorter than its "
                         "elements need: expected core.beam3d.element_lanes(elem, elem_nodes)")
    gather_node_dofs(u, elem_nodes, lanes, 6, _LANE_BLOCK, LANE_DOF)  # (1) gather
    t = lanes
    for b in range(lanes.shape[0] // _LANE_BLOCK):  # (2) element_end_loads, vectorised
        for lane in range(LANES):
            o = b * _LANE_BLOCK + lane
            g = o + LANE_DOF * LANES
            length = t[o + LANE_L * LANES]
            u1, v1, w1 = _lane_to_local(t, o, LANE_T1, t[g], t[g + LANES], t[g + 2 * LANES])
            x1, y1, z1 = _lane_to_local(t, o, LANE_T1, t[g + 3 * LANES], t[g + 4 * LANES],
                                        t[g + 5 * LANES])
            u2, v2, w2 = _lane_to_local(t, o, LANE_T2, t[g + 6 * LANES], t[g + 7 * LANES],
                                        t[g + 8 * LANES])
            x2, y2, z2 = _lane_to_local(t, o, LANE_T2, t[g + 9 * LANES], t[g + 10 * LANES],
                                        t[g + 11 * LANES])
            axial = t[o + LANE_EA_L * LANES] * (u1 - u2)
            twist = t[o + LANE_GJ_L * LANES] * (x1 - x2)
            k = t[o + LANE_EIZ_L3 * LANES]
            d = v1 - v2
            shear_y = k * (12.0 * d + 6.0 * length * (z1 + z2))
            mz1 = k * length * (6.0 * d + length * (4.0 * z1 + 2.0 * z2))
            mz2 = k * length * (6.0 * d + length * (2.0 * z1 + 4.0 * z2))
            k = t[o + LANE_EIY_L3 * LANES]
            d = w1 - w2
            shear_z = k * (12.0 * d - 6.0 * length * (y1 + y2))
            my1 = -k * length * (6.0 * d - length * (4.0 * y1 + 2.0 * y2))
            my2 = -k * length * (6.0 * d - length * (2.0 * y1 + 4.0 * y2))
            _lane_nodal(t, o, LANE_T1, 0, axial, shear_y, shear_z)
            _lane_nodal(t, o, LANE_T1, 3, twist, my1, mz1)
            _lane_nodal(t, o, LANE_T2, 6, -axial, -shear_y, -shear_z)
            _lane_nodal(t, o, LANE_T2, 9, -twist, my2, mz2)
    for e in range(ne):  # (3) scatter, in internal_force's order
        n1 = (6 * elem_nodes[e, 0]) & INDEX_MASK
        n2 = (6 * elem_nodes[e, 1]) & INDEX_MASK
        o = ((e // LANES) * _LANE_BLOCK + e % LANES + LANE_LOAD * LANES) & INDEX_MASK
        for j in range(6):
            f[n1 + j] -= lanes[o + j * LANES]
        for j in range(6):
            f[n2 + j] -= lanes[o + (6 + j) * LANES]


# --- the strain energy by mechanism (sample times) ----------------------------------------

# Entries of strain_energy_by_mechanism's ``out`` (J): the tubes' strain energy split into
# its axial, torsion and two bending parts (docs/model.md section 15.10; issue 26 item 4).
STRAIN3_AXIAL, STRAIN3_TORSION, STRAIN3_BENDING_IN_PLANE, STRAIN3_BENDING_OUT_OF_PLANE = (
    range(4))
N_STRAIN3 = 4
# Below this sin^2 of the angle between an element's axis and the plane's normal, its
# cross-section lies in the plane: every bending direction is parallel to it.
_NORMAL_AXIS_SIN2 = 1e-20


@njit(cache=True, inline="always")
def _linear_product(f1, f2, g1, g2, length):
    """The integral over [0, L] of f g, f and g linear with end values f1, f2 and g1, g2."""
    return length / 6.0 * (2.0 * f1 * g1 + f1 * g2 + f2 * g1 + 2.0 * f2 * g2)


@njit(cache=True)
def strain_energy_by_mechanism(u, elem_nodes, elem, normal, out):
    """out[STRAIN3_*] = the strain energy 1/2 u^T K u of the elements' u (nodal-frame DOF, as
    ``internal_force``) split by mechanism: axial, torsion, bending in the plane whose unit
    normal is ``normal`` (global; the chain's plane x-y: (0, 0, 1); any length > 0), bending
    out of it. ``out`` (at least 4 floats) is overwritten; no allocation.

    Each element's local stiffness (``stiffness_local``) is block-diagonal in the local DOF
    d = T u: axial (u1, u2), torsion (theta_x1, theta_x2), the x-y and the x-z bending
    planes, so 1/2 d^T k d is the sum of the four blocks' energies exactly, and

        axial   EA / (2L) (u2 - u1)^2,     torsion   GJ / (2L) (theta_x2 - theta_x1)^2,
        bending 1/2 int_0^L (EI_z v''^2 + EI_y w''^2) dx

    (Hermite cubics: v'' and w'' are linear in x, so the integral is exact from their end
    values; it equals the two bending blocks' 1/2 d^T k d identically). The centre line's
    curvature vector c = v'' e_y + w'' e_z lies in the cross-section's plane (across the
    element axis e_x). The one direction of that plane parallel to the chain's plane is
    b = e_x x n / |e_x x n| (across e_x and n); o = e_x x b is the one across it, so (b, o)
    is an orthonormal basis of the section's plane, and c = (c.b) b + (c.o) o. The in-plane
    bending is the part whose curvature lies in the chain's plane (along b), the
    out-of-plane part the rest (along o). With the section's moment m = EI_z v'' e_y +
    EI_y w'' e_z (the bending energy density 1/2 m.c),

        in plane     1/2 int (m.b)(c.b) dx,      out of plane   1/2 int (m.o)(c.o) dx,

    which sum to 1/2 int m.c dx exactly (b, o orthonormal). For a circular section
    (EI_y = EI_z = EI, circular_section) m = EI c and the parts are EI/2 int (c.b)^2 and
    EI/2 int (c.o)^2: non-negative, independent of the section's reference axes (the split
    is the curvature's orthogonal projection, unique); the in-plane part is the energy of
    the rotation curvature theta' = e_x x c about o, the plane's normal made perpendicular
    to e_x (n itself for an element in the plane). When an element's local z (or y) axis is
    along n, the split is its two blocks' energies, for any section. An element along n
    (sin^2 of its angle to n below 1e-20) has its section in the chain's plane: all its
    bending is counted in plane.

    The elements are straight between their nodes (the chord axes, as internal_force: the
    shallow-element stiffness of the curved tube), so b and o are constant along each.
    """
    nn = math.sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2])
    g0, g1, g2 = normal[0] / nn, normal[1] / nn, normal[2] / nn
    for k in range(N_STRAIN3):
        out[k] = 0.0
    for e in range(elem_nodes.shape[0]):
        row = elem[e]
        n1 = 6 * elem_nodes[e, 0]
        n2 = 6 * elem_nodes[e, 1]
        length = row[E3_L]
        u1, v1, w1 = _to_local(row, E3_T1, u[n1], u[n1 + 1], u[n1 + 2])
        x1, y1, z1 = _to_local(row, E3_T1, u[n1 + 3], u[n1 + 4], u[n1 + 5])
        u2, v2, w2 = _to_local(row, E3_T2, u[n2], u[n2 + 1], u[n2 + 2])
        x2, y2, z2 = _to_local(row, E3_T2, u[n2 + 3], u[n2 + 4], u[n2 + 5])
        d = u2 - u1
        out[STRAIN3_AXIAL] += 0.5 * row[E3_EA_L] * d * d
        d = x2 - x1
        out[STRAIN3_TORSION] += 0.5 * row[E3_GJ_L] * d * d
        # end curvatures v'' (theta_z = v') and w'' (theta_y = -w') of the Hermite cubics
        inv2 = 1.0 / (length * length)
        d = 6.0 * (v2 - v1)
        cy1 = (d - length * (4.0 * z1 + 2.0 * z2)) * inv2
        cy2 = (-d + length * (2.0 * z1 + 4.0 * z2)) * inv2
        d = 6.0 * (w2 - w1)
        cz1 = (d + length * (4.0 * y1 + 2.0 * y2)) * inv2
        cz2 = (-d - length * (2.0 * y1 + 4.0 * y2)) * inv2
        iyy = _linear_product(cy1, cy2, cy1, cy2, length)
        iyz = _linear_product(cy1, cy2, cz1, cz2, length)
        izz = _linear_product(cz1, cz2, cz1, cz2, length)
        eiy, eiz = row[E3_EIY], row[E3_EIZ]
        # n in element axes: b = (0, -n_z, n_y) / p, o = (0, n_y, n_z) / p, p^2 = n_y^2 + n_z^2
        ny = row[E3_R10] * g0 + row[E3_R11] * g1 + row[E3_R12] * g2
        nz = row[E3_R20] * g0 + row[E3_R21] * g1 + row[E3_R22] * g2
        p2 = ny * ny + nz * nz
        if p2 <= _NORMAL_AXIS_SIN2:
            out[STRAIN3_BENDING_IN_PLANE] += 0.5 * (eiz * iyy + eiy * izz)
            continue
        byy, bzz, byz = nz * nz / p2, ny * ny / p2, -ny * nz / p2  # b_y^2, b_z^2, b_y b_z
        cross = (eiz + eiy) * byz * iyz
        out[STRAIN3_BENDING_IN_PLANE] += 0.5 * (eiz * byy * iyy + cross + eiy * bzz * izz)
        out[STRAIN3_BENDING_OUT_OF_PLANE] += 0.5 * (eiz * bzz * iyy - cross + eiy * byy * izz)
