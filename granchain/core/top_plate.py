"""The top plate: both guides' top ends clamped to one rigid plate held by the linkage's
springs (docs/model.md section 16).

The plate has three DOF, global (x, y, rotation) about the midpoint of the guides' reference
top ends, stored as one more node of the frame (``attach``: a pseudo-node after the guides'
nodes, frame angle 0, no element). Each guide's top node is a *slave*: its nodal-frame DOF
are u_s = T_s q, q the plate's DOF, so the plate and the two guides move as one structure.
The kernels treat the slaves by condensation: ``plate_forces`` gathers the slaves' nodal
forces onto the plate (f_q += T_s^T f_s) and adds the linkage springs; ``plate_accelerate``
solves the plate's 3 x 3 mass M_q = diag(M, M, J) + sum T_s^T M_s T_s (lumped M_s) and
scatters the slaves' accelerations T_s a_q. The assembled K, M reduced by the same T give
the coupled modes (``coupled_modes``).

In 3-D (dem3d-fe, docs/model.md section 15.13; ``attach3d``) the plate has six DOF, global
(x, y, z, rx, ry, rz) about the centre of the four tubes' reference top ends, each tube's
top node a slave with its six nodal-frame DOF. One table layout and one set of kernels
serve both: the table's header gives the plate's DOF count n (3 or 6), a slave's DOF being
n too.

Numpy functions are set-up (once per scene); the ``@njit`` ones are hot-path.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from scipy import sparse

from granchain.core.beam import Frame, held_mass

# the plate's DOF in 2-D (the pseudo-node's DOF 0, 1, 2) and in 3-D (0..5)
PLATE_X, PLATE_Y, PLATE_ROTATION = range(3)
PLATE3_X, PLATE3_Y, PLATE3_Z, PLATE3_RX, PLATE3_RY, PLATE3_RZ = range(6)
PLATE3_DOF = 6
# the plate table (float), for a plate of n DOF whose slaves carry n DOF each: the plate's
# first DOF, n, the number of slaves; then the springs on the plate's DOF (n; in 2-D the
# lateral on x and the rotational, none on y), M_q^-1 (n x n, row-major; zero rows and
# columns for a fixed DOF), the plate's products of inertia (its own mass less its diagonal,
# n x n: their kinetic energy, which the mass vector's diagonal does not hold; zero in 2-D),
# then per slave its first DOF and T_s (n x n, row-major). With consistent guide mass a tail
# follows (``coupling_tail``): the rows r of the coupling blocks, Y (r x n), the count c of
# the slaves' DOF, W (r x c) and Z^-1 (c x c), for plate_accelerate's solve of the reduced
# mass (docs/model.md section 16.1); a lumped plate's table has none
TP_BASE, TP_DOF, TP_SLAVES = range(3)
TP_SPRINGS = 3
NO_PLATE = np.zeros(0)


def _tp_minv(n: int) -> int:
    return TP_SPRINGS + n


def _tp_products(n: int) -> int:
    return TP_SPRINGS + n + n * n


def _tp_slave0(n: int) -> int:
    return TP_SPRINGS + n + 2 * n * n


def _tp_end(n: int, slaves: int) -> int:
    return _tp_slave0(n) + (1 + n * n) * slaves


def plate_table(base: int, springs: np.ndarray, minv: np.ndarray, products: np.ndarray,
                slave_dofs: list[int], transforms: np.ndarray,
                tail: np.ndarray | None = None) -> np.ndarray:
    """The plate table (TP_*) of a plate of n = len(springs) DOF from ``base``: its springs,
    M_q^-1 and products of inertia (n x n), each slave's first DOF and T_s (n x n), and
    with consistent guide mass the coupling ``tail`` (``coupling_tail``)."""
    n = len(springs)
    end = _tp_end(n, len(slave_dofs))
    table = np.zeros(end + (0 if tail is None else tail.size))
    if tail is not None:
        table[end:] = tail
    table[TP_BASE], table[TP_DOF], table[TP_SLAVES] = base, n, len(slave_dofs)
    table[TP_SPRINGS:TP_SPRINGS + n] = springs
    table[_tp_minv(n):_tp_minv(n) + n * n] = np.asarray(minv).ravel()
    table[_tp_products(n):_tp_slave0(n)] = np.asarray(products).ravel()
    for k, (d, t) in enumerate(zip(slave_dofs, transforms, strict=True)):
        at = _tp_slave0(n) + (1 + n * n) * k
        table[at] = d
        table[at + 1:at + 1 + n * n] = np.asarray(t).ravel()
    return table


def slave_transform(node: np.ndarray, angle: float, centre: np.ndarray) -> np.ndarray:
    """T_s: a slave node's nodal-frame DOF (axial, lateral, rotation) from the plate's
    (x, y, rotation): global displacement (x - phi dy, y + phi dx), rotation phi, with
    (dx, dy) the node's reference position from the plate's centre."""
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = float(node[0] - centre[0]), float(node[1] - centre[1])
    return np.array([[c, s, -c * dy + s * dx], [-s, c, s * dy + c * dx], [0.0, 0.0, 1.0]])


@dataclasses.dataclass
class PlateModel:
    """The plate attached to a frame: the table the kernels read, and its set-up data."""

    table: np.ndarray
    slaves: np.ndarray  # (n_slaves,) node indices
    transforms: np.ndarray  # (n_slaves, 3, 3)
    free: np.ndarray  # (3,) bool: the plate's DOF that move (y fixed with an axial top fixity)
    base: int  # the plate's first DOF


def attach(frame: Frame, top_nodes: list[int], mass: float, inertia: float,
           lateral_stiffness: float, rotational_stiffness: float,
           axial_fixed: bool) -> tuple[Frame, PlateModel]:
    """``frame`` with the plate as one more node, and the plate's kernel table. The guides'
    top nodes ``top_nodes`` become slaves (not free: the plate moves them)."""
    centre = frame.nodes[top_nodes].mean(axis=0)
    nodes = np.vstack([frame.nodes, centre])
    base = 3 * frame.nodes.shape[0]
    n_dof = base + 3
    plate_k = sparse.coo_matrix(([lateral_stiffness, 0.0, rotational_stiffness],
                                 ([base, base + 1, base + 2], [base, base + 1, base + 2])),
                                shape=(n_dof, n_dof))
    plate_m = sparse.coo_matrix(([mass, mass, inertia],
                                 ([base, base + 1, base + 2], [base, base + 1, base + 2])),
                                shape=(n_dof, n_dof))
    grow = sparse.eye(n_dof, frame.n_dof, format="csr")  # embeds the old DOF

    def extend(a: sparse.csr_matrix, extra: sparse.coo_matrix) -> sparse.csr_matrix:
        return (grow @ a @ grow.T + extra).tocsr()

    free = np.concatenate([frame.free, [True, not axial_fixed, True]])
    transforms = np.array([slave_transform(frame.nodes[n], frame.node_angle[n], centre)
                           for n in top_nodes])
    for n in top_nodes:
        free[3 * n:3 * n + 3] = False
    plate_free = free[base:].copy()
    own = np.diag([mass, mass, inertia])
    tail = None
    if frame.lumped:
        mdiag = frame.mass.diagonal()
        m_q = own.copy()
        for n, t in zip(top_nodes, transforms, strict=True):
            m_q += t.T @ np.diag(mdiag[3 * n:3 * n + 3]) @ t
    else:  # the reduced consistent mass: the plate's Schur complement (coupling_tail)
        moving = np.concatenate([frame.free, [False] * 3])
        m_q, tail = coupling_tail(grow @ frame.mass @ grow.T, moving,
                                  [3 * n for n in top_nodes], transforms, own)
    minv = np.zeros((3, 3))
    keep = np.flatnonzero(plate_free)
    minv[np.ix_(keep, keep)] = np.linalg.inv(m_q[np.ix_(keep, keep)])
    table = plate_table(base, np.array([lateral_stiffness, 0.0, rotational_stiffness]), minv,
                        np.zeros((3, 3)), [3 * n for n in top_nodes], transforms, tail)
    joined = dataclasses.replace(frame, nodes=nodes, node_angle=np.append(frame.node_angle, 0.0),
                                 stiffness=extend(frame.stiffness, plate_k),
                                 mass=extend(frame.mass, plate_m), free=free)
    return joined, PlateModel(table=table, slaves=np.array(top_nodes), transforms=transforms,
                              free=plate_free, base=base)


def coupling_tail(mass: sparse.spmatrix, moving: np.ndarray, slave_dofs: list[int],
                  transforms: np.ndarray, own: np.ndarray, solve_full=None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """With consistent guide mass: (S, the table's tail) of the reduced mass T^T M T
    (unknowns: the guides' moving DOF less the slaves, r, and the plate's q; u_s = T_s q):

        [[M_rr, C], [C^T, M_qq]],  C = M_rs T_s,  M_qq = own + sum T_s^T M_ss' T_s'

    solved by the plate's Schur complement S = M_qq - C^T Y, Y = M_rr^-1 C (precomputed),
    so a step is the banded solve and a rank-n correction: a_q = S^-1 (f_q - Y^T f),
    a_r = M_rr^-1 f_r - Y a_q (the caller's minv is S^-1 on the plate's free DOF).

    ``mass`` the guides' M (n_dof square, the plate's DOF without mass), ``moving`` the DOF
    that move (the slaves included), ``own`` the plate's own n x n mass. ``solve_full``:
    None when the kernel's banded factor is M_rr's (dem-fe: the slaves are not free in its
    frame); else x -> M_mm^-1 x on the moving DOF (dem3d-fe: its factor is the whole
    moving M, for the kinetic energy and the Rayleigh term), and the tail also carries
    W = M_mm^-1 E_s and Z^-1 = (E_s^T W)^-1, which take the slaves' part out of that
    solve: M_rr^-1 f_r = z_r - W_r Z^-1 z_s with z = M_mm^-1 f (f zero at the slaves)."""
    from scipy.sparse.linalg import splu

    n = own.shape[0]
    n_dof = mass.shape[0]
    mass = sparse.csr_matrix(mass)
    slaves = np.concatenate([np.arange(d, d + n) for d in slave_dofs])
    rest = np.flatnonzero(moving & ~np.isin(np.arange(n_dof), slaves))
    c = np.zeros((n_dof, n))
    m_q = np.array(own, dtype=float)
    for d, t in zip(slave_dofs, transforms, strict=True):
        c[rest] += mass[rest][:, d:d + n].toarray() @ t
        for e, t2 in zip(slave_dofs, transforms, strict=True):
            m_q += t.T @ mass[d:d + n][:, e:e + n].toarray() @ t2
    y = np.zeros((n_dof, n))
    y[rest] = splu(sparse.csc_matrix(mass[rest][:, rest])).solve(c[rest])
    m_q -= c[rest].T @ y[rest]
    parts = [[float(n_dof)], y.ravel()]
    if solve_full is None:
        parts.append([0.0])
    else:
        e_s = np.zeros((n_dof, slaves.size))
        e_s[slaves, np.arange(slaves.size)] = 1.0
        w = solve_full(e_s)
        z_inv = np.linalg.inv(w[slaves])
        w[~np.isin(np.arange(n_dof), rest)] = 0.0  # only the moving non-slave rows move
        parts += [[float(slaves.size)], w.ravel(), z_inv.ravel()]
    return m_q, np.concatenate(parts)


def reduction(frame: Frame, plate: PlateModel) -> sparse.csr_matrix:
    """T (n_dof x n_free): every DOF from the free ones (the guides' free DOF and the
    plate's), the slaves through T_s."""
    return plate_reduction(frame.n_dof, np.flatnonzero(frame.free), plate.table)


def plate_reduction(n_dof: int, free: np.ndarray, table: np.ndarray) -> sparse.csr_matrix:
    """T (n_dof x m): every DOF from the ``free`` ones (the structure's moving DOF, the
    slaves left out, and the plate's), each slave through T_s (the plate table's)."""
    free = np.asarray(free, dtype=np.int64)
    col = {int(d): j for j, d in enumerate(free)}
    rows = [int(d) for d in free]
    cols, vals = list(range(free.size)), [1.0] * free.size
    base, n = int(table[TP_BASE]), int(table[TP_DOF])
    for k in range(int(table[TP_SLAVES])):
        at = _tp_slave0(n) + (1 + n * n) * k
        first = int(table[at])
        t = table[at + 1:at + 1 + n * n].reshape(n, n)
        for i in range(n):
            for j in range(n):
                if t[i, j] != 0.0 and base + j in col:
                    rows.append(first + i)
                    cols.append(col[base + j])
                    vals.append(float(t[i, j]))
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n_dof, free.size))


def structure_bound(frame: Frame, plate: PlateModel | None, top, slider: np.ndarray,
                    mass_cholesky: np.ndarray) -> float:
    """rad/s: what the plate and the stick springs add to Irons' element bound: the plate's
    own spring-mass frequencies, and a stick spring on the mass it holds (the plate's, or
    the mass its DOF alone carries, core.beam.held_mass: the top node's lumped mass, or
    1 / (M^-1)_aa from ``mass_cholesky``, the frame's banded factor, with consistent mass;
    empty when lumped)."""
    w = 0.0
    if plate is not None:
        w = frequency_bound(plate, top.mass, top.inertia)
    if slider.size and plate is not None:  # the plate's Y: the plate's and its slaves' mass
        if frame.lumped:
            held = top.mass + frame.mass.diagonal()[plate.slaves * 3].sum()
        else:  # what a spring on Y alone holds of the reduced mass: 1 / (S^-1)_YY
            held = 1.0 / plate_inverse_mass(plate.table)[PLATE_Y, PLATE_Y]
        w = max(w, math.sqrt(slider[TS_STIFFNESS] / held))
    elif slider.size:
        dofs = [int(slider[TS_SLIDER0 + 2 * j]) for j in range(int(slider[TS_COUNT]))]
        w = max(w, stick_bound(slider, held_mass(frame.mass.diagonal(), mass_cholesky, dofs)))
    return w


def coupled_modes(frame: Frame, plate: PlateModel | None, count: int = 1
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The lowest ``count`` angular frequencies (rad/s) and mode shapes (all DOF) of the
    guides and the plate as one structure: K and M reduced by ``reduction``."""
    from scipy.linalg import eigh

    t = reduction(frame, plate) if plate is not None else sparse.eye(
        frame.n_dof, format="csr")[:, np.flatnonzero(frame.free)]
    k = (t.T @ frame.stiffness @ t).toarray()
    m = (t.T @ frame.mass @ t).toarray()
    w2, vec = eigh(k, m, subset_by_index=(0, count - 1))
    return np.sqrt(np.maximum(w2, 0.0)), t @ vec


def top_plate_slaves(table: np.ndarray) -> np.ndarray:
    """The slave nodes' indices, from the plate table (empty: none)."""
    if not table.size:
        return np.zeros(0, dtype=np.int64)
    n = int(table[TP_DOF])
    at = _tp_slave0(n) + (1 + n * n) * np.arange(int(table[TP_SLAVES]))
    return table[at].astype(np.int64) // n


def plate_inverse_mass(table: np.ndarray) -> np.ndarray:
    """(n, n) the plate's inverse mass from the table: M_q^-1, or with consistent guide
    mass the reduced mass's S^-1 (``coupling_tail``); zero rows and columns where held.
    1 / its diagonal entry is the mass a spring on that DOF alone holds."""
    n = int(table[TP_DOF])
    return table[_tp_minv(n):_tp_minv(n) + n * n].reshape(n, n)


def plate_free_dof(table: np.ndarray) -> np.ndarray:
    """The plate's DOF that move (its diagonal of M_q^-1 non-zero), from the table."""
    if not table.size:
        return np.zeros(0, dtype=np.int64)
    base, n = int(table[TP_BASE]), int(table[TP_DOF])
    minv = table[_tp_minv(n):_tp_minv(n) + n * n].reshape(n, n)
    return base + np.flatnonzero(np.diag(minv) != 0.0)


def frequency_bound(plate: PlateModel, mass: float, inertia: float) -> float:
    """rad/s: the plate's own spring-mass frequencies, to add to Irons' element bound."""
    springs = plate.table[TP_SPRINGS:]
    return math.sqrt(max(springs[PLATE_X] / mass, springs[PLATE_ROTATION] / inertia))


# the slider table (float): the number of sliders, the threshold force, the stick spring's
# stiffness, then per slider the DOF it holds (a guide's top axial DOF, or the plate's y) and
# the DOF holding its slip (a pseudo-node's, massless and fixed: Verlet leaves it alone)
TS_COUNT, TS_FORCE, TS_STIFFNESS = range(3)
TS_SLIDER0 = 3


def attach_slider(frame: Frame, held: list[int], force: float,
                  stiffness: float) -> tuple[Frame, np.ndarray]:
    """``frame`` with the sliders' slip DOF as one more (massless, fixed) node, the stick
    springs in the assembled K (the modes with the sliders stuck), and the slider table.
    ``held``: the DOF each slider holds along the guide axis."""
    base = 3 * frame.nodes.shape[0]
    n_dof = base + 3
    grow = sparse.eye(n_dof, frame.n_dof, format="csr")
    springs = sparse.coo_matrix(([stiffness] * len(held), (held, held)), shape=(n_dof, n_dof))
    table = slider_table(held, [base + k for k in range(len(held))], force, stiffness)
    joined = dataclasses.replace(
        frame, nodes=np.vstack([frame.nodes, frame.nodes[-1]]),
        node_angle=np.append(frame.node_angle, 0.0),
        stiffness=(grow @ frame.stiffness @ grow.T + springs).tocsr(),
        mass=(grow @ frame.mass @ grow.T).tocsr(),
        free=np.concatenate([frame.free, [False, False, False]]))
    return joined, table


def slider_table(held: list[int], slips: list[int], force: float,
                 stiffness: float) -> np.ndarray:
    """The slider table (TS_*): slider k holds DOF ``held[k]`` through its stick spring of
    ``stiffness`` and Coulomb threshold ``force``, its slip the DOF ``slips[k]`` (massless,
    fixed: the integrator leaves it to slider_forces)."""
    table = np.zeros(TS_SLIDER0 + 2 * len(held))
    table[TS_COUNT], table[TS_FORCE], table[TS_STIFFNESS] = len(held), force, stiffness
    for k, (d, p) in enumerate(zip(held, slips, strict=True)):
        table[TS_SLIDER0 + 2 * k] = d
        table[TS_SLIDER0 + 2 * k + 1] = p
    return table


def stick_bound(slider: np.ndarray, mass_diagonal: np.ndarray) -> float:
    """rad/s: the highest stick spring's frequency on the lumped mass of the DOF it holds,
    sqrt(k_s / m_d) (0 without sliders)."""
    w = 0.0
    for j in range(int(slider[TS_COUNT]) if slider.size else 0):
        held = mass_diagonal[int(slider[TS_SLIDER0 + 2 * j])]
        w = max(w, math.sqrt(slider[TS_STIFFNESS] / held))
    return w


# --- hot path ------------------------------------------------------------------------------


@njit(cache=True)
def plate_forces(plate, u, fg):
    """fg at the plate's DOF -= its springs' forces K_p q and += the slaves' gathered nodal
    forces (T_s^T f_s); the slaves' entries are then zero (they are not free)."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    for j in range(n):
        k = plate[TP_SPRINGS + j]
        if k != 0.0:
            fg[base + j] -= k * u[base + j]
    _gather(plate, fg)


@njit(cache=True)
def plate_gather(plate, fg):
    """fg at the plate's DOF += the slaves' nodal forces (T_s^T f_s), the slaves' entries
    then zero: for forces added after plate_forces (the guides' Maxwell arms)."""
    _gather(plate, fg)


@njit(cache=True, inline="always")
def _gather(plate, fg):
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    s0 = TP_SPRINGS + n + 2 * n * n
    for s in range(int(plate[TP_SLAVES])):
        at = s0 + (1 + n * n) * s
        d = int(plate[at])
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += plate[at + 1 + n * i + j] * fg[d + i]
            fg[base + j] += acc
        for i in range(n):
            fg[d + i] = 0.0


@njit(cache=True)
def plate_accelerate(plate, fg, ga):
    """ga at the plate's DOF = M_q^-1 f_q, at the slaves' T_s a_q (fg from plate_forces);
    with consistent guide mass (a table with a tail) the reduced mass's solve, ga holding
    the banded solve's M^-1 f on entry (``_accelerate_coupled``)."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    if plate.shape[0] > _table_end(plate):
        _accelerate_coupled(plate, fg, ga, ga, 0.0, False)
        return
    mi = TP_SPRINGS + n
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += plate[mi + n * i + j] * fg[base + j]
        ga[base + i] = acc
    _scatter(plate, ga)


@njit(cache=True, inline="always")
def _table_end(plate):
    n = int(plate[TP_DOF])
    return TP_SPRINGS + n + 2 * n * n + (1 + n * n) * int(plate[TP_SLAVES])


@njit(cache=True)
def _accelerate_coupled(plate, fg, ga, gv, half, kick):
    """The reduced consistent mass's solve (``coupling_tail``): ga on entry the banded
    solve's z = M^-1 f (f zero at the slaves and the plate); W Z^-1 z_s taken out of the
    moving rows where the factor couples the slaves (dem3d-fe), then a_q = S^-1 (f_q - Y^T
    f), the slaves' T_s a_q, and a_r -= Y a_q. ``kick``: every change of a row's ga also
    moves gv by ``half`` of it (the rows were kicked with the banded solve's ga)."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    slaves = int(plate[TP_SLAVES])
    s0 = TP_SPRINGS + n + 2 * n * n
    end = _table_end(plate)
    rows = int(plate[end])
    y0 = end + 1
    c_at = y0 + rows * n
    count = int(plate[c_at])
    if count > 0:
        w0 = c_at + 1
        z0 = w0 + rows * count
        t = np.empty(count)
        for c in range(count):
            acc = 0.0
            for k in range(count):
                d = int(plate[s0 + (1 + n * n) * (k // n)]) + k % n
                acc += plate[z0 + count * c + k] * ga[d]
            t[c] = acc
        for r in range(rows):
            acc = 0.0
            for c in range(count):
                acc += plate[w0 + count * r + c] * t[c]
            ga[r] -= acc
            if kick:
                gv[r] -= half * acc
    fq = np.empty(n)
    for j in range(n):
        acc = fg[base + j]
        for r in range(rows):
            acc -= plate[y0 + n * r + j] * fg[r]
        fq[j] = acc
    mi = TP_SPRINGS + n
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += plate[mi + n * i + j] * fq[j]
        ga[base + i] = acc
    for s in range(slaves):
        d = int(plate[s0 + (1 + n * n) * s])
        for i in range(n):
            if kick:
                gv[d + i] -= half * ga[d + i]  # plate_kick adds the scattered half kick
    _scatter(plate, ga)
    for r in range(rows):
        acc = 0.0
        for j in range(n):
            acc += plate[y0 + n * r + j] * ga[base + j]
        ga[r] -= acc
        if kick:
            gv[r] -= half * acc


@njit(cache=True)
def plate_place(plate, u):
    """The slaves' DOF from the plate's: u_s = T_s q (a static solve sets q only)."""
    _scatter(plate, u)


@njit(cache=True, inline="always")
def _scatter(plate, x):
    """x at each slave = T_s x at the plate."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    s0 = TP_SPRINGS + n + 2 * n * n
    for s in range(int(plate[TP_SLAVES])):
        at = s0 + (1 + n * n) * s
        d = int(plate[at])
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += plate[at + 1 + n * i + j] * x[base + j]
            x[d + i] = acc


@njit(cache=True)
def plate_energy(plate, u):
    """The linkage springs' stored energy 1/2 q^T K_p q."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    total = 0.0
    for j in range(n):
        k = plate[TP_SPRINGS + j]
        if k != 0.0:
            total += 0.5 * k * u[base + j] ** 2
    return total


@njit(cache=True)
def plate_kick(plate, u, fg, ga, gv, half):
    """The plate's Verlet kick (after ``ga = inverse_mass * fg``, whose zero inverse mass at
    the plate's and the slaves' DOF leaves them to it): plate_forces, plate_accelerate, and
    ``gv`` += ``half`` ga at the plate's and the slaves' DOF (half = 0: the accelerations
    alone)."""
    plate_forces(plate, u, fg)
    if plate.shape[0] > _table_end(plate):  # consistent mass: the moving rows too
        _accelerate_coupled(plate, fg, ga, gv, half, True)
    else:
        plate_accelerate(plate, fg, ga)
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    s0 = TP_SPRINGS + n + 2 * n * n
    for i in range(n):
        gv[base + i] += half * ga[base + i]
    for s in range(int(plate[TP_SLAVES])):
        d = int(plate[s0 + (1 + n * n) * s])
        for i in range(n):
            gv[d + i] += half * ga[d + i]


@njit(cache=True)
def plate_fits(plate, inverse_mass):
    """Whether the plate's and its slaves' DOF lie within ``inverse_mass`` and have a zero
    inverse mass there (plate_kick moves them; numba does not check bounds)."""
    nd = inverse_mass.shape[0]
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    s0 = TP_SPRINGS + n + 2 * n * n
    end = s0 + (1 + n * n) * int(plate[TP_SLAVES])
    if base < 0 or base + n > nd or plate.shape[0] < end:
        return False
    if plate.shape[0] > end:  # the coupling tail: Y (r x n), then W (r x c), Z^-1 (c x c)
        r = int(plate[end])  # r <= nd: DOF after the plate's (the sliders' slips) couple none
        if r > nd or plate.shape[0] < end + 2 + r * n:
            return False
        c = int(plate[end + 1 + r * n])
        if plate.shape[0] != end + 2 + r * n + (r * c + c * c if c > 0 else 0):
            return False
    for s in range(-1, int(plate[TP_SLAVES])):
        d = base if s < 0 else int(plate[s0 + (1 + n * n) * s])
        if d < 0 or d + n > nd:
            return False
        for i in range(n):
            if inverse_mass[d + i] != 0.0:
                return False
    return True


@njit(cache=True)
def plate_own_kinetic(plate, mass_diagonal, v):
    """The plate's own kinetic energy from its diagonal mass at its DOF, (1/2) m_a v_a^2:
    with consistent guide mass the element-by-element kinetic energy has no plate term."""
    base = int(plate[TP_BASE])
    total = 0.0
    for j in range(int(plate[TP_DOF])):
        total += 0.5 * mass_diagonal[base + j] * v[base + j] * v[base + j]
    return total


@njit(cache=True)
def plate_own_mass_damping(plate, mass_diagonal, alpha, v, fg):
    """fg at the plate's DOF -= alpha m_a v_a (Rayleigh's mass term on the plate's own mass,
    which the lumped diagonal carries and the guides' element masses do not); returns its
    power."""
    base = int(plate[TP_BASE])
    power = 0.0
    for j in range(int(plate[TP_DOF])):
        f = alpha * mass_diagonal[base + j] * v[base + j]
        fg[base + j] -= f
        power += f * v[base + j]
    return power


@njit(cache=True)
def plate_kinetic_products(plate, v):
    """The kinetic energy of the plate's products of inertia, 1/2 v^T (M_p - diag M_p) v
    (its diagonal's is in the mass vector's sum; 0 in 2-D)."""
    base = int(plate[TP_BASE])
    n = int(plate[TP_DOF])
    off = TP_SPRINGS + n + n * n
    total = 0.0
    for i in range(n):
        for j in range(n):
            total += 0.5 * v[base + i] * plate[off + n * i + j] * v[base + j]
    return total


@njit(cache=True)
def slider_forces(slider, u, fg, advance):
    """fg -= each top slider's force: the stick spring k (u_d - s) in series with a Coulomb
    element of threshold F_c. With ``advance`` (a time step) a spring force past F_c moves
    the slip s to hold it at F_c (return mapping); returns the work F_c |ds| dissipated."""
    force = slider[TS_FORCE]
    k = slider[TS_STIFFNESS]
    loss = 0.0
    for j in range(int(slider[TS_COUNT])):
        d = int(slider[TS_SLIDER0 + 2 * j])
        p = int(slider[TS_SLIDER0 + 2 * j + 1])
        f = k * (u[d] - u[p])
        if advance and abs(f) > force:
            held = force if f > 0.0 else -force
            slip = u[d] - held / k
            loss += force * abs(slip - u[p])
            u[p] = slip
            f = held
        fg[d] -= f
    return loss


@njit(cache=True)
def slider_energy(slider, u):
    """The stick springs' stored energy."""
    k = slider[TS_STIFFNESS]
    total = 0.0
    for j in range(int(slider[TS_COUNT])):
        d = int(slider[TS_SLIDER0 + 2 * j])
        p = int(slider[TS_SLIDER0 + 2 * j + 1])
        total += 0.5 * k * (u[d] - u[p]) ** 2
    return total


# --- the plate in 3-D (dem3d-fe; docs/model.md section 15.13): set-up ------------------------


def skew(d: np.ndarray) -> np.ndarray:
    """The cross-product matrix: skew(d) @ v = d x v."""
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def slave_transform3d(frame: np.ndarray, d: np.ndarray) -> np.ndarray:
    """T_s (6 x 6): a slave node's nodal-frame DOF from the plate's (X, phi) global, the
    node at ``d`` from the plate's centre, ``frame`` its axes (rows, global): the node's
    global translation X + phi x d and rotation phi, turned into its frame,
    blockdiag(Q, Q) [[I, -skew(d)], [0, I]]."""
    t = np.zeros((6, 6))
    t[:3, :3] = frame
    t[:3, 3:] = -frame @ skew(d)
    t[3:, 3:] = frame
    return t


@dataclasses.dataclass
class Plate3d:
    """The 3-D plate's kernel table and its set-up data (``attach3d``)."""

    table: np.ndarray
    slaves: np.ndarray  # (n_slaves,) global node indices
    transforms: np.ndarray  # (n_slaves, 6, 6)
    free: np.ndarray  # (6,) bool: the plate's DOF that move
    base: int  # the plate's first DOF
    centre: np.ndarray  # (3,) the reference centre of the top ends
    stiffness: np.ndarray  # (6,) the springs on the plate's DOF
    own_mass: np.ndarray  # (6, 6) diag(M, M, M) + the inertia tensor
    coupled_mass: np.ndarray  # (6, 6) M_q = own_mass + sum T_s^T M_s T_s


def attach3d(mass_diagonal: np.ndarray, inverse_mass: np.ndarray, positions: np.ndarray,
             frames: np.ndarray, top_nodes: list[int], mass: float, inertia: np.ndarray,
             stiffness: np.ndarray, fixed: np.ndarray,
             tube_mass: sparse.spmatrix | None = None
             ) -> tuple[np.ndarray, np.ndarray, Plate3d, np.ndarray | None]:
    """The tubes' lumped mass and inverse mass with the plate's six DOF appended (a
    pseudo-node after the tubes' DOF: its diagonal mass for the kinetic energy and the
    Rayleigh terms, a zero inverse mass: ``plate_kick`` moves it) and the slaves'
    inverse mass zeroed (the plate moves them; they keep their mass), and the plate.
    ``positions`` (nodes, 3) and ``frames`` (nodes, 3, 3) the tube nodes' reference
    positions and axes, ``top_nodes`` the slaves, ``inertia`` the 3 x 3 tensor (kg m^2,
    global axes about the centre), ``stiffness`` the six springs, ``fixed`` the plate's
    held DOF. ``tube_mass``: the tubes' consistent M (None: lumped); then the last item is
    the banded factor of M and the plate's own mass together (the kinetic energy's and the
    Rayleigh term's, core.mass3d; the plate's products of inertia are in it, so the table
    carries none) and the table the coupling tail of the reduced mass (``coupling_tail``);
    lumped: None."""
    top = np.asarray(top_nodes, dtype=np.int64)
    centre = positions[top].mean(axis=0)
    base = int(mass_diagonal.size)
    n = PLATE3_DOF
    own = np.zeros((n, n))
    own[:3, :3] = mass * np.eye(3)
    own[3:, 3:] = inertia
    free = ~np.asarray(fixed, dtype=bool)
    transforms = np.array([slave_transform3d(frames[s], positions[s] - centre) for s in top])
    keep = np.flatnonzero(free)
    slave_dofs = [n * int(s) for s in top]
    tail = low = None
    if tube_mass is None:
        m_q = own.copy()
        for s, t in zip(top, transforms, strict=True):
            m_q += t.T @ np.diag(mass_diagonal[n * s:n * s + n]) @ t
        schur = m_q
    else:
        m_q, schur, tail, low = _consistent3d(tube_mass, inverse_mass, own, free, slave_dofs,
                                              transforms)
    minv = np.zeros((n, n))
    minv[np.ix_(keep, keep)] = np.linalg.inv(schur[np.ix_(keep, keep)])
    k = np.where(free, np.asarray(stiffness, dtype=float), 0.0)
    off = own - np.diag(np.diag(own))
    off[~free, :] = 0.0
    off[:, ~free] = 0.0
    if tube_mass is not None:  # the factor holds the whole tensor
        off[:] = 0.0
    table = plate_table(base, k, minv, off, slave_dofs, transforms, tail)
    mdiag = np.concatenate([mass_diagonal, np.where(free, np.diag(own), 0.0)])
    inv = np.concatenate([inverse_mass, np.zeros(n)])
    for s in top:
        inv[n * s:n * s + n] = 0.0
    return mdiag, inv, Plate3d(table=table, slaves=top, transforms=transforms, free=free,
                               base=base, centre=centre, stiffness=k, own_mass=own,
                               coupled_mass=m_q), low


def _consistent3d(tube_mass: sparse.spmatrix, inverse_mass: np.ndarray, own: np.ndarray,
                  free: np.ndarray, slave_dofs: list[int], transforms: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """attach3d with consistent tube mass: (M_q = own + sum T_s^T M_ss T_s, the Schur
    complement S, the coupling tail, the banded factor of blockdiag(M, the plate's own
    mass on its free DOF) with the fixed DOF decoupled)."""
    from scipy.linalg import cho_solve_banded

    from granchain.core.beam import mass_cholesky_banded
    from granchain.core.mass3d import TUBE_MASS_BANDWIDTH

    n = own.shape[0]
    plate_m = np.where(np.outer(free, free), own, 0.0)
    whole = sparse.block_diag([tube_mass, sparse.csr_matrix(plate_m)], format="csr")
    moving = np.concatenate([inverse_mass != 0.0, free])
    low = mass_cholesky_banded(whole, moving, TUBE_MASS_BANDWIDTH)
    tubes_only = sparse.block_diag([tube_mass, sparse.csr_matrix((n, n))], format="csr")

    def solve_full(x: np.ndarray) -> np.ndarray:
        return cho_solve_banded((low, True), x)

    m_q = own.copy()
    for d, t in zip(slave_dofs, transforms, strict=True):
        m_q += t.T @ tube_mass[d:d + n][:, d:d + n].toarray() @ t
    tube_moving = np.concatenate([inverse_mass != 0.0, np.zeros(n, dtype=bool)])
    schur, tail = coupling_tail(tubes_only, tube_moving, slave_dofs, transforms, own,
                                solve_full)
    return m_q, schur, tail, low


def plate3d_bound(plate: Plate3d) -> float:
    """rad/s: the plate's own spring-mass frequencies (its springs on its own mass), to add
    to Irons' element bound."""
    from scipy.linalg import eigh

    keep = np.flatnonzero(plate.free)
    if not keep.size or not plate.stiffness.any():
        return 0.0
    w2 = eigh(np.diag(plate.stiffness[keep]), plate.own_mass[np.ix_(keep, keep)],
              eigvals_only=True)
    return math.sqrt(max(float(w2.max()), 0.0))
