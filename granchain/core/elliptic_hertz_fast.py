"""The elliptical contact's equivalent radius inside a kernel: the Chebyshev series of
core.elliptic_hertz.equivalent_radius_table evaluated in numba (docs/model.md section 15.1;
issue 26 item 1). Apart from core.elliptic_hertz so that its analytic solution (numpy and
scipy, used by the contact diagnostics at config and report time) loads no numba.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["equivalent_radius_fast"]


@njit(cache=True)
def equivalent_radius_fast(a_curv, b_curv, table):
    """R_eq for relative curvatures 0 < A <= B from ``equivalent_radius_table``'s series.

    NaN outside the table's range (B/A > its max_ratio, or A > B): the caller chose the
    range at setup, so a NaN here is a geometry the setup did not foresee, never a guess.
    """
    u = math.log(b_curv / a_curv)
    u_max = table[0]
    if not (0.0 <= u <= u_max):
        return math.nan
    t = 2.0 * u / u_max - 1.0
    # Clenshaw's recurrence for sum c_k T_k(t)
    b1 = 0.0
    b2 = 0.0
    for k in range(table.shape[0] - 1, 1, -1):
        b1, b2 = 2.0 * t * b1 - b2 + table[k], b1
    h = t * b1 - b2 + table[1]
    return h / (2.0 * math.sqrt(a_curv * b_curv))
