"""core/contact.py: the Hertz-Tsuji law's force, stiffness and energy as one law, and the
Mindlin-Coulomb step against the exact solution of its ODE."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.contact import (
    HERTZ_ENERGY_FRACTION,
    hertz_energy,
    hertz_normal,
    hertz_normal_root,
    hertz_stiffness,
    hertz_stiffness_of_root,
    mindlin_coulomb,
)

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


@pytest.mark.parametrize("delta", [1e-7, 3e-6, 2e-5])
def test_hertz_law_stiffness_and_energy_are_its_force_s_derivative_and_integral(delta):
    a_coef = 1.2e10
    f_el = hertz_normal(delta, 0.0, a_coef, 0.0)[1]
    assert f_el == pytest.approx(a_coef * delta**1.5, rel=1e-14)
    h = 1e-4 * delta  # central difference of the elastic force: error ~ h^2
    slope = (hertz_normal(delta + h, 0.0, a_coef, 0.0)[1]
             - hertz_normal(delta - h, 0.0, a_coef, 0.0)[1]) / (2 * h)
    assert hertz_stiffness(delta, a_coef) == pytest.approx(slope, rel=1e-8)
    _f, _f_el, root = hertz_normal_root(delta, 0.0, a_coef, 0.0)
    assert hertz_stiffness_of_root(a_coef, root) == hertz_stiffness(delta, a_coef)
    # the stored energy is the work of the elastic force from 0 to delta (Simpson on a
    # fine grid in sqrt(delta), where the integrand is smooth), and (2/5) delta F_el
    s = np.linspace(0.0, math.sqrt(delta), 2001)
    work = np.sum(np.diff(s) / 6 * (_integrand(s[:-1], a_coef) + 4 * _integrand(
        0.5 * (s[:-1] + s[1:]), a_coef) + _integrand(s[1:], a_coef)))
    assert hertz_energy(delta, a_coef) == pytest.approx(work, rel=1e-10)
    assert hertz_energy(delta, a_coef) == pytest.approx(HERTZ_ENERGY_FRACTION * delta * f_el,
                                                        rel=1e-14)


def _integrand(s, a_coef):
    """F_el(d) dd/ds at d = s^2: A s^3 x 2 s."""
    return 2.0 * a_coef * s**4


def test_tsuji_damping_scales_with_the_quarter_power_and_never_pulls():
    a_coef, gamma = 1.2e10, 40.0
    for delta in (1e-6, 16e-6):
        f, f_el = hertz_normal(delta, 0.3, a_coef, gamma)
        assert f - f_el == pytest.approx(gamma * delta**0.25 * 0.3, rel=1e-13)
    f, _ = hertz_normal(1e-9, -1e3, a_coef, gamma)  # fast opening: the dashpot would pull
    assert f == 0.0
