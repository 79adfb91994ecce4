"""Ties between a side's two tubes (docs/model.md section 15.15; issue 26 item 1): the
spacers or sleeves of a real holder, each a linear 3-D spring of stiffness k between one
node of each tube.

A tie acts on the relative displacement of the two tube centre lines at its nodes a and b,
their translations in global axes, d = F_a^T u_a - F_b^T u_b (F: the node's frame, rows its
axes in global coordinates; u: the node's three translational DOF in that frame), with the
force -k d on node a and +k d on node b and the energy (1/2) k |d|^2. It is the same spring
in every direction (isotropic), acts at rest from the reference (so it holds the tubes'
reference spacing), carries no moment, and is undamped. A very stiff tie makes the two nodes
move together: a rigid spacer.

Where: ``tie_nodes`` (guides.ties.count, equally spaced) or ``tie_nodes_at``
(guides.ties.positions, each the node nearest a length along the tube), the same node of a
side's two tubes.

The table (``tie_table``) has one row per tie, TIE3_COLUMNS float64: the two nodes' first
DOF, k, then F_a and F_b row by row; no rows: no ties, and the driver
(core.dem3d.integrate_dem3d) never calls ``tie_forces``, so one compiled kernel serves
every scene.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import sparse

TIE3_DOF_A = 0  # node a's first DOF (its translations are DOF +0..+2)
TIE3_DOF_B = 1
TIE3_STIFFNESS = 2  # N/m
TIE3_FRAME_A = 3  # 9 entries: node a's frame, row by row
TIE3_FRAME_B = 12
TIE3_COLUMNS = 21

NO_TIES3 = np.zeros((0, TIE3_COLUMNS))


def tie_table(dofs: list[tuple[int, int]], frames: list[tuple[np.ndarray, np.ndarray]],
              stiffness: float) -> np.ndarray:
    """(len(dofs), TIE3_COLUMNS): a tie of ``stiffness`` (N/m) between each pair of nodes,
    given by their first DOF and their frames (3x3, rows: the node's axes in global
    coordinates)."""
    table = np.zeros((len(dofs), TIE3_COLUMNS))
    for j, ((a, b), (fa, fb)) in enumerate(zip(dofs, frames, strict=True)):
        table[j, TIE3_DOF_A], table[j, TIE3_DOF_B] = a, b
        table[j, TIE3_STIFFNESS] = stiffness
        table[j, TIE3_FRAME_A:TIE3_FRAME_A + 9] = np.asarray(fa, float).ravel()
        table[j, TIE3_FRAME_B:TIE3_FRAME_B + 9] = np.asarray(fb, float).ravel()
    return table


def tie_nodes(count: int, elements: int) -> list[int]:
    """The tube nodes (0: the bottom, ``elements``: the top) of ``count`` ties equally
    spaced between the tube's ends: the nodes nearest j / (count + 1) of the tube's length,
    j = 1..count (round half to even; the nodes are equally spaced along the tube)."""
    return [round(j * elements / (count + 1)) for j in range(1, count + 1)]


def tie_nodes_at(positions: tuple[float, ...] | list[float], length: float,
                 elements: int) -> list[int]:
    """The tube nodes of ties at ``positions`` (m along the tube from its bottom end) on a
    tube of ``length`` (m: the sum of its elements' chords) and ``elements`` elements: each
    the node nearest it, round(position / length * elements) (round half to even, as
    ``tie_nodes``; the nodes are equally spaced along the tube). Positions j / (count + 1)
    of the length give ``tie_nodes(count, elements)``'s nodes (but at a node's exact
    midpoint, where round-off may pick either)."""
    return [round(p / length * elements) for p in positions]


def tube_length(nodes: np.ndarray) -> float:
    """m: a tube's length along its nodes (n, 2 or 3), the sum of its elements' chords."""
    return float(np.linalg.norm(np.diff(np.asarray(nodes, float), axis=0), axis=1).sum())


@njit(cache=True)
def _relative(table, j, u, d):
    """d (3,) = F_a^T u_a - F_b^T u_b of tie j: the relative translation in global axes."""
    a = int(table[j, TIE3_DOF_A])
    b = int(table[j, TIE3_DOF_B])
    for g in range(3):
        d[g] = 0.0
        for i in range(3):
            d[g] += (table[j, TIE3_FRAME_A + 3 * i + g] * u[a + i]
                     - table[j, TIE3_FRAME_B + 3 * i + g] * u[b + i])


@njit(cache=True)
def tie_forces(table, u, fg):
    """Adds every tie's nodal forces to ``fg`` (the tubes' DOF, nodal frames): -k d on node
    a, +k d on node b, each turned into its node's frame."""
    d = np.empty(3)
    for j in range(table.shape[0]):
        _relative(table, j, u, d)
        k = table[j, TIE3_STIFFNESS]
        a = int(table[j, TIE3_DOF_A])
        b = int(table[j, TIE3_DOF_B])
        for i in range(3):
            fa = 0.0
            fb = 0.0
            for g in range(3):
                fa += table[j, TIE3_FRAME_A + 3 * i + g] * d[g]
                fb += table[j, TIE3_FRAME_B + 3 * i + g] * d[g]
            fg[a + i] -= k * fa
            fg[b + i] += k * fb


@njit(cache=True)
def tie_energy(table, u):
    """J: (1/2) k |d|^2 summed over the ties."""
    d = np.empty(3)
    e = 0.0
    for j in range(table.shape[0]):
        _relative(table, j, u, d)
        e += 0.5 * table[j, TIE3_STIFFNESS] * (d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    return e


def tie_relative(table: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(ties, 3) m: each tie's relative translation d in global axes."""
    out = np.zeros((table.shape[0], 3))
    for j in range(table.shape[0]):
        _relative(table, j, u, out[j])
    return out


def tie_stiffness(table: np.ndarray, n_dof: int) -> sparse.csr_matrix:
    """(n_dof, n_dof) the ties' stiffness k A^T A (A: d = A u) for the assembled K."""
    rows, cols, vals = [], [], []
    for j in range(table.shape[0]):
        dof = np.concatenate([int(table[j, TIE3_DOF_A]) + np.arange(3),
                              int(table[j, TIE3_DOF_B]) + np.arange(3)])
        a = np.hstack([table[j, TIE3_FRAME_A:TIE3_FRAME_A + 9].reshape(3, 3).T,
                       -table[j, TIE3_FRAME_B:TIE3_FRAME_B + 9].reshape(3, 3).T])
        block = table[j, TIE3_STIFFNESS] * a.T @ a
        rows.append(np.repeat(dof, 6))
        cols.append(np.tile(dof, 6))
        vals.append(block.ravel())
    if not rows:
        return sparse.csr_matrix((n_dof, n_dof))
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                             shape=(n_dof, n_dof))


def tie_bound(table: np.ndarray, held: np.ndarray) -> float:
    """rad/s: the ties' largest spring-mass frequency, sqrt(k (1 / m_a + 1 / m_b)) on the
    two nodes' translational masses ``held`` (the smallest of each node's three; a fixed
    node's, zero, counts as infinite)."""
    w = 0.0
    for j in range(table.shape[0]):
        inv = 0.0
        for col in (TIE3_DOF_A, TIE3_DOF_B):
            m = held[int(table[j, col]) + np.arange(3)]
            m = m[m > 0.0]
            inv += 1.0 / m.min() if m.size else 0.0
        w = max(w, math.sqrt(table[j, TIE3_STIFFNESS] * inv))
    return w


@njit(cache=True)
def ties_fit(table, n_dof):
    """Whether every tie's two nodes' translations are among the ``n_dof`` tubes' DOF."""
    for j in range(table.shape[0]):
        for col in (TIE3_DOF_A, TIE3_DOF_B):
            d = int(table[j, col])
            if d < 0 or d + 3 > n_dof:
                return False
    return True
