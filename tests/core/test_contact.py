"""core/contact.py: the Mindlin-Coulomb step against the exact solution of its ODE."""

from __future__ import annotations

import math

import pytest

from granchain.core.contact import mindlin_coulomb

T = 1.0


def _spring_after(n: int, root, cap: float = 1e9):
    """Step a spring n times over [0, T] at xi' = 1, K = sqrt(delta) = root(t); returns
    (final spring force, work put in, stored energy at the end, stiffness and sliding loss)."""
    dt = T / n
    spring, k_prev, xi = 0.0, root(0.0), 0.0
    work = stiff = slide = 0.0
    for step in range(n):
        delta = root((step + 1) * dt) ** 2
        _f, xi, new, k, sl, st, _d = mindlin_coulomb(xi, 1.0, dt, delta, 1.0, 0.0, 1.0, cap,
                                                     True, spring, k_prev)
        work += -0.5 * (spring + new) * dt  # the trapezoid of the forces the beads felt
        spring, k_prev = new, k
        stiff += st
        slide += sl
    return spring, work, 0.5 * spring**2 / k_prev, stiff, slide


def test_loading_spring_is_second_order():
    # K = (1 + t)^2 rising: dF = -K dxi, F(T) = -((1 + T)^3 - 1) / 3
    exact = -((1 + T) ** 3 - 1) / 3
    errors = [abs(_spring_after(n, lambda t: (1 + t) ** 2)[0] - exact) for n in (50, 100, 200)]
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.05)


def test_unloading_spring_is_exact():
    # K = 1 / (1 + t) falling: F / K - xi is conserved, F(T) = -K(T) T
    spring = _spring_after(20, lambda t: 1 / (1 + t))[0]
    assert spring == pytest.approx(-T / (1 + T), rel=1e-13)


@pytest.mark.parametrize("cap", [1e9, 0.5])
def test_energy_account_closes_step_by_step(cap):
    # K rising then falling; with cap 0.5 the spring also slides for part of the time
    def root(t):
        return 1 + math.sin(3 * t)

    _spring, work, stored, stiff, slide = _spring_after(200, root, cap)
    assert work == pytest.approx(stored + stiff + slide, rel=1e-12)
    assert (slide > 0.1) == (cap < 10)  # the capped run slid, the other did not
