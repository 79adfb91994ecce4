"""2-D Euler-Bernoulli frame elements for the guides (docs/model.md section 4).

Each node carries three DOF in its own *nodal frame*: (axial, lateral, rotation), with the
axial direction along the stress-free guide's tangent at that node. Nodal frames make the
end conditions of a tilted guide end ("held sideways, free along the guide axis") plain
fixed DOFs. An element is straight between its nodes (chord angle beta); its local DOF are
(u1, w1, theta1, u2, w2, theta2) and the nodal-frame DOF map to them through a rotation
by (phi_node - beta).

The stress-free reference centre line inside an element is *curved*: the cubic Hermite
interpolant of the nodal positions and nodal tangents (local slopes tan(phi - beta)). The
contact search and the work-consistent load vectors use the same Hermite shape functions
for the reference shape and for the displacement, so a bead resting on the curved guide
sees no polygon facets (a chord would sag by ~40 um at the default mesh, far more than a
contact overlap). The stiffness is the straight element's (a shallow-element
approximation, exact in the limit of fine meshes).

Numpy functions here are set-up (run once per scene); the ``@njit`` ones are hot-path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import sparse

from granchain.core.lanes import INDEX_MASK, LANES, gather_node_dofs

# Columns of the float element table ``elem`` used by the kernels.
# E_EA, E_EI: the section's axial and bending stiffness; E_EA_L = EA / L and
# E_EI_L3 = EI / L^3, divided once here rather than every step (internal_force works in
# element axes with them, half the arithmetic of the assembled 6x6 element stiffness).
(E_X1, E_Y1, E_C, E_S, E_L, E_RC1, E_RS1, E_RC2, E_RS2, E_SL1, E_SL2, E_EA, E_EI, E_EA_L,
 E_EI_L3) = range(15)
N_ELEM_COLS = 15


def stiffness_local(ea: float, ei: float, length: float) -> np.ndarray:
    """6x6 Euler-Bernoulli frame stiffness in element-local DOF (u1, w1, t1, u2, w2, t2)."""
    L = length
    k = np.zeros((6, 6))
    a = ea / L
    k[0, 0] = k[3, 3] = a
    k[0, 3] = k[3, 0] = -a
    b = ei / L**3
    idx = (1, 2, 4, 5)
    kb = b * np.array([[12, 6 * L, -12, 6 * L],
                       [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                       [-12, -6 * L, 12, -6 * L],
                       [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    k[np.ix_(idx, idx)] = kb
    return k


def mass_consistent_local(rho_a: float, length: float) -> np.ndarray:
    """6x6 consistent mass (linear axial, Hermite cubic transverse) in element-local DOF."""
    L = length
    m = np.zeros((6, 6))
    ma = rho_a * L / 6.0
    m[0, 0] = m[3, 3] = 2 * ma
    m[0, 3] = m[3, 0] = ma
    idx = (1, 2, 4, 5)
    mb = rho_a * L / 420.0 * np.array([[156, 22 * L, 54, -13 * L],
                                       [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                                       [54, 13 * L, 156, -22 * L],
                                       [-13 * L, -3 * L * L, -22 * L, 4 * L * L]])
    m[np.ix_(idx, idx)] = mb
    return m


def mass_lumped_local(rho_a: float, length: float) -> np.ndarray:
    """HRZ lumped mass: m/2 per node in both translations, rotation inertia m L^2 / 78.

    HRZ scales the consistent diagonal so the translational terms add up to the element
    mass: the rotational term becomes (4 L^2 / 420) (420 / 312) m = m L^2 / 78.
    The translational part is isotropic, so it is the same in any frame.
    """
    m = rho_a * length
    return np.diag([0.5 * m, 0.5 * m, m * length**2 / 78.0] * 2)


def node_to_element(d1: float, d2: float) -> np.ndarray:
    """T with local = T @ nodal, for nodal frames at angles beta + d1, beta + d2."""
    t = np.eye(6)
    for k, d in ((0, d1), (3, d2)):
        c, s = math.cos(d), math.sin(d)
        t[k:k + 2, k:k + 2] = [[c, -s], [s, c]]
    return t


MASS_BANDWIDTH = 5  # half-bandwidth of M (and K) within a guide: nodes in order, 3 DOF each
DENSE_EIGEN_MAX = 400  # free DOF: at or below this, eigen problems use dense eigh


def mass_cholesky_banded(mass: sparse.spmatrix, free: np.ndarray, bandwidth: int
                         ) -> np.ndarray:
    """Lower banded Cholesky factor L (bandwidth + 1, n_dof) of the mass ``mass`` on the
    ``free`` DOF, the fixed DOF decoupled (their rows and columns the unit diagonal): scipy's
    ``cholesky_banded`` lower form, ``L[i, j]`` the entry (j + i, j), as ``mass_solve``
    applies it (``Frame.mass_cholesky_banded``; dem3d-fe's tubes, core.mass3d)."""
    from scipy.linalg import cholesky_banded

    n = free.shape[0]
    keep = sparse.diags(free.astype(float))
    m = (keep @ mass @ keep + sparse.diags((~free).astype(float))).tocoo()
    if m.nnz and np.abs(m.row - m.col).max() > bandwidth:
        raise ValueError("mass matrix is not banded: nodes must be numbered along guides")
    ab = np.zeros((bandwidth + 1, n))
    m = m.tocsr()
    for i in range(bandwidth + 1):
        ab[i, :n - i] = m.diagonal(-i)
    # C order, the lumped placeholder's: one numba type for both masses, one compile
    return np.ascontiguousarray(cholesky_banded(ab, lower=True))


def held_mass(mass_diagonal: np.ndarray, low: np.ndarray, dofs) -> np.ndarray:
    """(n_dof,) the mass diagonal with, at ``dofs``, the mass a spring on that DOF alone
    sees, 1 / (M^-1)_aa: unchanged when lumped (M^-1 is the inverse diagonal); with
    consistent mass larger than M_aa, since (M^-1)_aa >= 1 / M_aa, so M_aa would
    overestimate the held mass and underestimate the spring's frequency
    (core.top_plate.stick_bound takes this as its held mass; dem-fe's frame and
    dem3d-fe's tubes, ``low`` their mass_cholesky_banded factor, empty when lumped)."""
    if low.size == 0:
        return mass_diagonal
    from scipy.linalg import cho_solve_banded

    out = mass_diagonal.copy()
    for a in dofs:
        if mass_diagonal[a] > 0.0:
            e = np.zeros(mass_diagonal.shape[0])
            e[a] = 1.0
            out[a] = 1.0 / cho_solve_banded((low, True), e)[a]
    return out


@dataclass
class Frame:
    """One or more guides as a single FE model (block-diagonal), ready for the kernels.

    K and M are assembled as sparse (CSR) matrices: nothing of size n_dof^2 is ever formed.
    The kernels work element by element from ``element_stiffness`` / ``element_mass``.
    """

    nodes: np.ndarray  # (n_nodes, 2) reference positions
    node_angle: np.ndarray  # (n_nodes,) nodal frame angles (tangent of the reference line)
    elem_nodes: np.ndarray  # (n_el, 2) int
    elem: np.ndarray  # (n_el, N_ELEM_COLS) float table
    element_stiffness: np.ndarray  # (n_el, 6, 6) in nodal-frame DOF
    element_mass: np.ndarray  # (n_el, 6, 6) in nodal-frame DOF (lumped or consistent)
    stiffness: sparse.csr_matrix  # (n_dof, n_dof) assembled K
    mass: sparse.csr_matrix  # (n_dof, n_dof) assembled M
    free: np.ndarray  # (n_dof,) bool: False for fixed DOF
    guide_elems: np.ndarray  # (n_guides, 2) int: element range [first, last) of each guide
    lumped: bool

    @property
    def n_dof(self) -> int:
        return 3 * self.nodes.shape[0]

    def mass_diagonal(self) -> np.ndarray:
        """Diagonal of the assembled M, (n_dof,) (the whole of M for a lumped model)."""
        return self.mass.diagonal()

    def inverse_mass_diagonal(self) -> np.ndarray:
        """1 / M_aa on the free DOF, zero on fixed DOF (M^-1 itself for a lumped model)."""
        d = self.mass_diagonal()
        return np.where(self.free, 1.0 / np.where(d > 0, d, 1.0), 0.0)

    def mass_cholesky_banded(self) -> np.ndarray:
        """Lower banded Cholesky factor L (MASS_BANDWIDTH + 1, n_dof) of M on the free DOF.

        Fixed DOF are decoupled (their rows and columns replaced by the unit diagonal), so
        solving with a load that is zero on them gives zero there and M_ff^-1 f on the free
        DOF. ``L[i, j]`` is the factor's entry (j + i, j) (scipy's ``cholesky_banded``
        lower form); ``mass_solve`` applies it. Guides do not couple, so one factor of
        the block-diagonal M serves all of them.
        """
        return mass_cholesky_banded(self.mass, self.free, MASS_BANDWIDTH)

    def _dofs(self, guide: int | None) -> np.ndarray:
        """Indices of the free DOF, of one guide only if ``guide`` is given."""
        f = self.free.copy()
        if guide is not None:
            first, last = self.guide_elems[guide]
            lo, hi = 3 * self.elem_nodes[first, 0], 3 * self.elem_nodes[last - 1, 1] + 3
            f[:lo] = False
            f[hi:] = False
        return np.flatnonzero(f)

    def eigen(self, count: int | None = None, guide: int | None = None,
              method: str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """The lowest ``count`` (None: all) angular frequencies (rad/s, ascending) and mode
        shapes (M-orthonormal, zero on fixed DOF).

        ``guide``: only that guide's DOF (guides do not couple through the frame).
        ``method``: ``sparse`` (eigsh in shift-invert mode about 0), ``dense`` (eigh), or
        ``auto``: dense for all modes or at most DENSE_EIGEN_MAX free DOF, else sparse.
        """
        idx = self._dofs(guide)
        k = self.stiffness[idx][:, idx]
        m = self.mass[idx][:, idx]
        n = idx.size
        count = n if count is None else min(count, n)
        if method == "auto":
            method = "dense" if count == n or n <= DENSE_EIGEN_MAX else "sparse"
        if method == "dense" or count >= n - 1:  # eigsh finds at most n - 1 modes
            from scipy.linalg import eigh

            w2, vec = eigh(k.toarray(), m.toarray(), subset_by_index=(0, count - 1))
        elif method == "sparse":
            w2, vec = eigsh_lowest(k.tocsc(), m.tocsc(), count)
        else:
            raise ValueError(f"eigen: method must be auto, dense or sparse, not {method!r}")
        full = np.zeros((self.n_dof, vec.shape[1]))
        full[idx] = vec
        return np.sqrt(np.maximum(w2, 0.0)), full

    def max_frequency_bound(self) -> float:
        """An upper bound on omega_max: the largest element eigenvalue (Irons' bound), cheap.

        All elements at once: with M_e = L L^T, the eigenvalues of K_e x = w^2 M_e x are
        those of the symmetric L^-1 K_e L^-T.
        """
        low = np.linalg.cholesky(self.element_mass)
        a = np.linalg.solve(low, self.element_stiffness)  # L^-1 K
        a = np.linalg.solve(low, np.swapaxes(a, 1, 2))  # L^-1 K L^-T (K symmetric)
        w2 = np.linalg.eigvalsh(0.5 * (a + np.swapaxes(a, 1, 2)))
        return math.sqrt(max(float(w2.max()), 0.0))

    def max_frequency(self, method: str = "auto") -> float:
        """omega_max of the FE model (rad/s): the beam's own explicit stability limit is 2/omega.

        Sparse: eigsh in shift-invert mode about a shift just above Irons' bound, where the
        nearest eigenvalue is the largest; dense eigh at most DENSE_EIGEN_MAX free DOF.
        """
        idx = self._dofs(None)
        k = self.stiffness[idx][:, idx]
        m = self.mass[idx][:, idx]
        n = idx.size
        if method == "auto":
            method = "dense" if n <= DENSE_EIGEN_MAX else "sparse"
        if method == "dense" or n < 3:
            from scipy.linalg import eigh

            w2 = eigh(k.toarray(), m.toarray(), eigvals_only=True,
                      subset_by_index=(n - 1, n - 1))
        elif method == "sparse":
            from scipy.sparse.linalg import eigsh

            sigma = 1.01 * self.max_frequency_bound() ** 2
            w2 = eigsh(k.tocsc(), k=1, M=m.tocsc(), sigma=sigma, which="LM", v0=_start(n),
                       return_eigenvectors=False)
        else:
            raise ValueError(f"max_frequency: method must be auto, dense or sparse, not {method!r}")
        return float(math.sqrt(max(float(np.max(w2)), 0.0)))


def eigsh_lowest(k: sparse.csc_matrix, m: sparse.csc_matrix, count: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` lowest eigenpairs of K x = w^2 M x (K semi-definite, M definite).

    Shift-invert about sigma = 0: the eigenvalues nearest 0 are the lowest, each to
    relative accuracy (dense eigh's error is eps * w_max^2, which fine meshes make large
    against w_1^2). If K is singular (a guide free to move as a rigid body), a slightly
    negative shift instead.
    """
    from scipy.sparse.linalg import eigsh

    v0 = _start(k.shape[0])
    try:
        w2, vec = eigsh(k, k=count, M=m, sigma=0.0, which="LM", v0=v0)
    except RuntimeError:  # K exactly singular: factor K - sigma M with sigma < 0
        scale = float(k.diagonal().sum() / m.diagonal().sum())
        w2, vec = eigsh(k, k=count, M=m, sigma=-1e-8 * scale, which="LM", v0=v0)
    order = np.argsort(w2)
    return w2[order], vec[:, order]


def _start(n: int) -> np.ndarray:
    """A fixed Lanczos start vector: ARPACK's default is random, and results would differ
    between runs in the last digits (a scene must give the same run every time)."""
    return np.random.default_rng(12345).uniform(0.5, 1.5, n)


def build_frame(
    guides: list[tuple[np.ndarray, np.ndarray]],
    youngs_modulus: float,
    area: float,
    second_moment: float,
    density: float,
    lumped: bool = True,
    fixed: list[tuple[int, int]] | None = None,
) -> Frame:
    """Assemble guides given as (nodes (n, 2), tangent angles (n,)) lines of elements.

    ``fixed`` lists (node index within the frame, DOF 0 axial | 1 lateral | 2 rotation).
    """
    all_nodes, all_angles, en, rows, kes, mes, ranges = [], [], [], [], [], [], []
    base = 0
    for pts, ang in guides:
        pts = np.asarray(pts, float)
        ang = np.asarray(ang, float)
        first = len(en)
        for e in range(pts.shape[0] - 1):
            x1, x2 = pts[e], pts[e + 1]
            d = x2 - x1
            L = float(np.hypot(*d))
            beta = math.atan2(d[1], d[0])
            d1 = _wrap(ang[e] - beta)
            d2 = _wrap(ang[e + 1] - beta)
            t = node_to_element(d1, d2)
            kl = stiffness_local(youngs_modulus * area, youngs_modulus * second_moment, L)
            ml = (mass_lumped_local if lumped else mass_consistent_local)(density * area, L)
            kes.append(t.T @ kl @ t)
            mes.append(ml if lumped else t.T @ ml @ t)
            ea, ei = youngs_modulus * area, youngs_modulus * second_moment
            rows.append([x1[0], x1[1], math.cos(beta), math.sin(beta), L, math.cos(d1),
                         math.sin(d1), math.cos(d2), math.sin(d2), math.tan(d1), math.tan(d2),
                         ea, ei, ea / L, ei / (L * L * L)])
            en.append([base + e, base + e + 1])
        ranges.append([first, len(en)])
        all_nodes.append(pts)
        all_angles.append(ang)
        base += pts.shape[0]
    nodes = np.vstack(all_nodes)
    n_dof = 3 * nodes.shape[0]
    elem_nodes = np.array(en, dtype=np.int64)
    k_el = np.array(kes)
    m_el = np.array(mes)
    # COO triplets of every element matrix; duplicates (shared nodes) add up in tocsr()
    dofs = (3 * elem_nodes[:, :, None] + np.arange(3)).reshape(-1, 6)
    r_idx = np.repeat(dofs, 6, axis=1).ravel()  # entry (e, i, j) sits at (dofs[e, i], dofs[e, j])
    c_idx = np.tile(dofs, (1, 6)).ravel()
    k_glob = _assemble(k_el, r_idx, c_idx, n_dof)
    m_glob = _assemble(m_el, r_idx, c_idx, n_dof)
    free = np.ones(n_dof, dtype=bool)
    for node, dof in fixed or []:
        free[3 * node + dof] = False
    return Frame(nodes=nodes, node_angle=np.concatenate(all_angles), elem_nodes=elem_nodes,
                 elem=np.array(rows), element_stiffness=k_el, element_mass=m_el,
                 stiffness=k_glob, mass=m_glob, free=free,
                 guide_elems=np.array(ranges, dtype=np.int64), lumped=lumped)


def _assemble(ae: np.ndarray, rows: np.ndarray, cols: np.ndarray, n: int
              ) -> sparse.csr_matrix:
    out = sparse.coo_matrix((ae.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    out.eliminate_zeros()  # HRZ lumping: only the diagonal is stored
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# --- hot path ------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def hermite(xi: float):
    """Cubic Hermite shape functions on [0, 1] (H2, H4 to be multiplied by L) and d/dxi."""
    x2 = xi * xi
    x3 = x2 * xi
    h1 = 1.0 - 3.0 * x2 + 2.0 * x3
    h2 = xi - 2.0 * x2 + x3
    h3 = 3.0 * x2 - 2.0 * x3
    h4 = x3 - x2
    d1 = 6.0 * (x2 - xi)
    d2 = 1.0 - 4.0 * xi + 3.0 * x2
    d3 = -d1
    d4 = 3.0 * x2 - 2.0 * xi
    return h1, h2, h3, h4, d1, d2, d3, d4


@njit(cache=True, inline="always")
def _element_frame(e, elem_nodes, elem):
    """(first DOF of node 1, of node 2, cos and sin of node 1's and node 2's rotation from
    the nodal frame to the element's axes): T of ``_local_dofs``."""
    return (3 * elem_nodes[e, 0], 3 * elem_nodes[e, 1], elem[e, E_RC1], elem[e, E_RS1],
            elem[e, E_RC2], elem[e, E_RS2])


@njit(cache=True, inline="always")
def _local_dofs(e, u, elem_nodes, elem):
    """Element-local DOF (u1, w1, t1, u2, w2, t2) of element e from nodal-frame ``u``, as six
    numbers (no array: the hot paths keep them in registers)."""
    n1, n2, c1, s1, c2, s2 = _element_frame(e, elem_nodes, elem)
    a1 = u[n1]
    b1 = u[n1 + 1]
    a2 = u[n2]
    b2 = u[n2 + 1]
    return (c1 * a1 - s1 * b1, s1 * a1 + c1 * b1, u[n1 + 2],
            c2 * a2 - s2 * b2, s2 * a2 + c2 * b2, u[n2 + 2])


@njit(cache=True, inline="always")
def subtract_local(e, f, elem_nodes, elem, f0, f1, f2, f3, f4, f5):
    """f -= T^T (f0..f5): element-local nodal forces (the transpose of ``_local_dofs``)."""
    n1, n2, c1, s1, c2, s2 = _element_frame(e, elem_nodes, elem)
    f[n1] -= c1 * f0 + s1 * f1
    f[n1 + 1] -= c1 * f1 - s1 * f0
    f[n1 + 2] -= f2
    f[n2] -= c2 * f3 + s2 * f4
    f[n2 + 1] -= c2 * f4 - s2 * f3
    f[n2 + 2] -= f5


@njit(cache=True, inline="always")
def element_local_dofs(e, u, elem_nodes, elem, out):
    """``_local_dofs`` into ``out`` (6,)."""
    out[0], out[1], out[2], out[3], out[4], out[5] = _local_dofs(e, u, elem_nodes, elem)


@njit(cache=True)
def subtract_matrix_product(x, matrices, elem_nodes, scale, f):
    """f -= scale A x, A assembled from the element ``matrices`` (nodal-frame DOF, e.g. the
    stiffness or the mass), element by element; returns x . (scale A x)."""
    dot = 0.0
    for e in range(matrices.shape[0]):
        n1 = 3 * elem_nodes[e, 0]
        n2 = 3 * elem_nodes[e, 1]
        for i in range(6):
            gi = n1 + i if i < 3 else n2 + i - 3
            acc = 0.0
            for j in range(3):
                acc += matrices[e, i, j] * x[n1 + j] + matrices[e, i, j + 3] * x[n2 + j]
            f[gi] -= scale * acc
            dot += scale * acc * x[gi]
    return dot


@njit(cache=True)
def internal_force(u, elem_nodes, elem, f):
    """f -= K u, element by element (f holds the external loads on entry).

    The same K as the assembled ``element_stiffness = T^T k_local T``, applied as
    T^T (k_local (T u)): the local stiffness is sparse (axial pair, 4x4 bending block), so
    this costs about half the multiply-adds of the dense 6x6 product (and is the hot path
    of dem-fe).
    """
    for e in range(elem_nodes.shape[0]):
        length = elem[e, E_L]
        q0, q1, q2, q3, q4, q5 = _local_dofs(e, u, elem_nodes, elem)
        axial = elem[e, E_EA_L] * (q0 - q3)
        k = elem[e, E_EI_L3]
        w = q1 - q4
        shear = k * (12.0 * w + 6.0 * length * (q2 + q5))  # on w1; -shear on w2
        m1 = k * length * (6.0 * w + length * (4.0 * q2 + 2.0 * q5))
        m2 = k * length * (6.0 * w + length * (2.0 * q2 + 4.0 * q5))
        subtract_local(e, f, elem_nodes, elem, axial, shear, m1, -axial, -shear, m2)


# --- the same internal force, vectorised across elements ----------------------------------
#
# core.beam3d's scheme for the tubes (docs/performance.md "The internal force vectorised
# across elements"), in 2-D: ``internal_force_lanes`` computes internal_force's f -= K u
# bit for bit in three passes over a structure-of-arrays copy of the element table
# (``element_lanes``, built with the kernels' scratch, Dem2dWork.guide_lanes): (1) each
# element's six nodal DOF gathered into its lane, (2) every element's six nodal-frame end
# loads, with internal_force's operations in its order (plain multiplies and adds, no fma:
# the same floats), in a loop LLVM vectorises across elements (no index read from memory
# in it, every row at a constant distance in one array: no run-time alias check), (3) the
# loads subtracted from f element by element in internal_force's order (each f entry's
# subtractions in the same order; a node shared by consecutive elements kept in registers
# between them, stored once).
#
# The flat table: blocks of LANES elements, each block's rows LANES long (element e is lane
# e % LANES of block e // LANES; the last block padded with zero elements, whose loads are
# zero and never subtracted): the columns of ``elem`` the force reads, then six scratch
# rows, which hold the gathered DOF (node 1's three, node 2's three) and then, each lane
# overwriting its own, the end loads in the same order (13 rows where separate load rows
# would make 19: a smaller table, as fast alone).
(LANE_L, LANE_EA_L, LANE_EI_L3, LANE_RC1, LANE_RS1, LANE_RC2, LANE_RS2) = range(7)
LANE_DOF = 7
LANE_LOAD = LANE_DOF
LANE_ROWS = 13
_LANE_BLOCK = LANE_ROWS * LANES


@njit(cache=True, inline="always")  # inlined into dem2d_work: no compile of its own there
def element_lanes(elem, elem_nodes):
    """The flat structure-of-arrays table (and scratch) of ``internal_force_lanes`` for the
    element table ``elem`` (columns E_*) of elements ``elem_nodes``: njit, so that the
    kernels build it with their scratch (dem2d_work), about a microsecond for the paper's
    120 elements."""
    n_el = elem.shape[0]
    if elem_nodes.shape[0] != n_el or elem_nodes.shape[1] != 2:
        raise ValueError("element_lanes: expected two node indices for each row of elem")
    for e in range(n_el):
        for k in range(2):
            if elem_nodes[e, k] < 0 or 3 * elem_nodes[e, k] + 6 >= 2**31:
                raise ValueError("element_lanes: a node index outside [0, 2**31 / 3)")
    table = np.zeros((n_el + LANES - 1) // LANES * _LANE_BLOCK)
    for e in range(n_el):
        o = (e // LANES) * _LANE_BLOCK + e % LANES
        table[o + LANE_L * LANES] = elem[e, E_L]
        table[o + LANE_EA_L * LANES] = elem[e, E_EA_L]
        table[o + LANE_EI_L3 * LANES] = elem[e, E_EI_L3]
        table[o + LANE_RC1 * LANES] = elem[e, E_RC1]
        table[o + LANE_RS1 * LANES] = elem[e, E_RS1]
        table[o + LANE_RC2 * LANES] = elem[e, E_RC2]
        table[o + LANE_RS2 * LANES] = elem[e, E_RS2]
    return table


@njit(cache=True)
def internal_force_lanes(u, elem_nodes, lanes, f):
    """``internal_force(u, elem_nodes, elem, f)`` bit for bit (f -= K u), from
    ``lanes = element_lanes(elem, elem_nodes)``, whose scratch rows it overwrites. A table
    too short for ``elem_nodes`` (NO_LANES, say) raises ValueError."""
    ne = elem_nodes.shape[0]
    if lanes.shape[0] < (ne + LANES - 1) // LANES * _LANE_BLOCK:
        raise ValueError("internal_force_lanes: the lanes table is shorter than its "
                         "elements need: expected core.beam.element_lanes(elem, elem_nodes)")
    gather_node_dofs(u, elem_nodes, lanes, 3, _LANE_BLOCK, LANE_DOF)  # (1) gather
    t = lanes
    for b in range(lanes.shape[0] // _LANE_BLOCK):  # (2) the end loads, vectorised
        for lane in range(LANES):
            o = b * _LANE_BLOCK + lane
            g = o + LANE_DOF * LANES
            length = t[o + LANE_L * LANES]
            c1 = t[o + LANE_RC1 * LANES]
            s1 = t[o + LANE_RS1 * LANES]
            c2 = t[o + LANE_RC2 * LANES]
            s2 = t[o + LANE_RS2 * LANES]
            a1 = t[g]  # _local_dofs
            b1 = t[g + LANES]
            a2 = t[g + 3 * LANES]
            b2 = t[g + 4 * LANES]
            q0 = c1 * a1 - s1 * b1
            q1 = s1 * a1 + c1 * b1
            q2 = t[g + 2 * LANES]
            q3 = c2 * a2 - s2 * b2
            q4 = s2 * a2 + c2 * b2
            q5 = t[g + 5 * LANES]
            axial = t[o + LANE_EA_L * LANES] * (q0 - q3)  # internal_force
            k = t[o + LANE_EI_L3 * LANES]
            w = q1 - q4
            shear = k * (12.0 * w + 6.0 * length * (q2 + q5))
            m1 = k * length * (6.0 * w + length * (4.0 * q2 + 2.0 * q5))
            m2 = k * length * (6.0 * w + length * (2.0 * q2 + 4.0 * q5))
            f3 = -axial
            f4 = -shear
            h = o + LANE_LOAD * LANES  # subtract_local's operands, over the lane's DOF
            t[h] = c1 * axial + s1 * shear
            t[h + LANES] = c1 * shear - s1 * axial
            t[h + 2 * LANES] = m1
            t[h + 3 * LANES] = c2 * f3 + s2 * f4
            t[h + 4 * LANES] = c2 * f4 - s2 * f3
            t[h + 5 * LANES] = m2
    # (3) scatter, in internal_force's order. Node 2's new entries are held in registers
    # (p0, p1, p2 for the DOF from ``held``) and stored once the next element has
    # subtracted its node 1's, when that is the same node (consecutive elements of a
    # guide): one store and no store-to-load wait per shared entry, the same subtractions
    # in the same order (held entries are stored before f is touched anywhere else).
    held = -1
    p0 = p1 = p2 = 0.0
    for e in range(ne):
        n1 = (3 * elem_nodes[e, 0]) & INDEX_MASK
        n2 = (3 * elem_nodes[e, 1]) & INDEX_MASK
        o = ((e // LANES) * _LANE_BLOCK + e % LANES + LANE_LOAD * LANES) & INDEX_MASK
        if n1 == held:
            f[n1] = p0 - lanes[o]
            f[n1 + 1] = p1 - lanes[o + LANES]
            f[n1 + 2] = p2 - lanes[o + 2 * LANES]
        else:
            if held >= 0:
                f[held] = p0
                f[held + 1] = p1
                f[held + 2] = p2
            f[n1] -= lanes[o]
            f[n1 + 1] -= lanes[o + LANES]
            f[n1 + 2] -= lanes[o + 2 * LANES]
        p0 = f[n2] - lanes[o + 3 * LANES]
        p1 = f[n2 + 1] - lanes[o + 4 * LANES]
        p2 = f[n2 + 2] - lanes[o + 5 * LANES]
        held = n2
    if held >= 0:
        f[held] = p0
        f[held + 1] = p1
        f[held + 2] = p2


@njit(cache=True)
def quadratic_energy(x, matrices, elem_nodes) -> float:
    """(1/2) x^T A x, A assembled from the element ``matrices``, element by element: the
    strain energy for (u, the element stiffness), the kinetic energy for (v, the mass)."""
    total = 0.0
    for e in range(matrices.shape[0]):
        n1 = 3 * elem_nodes[e, 0]
        n2 = 3 * elem_nodes[e, 1]
        for i in range(6):
            x_i = x[n1 + i] if i < 3 else x[n2 + i - 3]
            acc = 0.0
            for j in range(3):
                acc += matrices[e, i, j] * x[n1 + j] + matrices[e, i, j + 3] * x[n2 + j]
            total += 0.5 * x_i * acc
    return total


@njit(cache=True)
def mass_solve(low, b):
    """b <- M^-1 b in place, M = L L^T with L lower banded (``Frame.mass_cholesky_banded``).

    Forward then back substitution, O(n_dof * bandwidth). The forward pass is by columns:
    each finished b[j] updates the w entries below it (independent updates, where a row's
    dot product is one dependent chain), each entry's subtractions in the same order as
    by rows, so the same floats (tests/core/test_mass3d.py), a fifth faster (56 to 45 us
    on dem3d-fe's paper tubes, benchmarks/bench_dem3d_step.py --consistent).
    """
    n = b.shape[0]
    w = low.shape[0] - 1
    for j in range(n):
        bj = b[j] / low[0, j]
        b[j] = bj
        for i in range(1, min(w, n - 1 - j) + 1):
            b[j + i] -= low[i, j] * bj
    for j in range(n - 1, -1, -1):
        s = b[j]
        for k in range(j + 1, min(n, j + w + 1)):
            s -= low[k - j, j] * b[k]
        b[j] = s / low[0, j]


@njit(cache=True)
def lumped_acceleration(fg, minv_diag, ga):
    """ga = M^-1 fg of a lumped mass: the inverse diagonal ``minv_diag`` (0 on fixed DOF)."""
    for a in range(fg.shape[0]):
        ga[a] = minv_diag[a] * fg[a]


@njit(cache=True)
def guide_acceleration(fg, minv_diag, mchol, lumped, ga):
    """ga = M^-1 fg on the free DOF, 0 on fixed DOF (where ``minv_diag`` is 0): the guides'
    and the 3-D tubes' accelerations.

    Lumped: the diagonal ``minv_diag``. Consistent: a banded solve with the Cholesky factor
    ``mchol`` (``Frame.mass_cholesky_banded``, core.mass3d for the tubes: fixed DOF
    decoupled, so their zeroed load gives zero acceleration).
    """
    if lumped:
        lumped_acceleration(fg, minv_diag, ga)
        return
    for a in range(fg.shape[0]):
        ga[a] = fg[a] if minv_diag[a] != 0.0 else 0.0
    mass_solve(mchol, ga)
