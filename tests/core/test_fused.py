"""core.fused.fma: one rounding, the same in a compiled kernel as exact arithmetic says
(issue 25 item 3: floats that do not depend on where a kernel was compiled)."""

from __future__ import annotations

from fractions import Fraction

from numba import njit

from granchain.core.fused import fma


@njit(cache=True)
def _fused(a, b, c):
    return fma(a, b, c)


def test_fma_rounds_once():
    """issue 25 item 3: 0.1 * 10 - 1 is 2^-54 exactly in binary (0.1 is 0.1 + 2^-54 / 10):
    the fused operation keeps it where the separate product rounds it away; for a few other
    operands the result is the exactly rounded a b + c (Fraction arithmetic)."""
    assert 0.1 * 10.0 - 1.0 == 0.0
    assert _fused(0.1, 10.0, -1.0) == 2.0**-54
    for a, b, c in [(1.0 / 3.0, 3.0, -1.0), (1e16 + 2.0, 1e-16, -1.0), (2.5, -4.0, 10.0),
                    (0.7, 0.3, 0.21)]:
        exact = Fraction(a) * Fraction(b) + Fraction(c)
        assert _fused(a, b, c) == float(exact)
