"""dem3d-fe's tube mass, lumped or consistent (docs/model.md section 15.14; issue 26 item 1).

Lumped: the diagonal (Dem3dModel.mass_diagonal, its inverse inverse_mass). Consistent: the
assembled tubes' M as core.beam's banded Cholesky factor (``tube_mass_cholesky``,
Dem3dModel.mass_cholesky; empty (0, 0) when lumped, so one compiled kernel serves both and
branches on its size at run time), fixed and rigid DOF decoupled, so a load that is zero
there gives zero acceleration. The tubes are separate blocks of the assembled DOF, each
numbered node by node (six DOF a node), so M's half-bandwidth is one element's span,
TUBE_MASS_BANDWIDTH = 11, whatever the tube count; the factor is (12, n_dof).

The njit helpers are the kernel's (core.dem3d): M^-1 f by core.beam.mass_solve (dem-fe's
banded solve, the one home), M v and (1/2) v^T M v from the factor (M = L L^T:
v^T M v = |L^T v|^2, the Rayleigh term alpha M v = alpha L (L^T v)), so no element
matrices are carried.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import sparse

from granchain.core.beam import mass_cholesky_banded
from granchain.core.beam3d import DOF_PER_NODE

TUBE_MASS_BANDWIDTH = 2 * DOF_PER_NODE - 1  # one element couples its two nodes' 12 DOF
NO_MASS_CHOLESKY = np.zeros((0, 0))  # a lumped mass: the kernel's diagonal path


def tube_mass_cholesky(tubes: list, free: np.ndarray) -> np.ndarray:
    """The (TUBE_MASS_BANDWIDTH + 1, n_dof) C-ordered factor of the tubes' block-diagonal M
    (core.beam.mass_cholesky_banded) on ``free`` (n_dof,), the assembled DOF that move; DOF
    past the tubes' (the top sliders' slips) are massless and decoupled."""
    blocks = sparse.block_diag([tube.mass for tube in tubes], format="csr")
    extra = free.shape[0] - blocks.shape[0]
    if extra:
        blocks = sparse.block_diag([blocks, sparse.csr_matrix((extra, extra))], format="csr")
    return mass_cholesky_banded(blocks, free, TUBE_MASS_BANDWIDTH)


def grow_massless(low: np.ndarray, count: int) -> np.ndarray:
    """The factor with ``count`` massless, decoupled DOF appended (the unit diagonal); an
    empty factor (lumped) stays empty."""
    if low.size == 0 or count == 0:
        return low
    grown = np.zeros((low.shape[0], low.shape[1] + count))
    grown[:, :low.shape[1]] = low
    grown[0, low.shape[1]:] = 1.0
    return grown


# --- hot path ------------------------------------------------------------------------------


@njit(cache=True)
def transpose_product(low, v, y):
    """y = L^T v for the banded factor ``low`` (scipy's lower form)."""
    n = v.shape[0]
    w = low.shape[0] - 1
    for j in range(n):
        s = 0.0
        for i in range(min(w, n - 1 - j) + 1):
            s += low[i, j] * v[j + i]
        y[j] = s


@njit(cache=True)
def subtract_mass_damping(low, alpha, v, y, fg):
    """fg -= alpha M v with M = L L^T (``y`` scratch of v's size); returns the power
    alpha v^T M v. Rows of fixed DOF get nothing (v is zero there, and so is L^T v)."""
    transpose_product(low, v, y)
    n = v.shape[0]
    w = low.shape[0] - 1
    power = 0.0
    for r in range(n):
        s = 0.0
        for j in range(max(0, r - w), r + 1):
            s += low[r - j, j] * y[j]
        f = alpha * s
        fg[r] -= f
        power += f * v[r]
    return power


@njit(cache=True)
def tube_kinetic(mass_diagonal, low, v, y):
    """(1/2) v^T M v: the diagonal's when ``low`` is empty, else |L^T v|^2 / 2 (``y``
    scratch of v's size); v is zero on fixed DOF, so the decoupled rows add nothing."""
    total = 0.0
    if low.shape[0] == 0:
        for a in range(v.shape[0]):
            total += 0.5 * mass_diagonal[a] * v[a] * v[a]
        return total
    transpose_product(low, v, y)
    for a in range(v.shape[0]):
        total += 0.5 * y[a] * y[a]
    return total
