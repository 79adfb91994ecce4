"""Graph colouring for finite-difference Jacobians: columns of one colour share no row."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def greedy_colouring(indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Colours of the columns of a sparse pattern, no two columns of a colour sharing a row.

    (indptr, indices): the CSR column-intersection graph (column j conflicts with every
    column listed in its row); first-fit in column order.
    """
    n = indptr.size - 1
    colour = np.full(n, -1, dtype=np.int64)
    seen = np.full(n + 1, -1, dtype=np.int64)
    for j in range(n):
        for k in range(indptr[j], indptr[j + 1]):
            c = colour[indices[k]]
            if c >= 0:
                seen[c] = j
        c = 0
        while seen[c] == j:
            c += 1
        colour[j] = c
    return colour
