"""Elliptical Hertz contact against Johnson's solution (docs/model.md section 15.1).

The independent reference evaluates Johnson's defining integrals (Contact Mechanics, 1985,
eq 3.29's integral form, before its reduction to K and E) by quadrature, and the half-space's
Boussinesq integral of the pressure, never the module's elliptic-integral calls.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import dblquad, quad
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from granchain.core import elliptic_hertz as eh
from granchain.core.elliptic_hertz_fast import equivalent_radius_fast

E_STAR = 0.582e9  # the paper's bead-guide E' (docs/model.md section 2.2 table), Pa
R_BEAD, R_TUBE = 9.53e-3, 6.35e-3  # the paper's bead and PTFE tube radii, m
LAMBDA = 0.656  # the paper's sphere-cylinder factor (contact.sphere_cylinder_lambda)


def _integral(a: float, b: float, pa: float, pb: float) -> float:
    """int_0^inf dw / ((a^2+w)^pa (b^2+w)^pb sqrt(w)), with w = t^2 (smooth integrand)."""
    val, _ = quad(lambda t: 2.0 / ((a * a + t * t) ** pa * (b * b + t * t) ** pb),
                  0.0, np.inf, epsabs=0.0, epsrel=1e-13, limit=200)
    return val


def _johnson_by_quadrature(load: float, a_curv: float, b_curv: float,
                           e_star: float) -> tuple[float, float, float, float]:
    """(a, b, delta, p0) from Johnson's integral relations, solved with quadrature.

    With p = p0 sqrt(1 - x^2/a^2 - y^2/b^2), the surfaces' displacement inside the ellipse is
    (p0 a b / 2E*) int_0^inf (1 - x^2/(a^2+w) - y^2/(b^2+w)) dw / sqrt(w (a^2+w)(b^2+w)),
    which must equal delta - A x^2 - B y^2; and P = (2/3) pi p0 a b.
    """
    ratio = b_curv / a_curv

    def f(k: float) -> float:  # B/A of an ellipse with b/a = k (a = 1)
        return _integral(1.0, k, 0.5, 1.5) / _integral(1.0, k, 1.5, 0.5) - ratio

    k = 1.0 if ratio == 1.0 else brentq(f, 1e-4, 1.0, xtol=1e-15, rtol=1e-15)
    c = 3.0 * load / (4.0 * math.pi * e_star)  # p0 a b / (2 E*)
    a = (c * _integral(1.0, k, 1.5, 0.5) / a_curv) ** (1.0 / 3.0)  # degree -3 in (a, b)
    b = k * a
    delta = c * _integral(a, b, 0.5, 0.5)
    return a, b, delta, 3.0 * load / (2.0 * math.pi * a * b)


def _boussinesq(x: float, y: float, a: float, b: float, p0: float, e_star: float) -> float:
    """Normal displacement (both bodies) at (x, y) of the elliptical Hertz pressure.

    u = (1/(pi E*)) int p dA / r; in polar coordinates (s, phi) about (x, y) the 1/r cancels
    the Jacobian, leaving int_0^(2 pi) int_0^(s_hi) p ds dphi, with the pressure's square root
    vanishing at the ellipse (s_hi) handled by an algebraic-weight rule.
    """

    def ray(phi: float) -> float:
        c, s = math.cos(phi), math.sin(phi)
        # 1 - q(s) = al (s_hi - s)(s - s_lo) along the ray, q the ellipse's quadratic form
        al = c * c / a**2 + s * s / b**2
        be = x * c / a**2 + y * s / b**2
        ga = x * x / a**2 + y * y / b**2 - 1.0
        root = math.sqrt(be * be - al * ga)
        s_hi, s_lo = (-be + root) / al, (-be - root) / al
        val, _ = quad(lambda t: p0 * math.sqrt(al * (t - s_lo)), 0.0, s_hi,
                      weight="alg", wvar=(0.0, 0.5), epsabs=0.0, epsrel=1e-12)
        return val

    u, _ = quad(ray, 0.0, 2.0 * math.pi, epsabs=0.0, epsrel=1e-11, limit=200)
    return u / (math.pi * e_star)


def test_circular_limit_equals_sphere_formulas() -> None:
    """issue 26 item 1: sphere on sphere (B/A = 1) and two equal cylinders crossed at 90 deg
    (Johnson: a sphere of radius R on a flat) give a = (3PR/4E*)^(1/3), delta = a^2/R,
    p0 = 3P/(2 pi a^2), and R_eq = R, with R = 1/(A + B)."""
    load = 7.0
    r1, r2 = 9.53e-3, 4.0e-3
    cases = [
        (eh.relative_curvatures((1 / r1, 1 / r1), (1 / r2, 1 / r2), 0.3), r1 * r2 / (r1 + r2)),
        (eh.relative_curvatures((1 / r1, 0.0), (1 / r1, 0.0), math.pi / 2), r1),
    ]
    for (a_curv, b_curv), r in cases:
        assert b_curv / a_curv == pytest.approx(1.0, abs=1e-15)
        sol = eh.elliptic_contact(load, a_curv, b_curv, E_STAR)
        a = (3.0 * load * r / (4.0 * E_STAR)) ** (1.0 / 3.0)
        assert sol.a == pytest.approx(a, rel=1e-12)
        assert sol.b == pytest.approx(a, rel=1e-12)
        assert sol.approach == pytest.approx(a * a / r, rel=1e-12)
        assert sol.peak_pressure == pytest.approx(3.0 * load / (2.0 * math.pi * a * a), rel=1e-12)
        assert eh.equivalent_radius(a_curv, b_curv) == pytest.approx(r, rel=1e-12)
        assert eh.hertz_stiffness(a_curv, b_curv, E_STAR) == pytest.approx(
            4.0 / 3.0 * E_STAR * math.sqrt(r), rel=1e-12)
    # just off the circle (B/A = 1 + 1e-9) the solution is continuous: no 0/0 in (K - E)/m
    near = eh.elliptic_contact(load, 1.0, 1.0 + 1e-9, E_STAR)
    circ = eh.elliptic_contact(load, 1.0, 1.0, E_STAR)
    assert near.a == pytest.approx(circ.a, rel=1e-9)
    assert near.approach == pytest.approx(circ.approach, rel=1e-9)


def test_crossing_angles_match_johnson_integrals() -> None:
    """issue 26 item 1: two cylinders (10 and 6 mm) crossed at 90, 60, 30, 10 deg and the
    paper's bead on its straight tube: a, b, delta, p0 equal an independent solve of Johnson's
    integral relations by quadrature within 1e-12 (the issue asks 1e-3; found ~2e-15); the relative
    curvatures of equal cylinders give B/A = cot^2(psi/2) (Johnson eq 4.3)."""
    load = 12.0
    r1, r2 = 10e-3, 6e-3
    geoms = [eh.relative_curvatures((1 / r1, 0.0), (1 / r2, 0.0), math.radians(psi))
             for psi in (90.0, 60.0, 30.0, 10.0)]
    geoms.append(eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE))
    for a_curv, b_curv in geoms:
        sol = eh.elliptic_contact(load, a_curv, b_curv, E_STAR)
        a, b, delta, p0 = _johnson_by_quadrature(load, a_curv, b_curv, E_STAR)
        assert sol.a >= sol.b
        for got, want in ((sol.a, a), (sol.b, b), (sol.approach, delta),
                          (sol.peak_pressure, p0)):
            assert got == pytest.approx(want, rel=1e-12)
        assert sol.m == pytest.approx(1.0 - (b / a) ** 2, abs=1e-9)
    for psi in (60.0, 30.0, 10.0):
        a_curv, b_curv = eh.relative_curvatures((1 / r1, 0.0), (1 / r1, 0.0), math.radians(psi))
        assert b_curv / a_curv == pytest.approx(1.0 / math.tan(math.radians(psi) / 2) ** 2,
                                                rel=1e-12)


def test_boussinesq_displacement_of_the_pressure_closes_the_gap() -> None:
    """issue 26 item 1: the half-space displacement of the solved pressure (Boussinesq's
    integral, u = (1/(pi E*)) int p / r dA, by quadrature in polar coordinates about each
    point) equals delta - A x^2 - B y^2 inside the ellipse within 1e-12 of delta (found
    5e-16), for the paper's bead on its tube and two cylinders crossed at 30 deg: the contact
    condition itself, independent of Johnson's reduction."""
    load = 5.0
    geoms = [eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE),
             eh.relative_curvatures((1 / 10e-3, 0.0), (1 / 6e-3, 0.0), math.radians(30.0))]
    for a_curv, b_curv in geoms:
        sol = eh.elliptic_contact(load, a_curv, b_curv, E_STAR)
        a, b, p0 = sol.a, sol.b, sol.peak_pressure
        for fx, fy in ((0.0, 0.0), (0.6, 0.0), (0.3, -0.5)):
            x, y = fx * a, fy * b
            u = _boussinesq(x, y, a, b, p0, E_STAR)
            assert u == pytest.approx(sol.approach - a_curv * x * x - b_curv * y * y,
                                      abs=1e-12 * sol.approach)


def test_load_for_approach_inverts_and_is_three_halves_power() -> None:
    """issue 26 item 1: P(delta(P)) = P to 1e-12 over four decades of load, and for fixed
    geometry P(2 delta) = 2^(3/2) P(delta) exactly (the law is K delta^(3/2))."""
    a_curv, b_curv = eh.relative_curvatures((1 / 10e-3, 0.0), (1 / 6e-3, 0.0), math.radians(20))
    for load in (1e-2, 1.0, 30.0, 100.0):
        delta = eh.elliptic_contact(load, a_curv, b_curv, E_STAR).approach
        assert eh.load_for_approach(delta, a_curv, b_curv, E_STAR) == pytest.approx(
            load, rel=1e-12)
    d = 3e-6
    p1 = eh.load_for_approach(d, a_curv, b_curv, E_STAR)
    assert eh.load_for_approach(2 * d, a_curv, b_curv, E_STAR) == pytest.approx(
        2 ** 1.5 * p1, rel=1e-14)
    # approach ~ P^(2/3) from the solver itself (not only from K)
    s1 = eh.elliptic_contact(1.0, a_curv, b_curv, E_STAR)
    s8 = eh.elliptic_contact(8.0, a_curv, b_curv, E_STAR)
    assert s8.approach == pytest.approx(4.0 * s1.approach, rel=1e-13)
    assert s8.a == pytest.approx(2.0 * s1.a, rel=1e-13)


def test_pressure_integrates_to_load() -> None:
    """issue 26 item 1: p0 sqrt(1 - x^2/a^2 - y^2/b^2) over the ellipse integrates to P within
    1e-6 (two-dimensional quadrature) for the paper's bead on its tube."""
    load = 20.0
    sol = eh.elliptic_contact(load, *eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE), E_STAR)
    a, b, p0 = sol.a, sol.b, sol.peak_pressure

    def p(y: float, x: float) -> float:
        return p0 * math.sqrt(max(0.0, 1.0 - (x / a) ** 2 - (y / b) ** 2))

    def half(x: float) -> float:
        return b * math.sqrt(max(0.0, 1.0 - (x / a) ** 2))

    total, _ = dblquad(p, -a, a, lambda x: -half(x), half, epsabs=0.0, epsrel=1e-10)
    assert total == pytest.approx(load, rel=1e-6)


def test_paper_bead_equivalent_radius_against_lambda() -> None:
    """issue 26 item 1: the paper's bead (R = 9.53 mm) on its straight tube (R_G = 6.35 mm):
    B/A = 1 + R/R_G = 2.50079, e^2 = 0.704045, R_eq = 0.654625 R, so the paper's lambda = 0.656
    is 0.210 % above the exact equivalent-sphere radius (its force 0.105 % high at equal
    approach). With the chain's curvature at the apex of Delta = 40.5 mm (rho = H^2/(pi^2
    Delta), H = 2RN, N = 21: 0.4008 m), a bead on the outer tube (the surface concave along
    the axis, radius rho + R) has R_eq = 0.663539 R (lambda 1.136 % low), on the inner tube
    (convex, rho - R) 0.645648 R (lambda 1.603 % high); with the model's H = 2R(N - 1),
    0.664449 R and 0.644725 R. R_eq also equals (P / (4/3 E*
    delta^(3/2)))^2 of the quadrature solve. The ellipse's peak pressure is 4.806 % above the
    lambda-sphere's (2 E*/pi) sqrt(delta / (lambda R)) at equal approach (the contact
    diagnostics' formula, docs/model.md section 6.4), at every approach."""
    straight = eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE)
    assert straight[1] / straight[0] == pytest.approx(1.0 + R_BEAD / R_TUBE, rel=1e-14)
    assert eh.eccentricity_squared(*straight) == pytest.approx(0.704045, abs=1e-6)
    lam = eh.equivalent_radius(*straight) / R_BEAD
    assert lam == pytest.approx(0.654625, abs=1e-6)
    assert LAMBDA / lam - 1.0 == pytest.approx(2.10e-3, abs=1e-5)
    _, _, delta, _ = _johnson_by_quadrature(10.0, *straight, E_STAR)
    assert (10.0 / (4.0 / 3.0 * E_STAR * delta ** 1.5)) ** 2 / R_BEAD == pytest.approx(
        lam, rel=1e-9)
    for d in (1e-6, 3e-5):
        sol = eh.elliptic_contact(eh.load_for_approach(d, *straight, E_STAR), *straight, E_STAR)
        assert sol.approach == pytest.approx(d, rel=1e-13)
        sphere_p0 = 2.0 * E_STAR / math.pi * math.sqrt(d / (LAMBDA * R_BEAD))
        assert sol.peak_pressure / sphere_p0 == pytest.approx(1.048056, abs=1e-6)
    n = 21
    rho = (2 * R_BEAD * n) ** 2 / (math.pi ** 2 * 40.5e-3)
    assert rho == pytest.approx(0.40080, abs=1e-5)
    outer = eh.equivalent_radius(*eh.sphere_on_tube_curvatures(
        R_BEAD, R_TUBE, -1.0 / (rho + R_BEAD))) / R_BEAD
    inner = eh.equivalent_radius(*eh.sphere_on_tube_curvatures(
        R_BEAD, R_TUBE, 1.0 / (rho - R_BEAD))) / R_BEAD
    assert outer == pytest.approx(0.663539, abs=1e-6)
    assert inner == pytest.approx(0.645648, abs=1e-6)
    assert LAMBDA / outer - 1.0 == pytest.approx(-1.136e-2, abs=1e-5)
    assert LAMBDA / inner - 1.0 == pytest.approx(1.603e-2, abs=1e-5)
    # the model's H (docs/model.md section 4.4) is at most 2R(N - 1): rho = 0.3635 m
    rho = (2 * R_BEAD * (n - 1)) ** 2 / (math.pi ** 2 * 40.5e-3)
    assert eh.equivalent_radius(*eh.sphere_on_tube_curvatures(
        R_BEAD, R_TUBE, -1.0 / (rho + R_BEAD))) / R_BEAD == pytest.approx(0.664449, abs=1e-6)
    assert eh.equivalent_radius(*eh.sphere_on_tube_curvatures(
        R_BEAD, R_TUBE, 1.0 / (rho - R_BEAD))) / R_BEAD == pytest.approx(0.644725, abs=1e-6)
    # at 10 N on the straight tube (docs/model.md section 15.1's numbers)
    sol = eh.elliptic_contact(10.0, *straight, E_STAR)
    assert (sol.a, sol.b) == pytest.approx((0.5719e-3, 0.3111e-3), abs=1e-7)
    assert (sol.approach, sol.peak_pressure) == pytest.approx((29.86e-6, 26.84e6), rel=2e-4)


def test_carlson_differences_equal_ellipk_ellipe() -> None:
    """issue 26 item 1: the module's cancellation-free (K - E)/m and (E/(1-m) - K)/m (Carlson's
    R_D) equal scipy's ellipk/ellipe (parameter m = e^2) where the direct difference is exact
    enough (m >= 0.1) to 1e-13, and tend to pi/4 at the circle; B/A = curvature_ratio(m) is
    recovered by the root find from B/A = 1 + 1e-12 to 1e6, and the solved b/a of B/A = 1e4 and
    1e8 gives B/A back by quadrature to 1e-12 (round trips through m lose digits as m -> 1,
    the root in b^2/a^2 does not)."""
    for m in (0.1, 0.5, 0.9, 0.999):
        k, e = ellipk(m), ellipe(m)
        b_over_a_sq = 1.0 - m
        da, db = (k - e) / m, (e / b_over_a_sq - k) / m
        assert eh.curvature_ratio(m) == pytest.approx(db / da, rel=1e-13)
    assert eh.curvature_ratio(1e-14) == pytest.approx(1.0, abs=1e-13)
    for ratio in (1.0 + 1e-12, 1.5, 130.0, 1e6):
        m = eh.eccentricity_squared(1.0, ratio)
        assert eh.curvature_ratio(m) == pytest.approx(ratio, rel=1e-10)
    # slender ellipses: the solved b/a gives B/A by quadrature of Johnson's integrals
    for ratio in (1e4, 1e8):
        sol = eh.elliptic_contact(1.0, 1.0, ratio, E_STAR)
        k = sol.b / sol.a
        assert _integral(1.0, k, 0.5, 1.5) / _integral(1.0, k, 1.5, 0.5) == pytest.approx(
            ratio, rel=1e-12)


def test_bad_geometry_and_load_messages() -> None:
    """issue 26 item 1: parallel cylinders (a line contact), a negative load, A > B and a
    zero contact modulus are refused with one-line messages naming the quantity and the value."""
    with pytest.raises(ValueError, match=r"^elliptical Hertz contact needs both relative "
                       r"curvatures positive, got A = 0 1/m, B = 166\.667 1/m"):
        eh.relative_curvatures((1 / 6e-3, 0.0), (1 / 6e-3, 0.0), 0.0)
    with pytest.raises(ValueError, match=r"^normal load must be >= 0 N, got -1\.0$"):
        eh.elliptic_contact(-1.0, 1.0, 2.0, E_STAR)
    with pytest.raises(ValueError, match=r"^relative curvatures must satisfy 0 < A <= B, "
                       r"got A = 2\.0, B = 1\.0$"):
        eh.equivalent_radius(2.0, 1.0)
    with pytest.raises(ValueError, match=r"^contact modulus E\* must be > 0 Pa, got 0\.0$"):
        eh.load_for_approach(1e-6, 1.0, 2.0, 0.0)


def test_fast_equivalent_radius_equals_the_exact_solver() -> None:
    """issue 26 item 1: the njit Chebyshev evaluation of R_eq (core.elliptic_hertz_fast's
    ``equivalent_radius_fast``, for a kernel whose contact geometry changes) equals the
    exact solver within 1e-12 at the circle, the paper's bead on straight and bent tubes,
    and 200 random B/A in [1, 1e4] (found 2e-14), and is NaN outside its table (B/A > 1e4,
    A > B)."""
    table = eh.equivalent_radius_table(max_ratio=1e4)
    assert table[0] == pytest.approx(math.log(1e4), rel=1e-15)
    rng = np.random.default_rng(26)
    geoms = [(3.0, 3.0), eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE),
             eh.sphere_on_tube_curvatures(R_BEAD, R_TUBE, -1.0 / 0.41)]
    geoms += [(52.4, 52.4 * r) for r in np.exp(rng.uniform(0.0, math.log(1e4), 200))]
    for a_curv, b_curv in geoms:
        assert equivalent_radius_fast(a_curv, b_curv, table) == pytest.approx(
            eh.equivalent_radius(a_curv, b_curv), rel=1e-12)
    assert math.isnan(equivalent_radius_fast(1.0, 2e4, table))
    assert math.isnan(equivalent_radius_fast(2.0, 1.0, table))
