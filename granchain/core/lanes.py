"""Structure-of-arrays element tables of the vectorised internal forces (core.beam's 2-D
guides, core.beam3d's tubes; docs/performance.md, "The internal force vectorised across
elements"): the elements in blocks of LANES, each of a block's rows LANES long (element e is
lane e % LANES of block e // LANES), in one flat array, so that every row is at a
compile-time distance and LLVM vectorises a loop over lanes without a run-time alias check.
"""

from __future__ import annotations

import numpy as np
from numba import njit

LANES = 16
# Indices masked to 32 bits: numba wraps a negative index around (a compare and a select at
# each access) unless LLVM can prove it non-negative, which it cannot for one read from
# memory; masked, it can (the tables' builders check every DOF index is below 2**31;
# core.tube_contact masks its node offsets the same way).
INDEX_MASK = 0xFFFFFFFF
# no table: the kernels that take one refuse it
NO_LANES = np.zeros(0)


@njit(cache=True, inline="always")
def gather_node_dofs(u, elem_nodes, lanes, per_node, block, first_row):
    """Each element's node 1 and node 2 DOF of ``u`` (``per_node`` each, nodal-frame order)
    into its lane of rows ``first_row``.. of its block (``block`` floats a block)."""
    for e in range(elem_nodes.shape[0]):
        n1 = (per_node * elem_nodes[e, 0]) & INDEX_MASK
        n2 = (per_node * elem_nodes[e, 1]) & INDEX_MASK
        o = ((e // LANES) * block + e % LANES + first_row * LANES) & INDEX_MASK
        for j in range(per_node):
            lanes[o + j * LANES] = u[n1 + j]
        for j in range(per_node):
            lanes[o + (per_node + j) * LANES] = u[n2 + j]
