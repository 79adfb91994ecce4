"""Elliptical Hertz contact of two curved bodies (docs/model.md section 15.1; issue 26 item 1).

The exact solver is setup-time numpy/scipy: for a fixed contact geometry the elliptical
contact is still P = K delta^(3/2), so a kernel needs only K (or the equivalent-sphere radius
R_eq, the coefficient of the existing Hertz law), computed here once per contact geometry.

Conventions (Johnson, Contact Mechanics, 1985, sections 3.4 and 4.2). The gap between the
undeformed surfaces is h = A x^2 + B y^2 with 0 < A <= B; the contact ellipse has semi-axes
a >= b along x and y, eccentricity e = sqrt(1 - b^2/a^2). The complete elliptic integrals
take the PARAMETER m = e^2 (scipy's convention, not the modulus e):
K(m) = int_0^(pi/2) (1 - m sin^2 t)^(-1/2) dt,  E(m) = int_0^(pi/2) (1 - m sin^2 t)^(1/2) dt.
With the pressure p = p0 sqrt(1 - x^2/a^2 - y^2/b^2) and 1/E* = sum (1 - nu_i^2)/E_i:

    P     = (2/3) pi p0 a b
    delta = p0 b K(m) / E*
    A     = p0 b (K - E) / (E* a^2 m)
    B     = p0 b (E / (1 - m) - K) / (E* a^2 m)
    B / A = (E / (1 - m) - K) / (K - E)          (a function of m alone)

The two differences vanish like m as m -> 0 (the circular limit), so they are evaluated
through Carlson's R_D without cancellation (DLMF 19.25.1):
K - E = (m/3) R_D(0, 1 - m, 1),  E/(1 - m) - K = (m/3) R_D(0, 1, 1 - m).

For a kernel whose contact geometry changes (a bending tube), ``equivalent_radius_table`` fits
R_eq once, as a Chebyshev series in ln(B/A), and the njit ``equivalent_radius_fast``
(core.elliptic_hertz_fast: this module loads no numba) evaluates it (no scipy, no root
find) to ~1e-14.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev
from scipy.optimize import brentq
from scipy.special import ellipkm1, elliprd

__all__ = [
    "EllipticContact",
    "curvature_ratio",
    "eccentricity_squared",
    "elliptic_contact",
    "equivalent_radius",
    "pressure_radius",
    "equivalent_radius_table",
    "hertz_stiffness",
    "load_for_approach",
    "relative_curvatures",
    "sphere_on_tube_curvatures",
]

# b^2/a^2 below which the ellipse is refused: B/A ~ 1e13, far beyond any bead contact.
_MIN_AXIS_RATIO_SQ = 1e-24


def relative_curvatures(k1: tuple[float, float], k2: tuple[float, float],
                        psi: float) -> tuple[float, float]:
    """(A, B), A <= B, of two bodies with principal curvatures k1, k2 (1/m, convex > 0).

    psi is the angle (rad) between the plane of k1[0] and the plane of k2[0] (Johnson eq 4.3):
    A + B = (k1' + k1'' + k2' + k2'')/2,
    B - A = (1/2) sqrt((k1' - k1'')^2 + (k2' - k2'')^2 + 2 (k1' - k1'')(k2' - k2'') cos 2 psi).
    For two cylinders k = (1/R, 0), psi is the angle between their axes.
    """
    d1, d2 = k1[0] - k1[1], k2[0] - k2[1]
    total = 0.5 * (k1[0] + k1[1] + k2[0] + k2[1])
    # max(0, .): the radicand is a sum of squares minus round-off at psi = 90 deg, d1 = d2
    diff = 0.5 * math.sqrt(max(0.0, d1 * d1 + d2 * d2 + 2.0 * d1 * d2 * math.cos(2.0 * psi)))
    a_curv, b_curv = 0.5 * (total - diff), 0.5 * (total + diff)
    if not a_curv > 0.0:
        raise ValueError(f"elliptical Hertz contact needs both relative curvatures positive, "
                         f"got A = {a_curv:.6g} 1/m, B = {b_curv:.6g} 1/m (a line or "
                         f"conforming contact)")
    return a_curv, b_curv


def sphere_on_tube_curvatures(radius: float, tube_radius: float,
                              axis_curvature: float = 0.0) -> tuple[float, float]:
    """(A, B) of a sphere of ``radius`` touching a tube of ``tube_radius`` from outside.

    ``axis_curvature`` is the normal curvature of the tube's surface along its axis at the
    contact point: 0 for a straight tube; for a tube whose axis is bent, -1/(rho_c) when the
    contact faces the centre of the bend (the surface is concave along the axis, rho_c its
    radius there), +1/rho_c on the convex side. A sphere has no principal direction, so the
    angle between the principal planes does not enter.
    """
    return relative_curvatures((1.0 / radius, 1.0 / radius),
                               (1.0 / tube_radius, axis_curvature), 0.0)


def _diff_a(m1: float) -> float:
    """(K - E)/m as a function of m1 = 1 - m = b^2/a^2 (no cancellation at m -> 0)."""
    return float(elliprd(0.0, m1, 1.0)) / 3.0


def _diff_b(m1: float) -> float:
    """(E/(1 - m) - K)/m as a function of m1 = 1 - m."""
    return float(elliprd(0.0, 1.0, m1)) / 3.0


def curvature_ratio(m: float) -> float:
    """B/A of the contact ellipse of eccentricity^2 m (1 at m = 0, growing without bound)."""
    m1 = 1.0 - m
    return _diff_b(m1) / _diff_a(m1)


def _axis_ratio_sq(ratio: float) -> float:
    """m1 = b^2/a^2 = 1 - e^2 solving curvature_ratio(1 - m1) = ratio (ratio = B/A >= 1)."""
    if not ratio >= 1.0:
        raise ValueError(f"curvature ratio B/A must be >= 1, got {ratio!r}")
    if ratio == 1.0:
        return 1.0
    # The root in t = ln m1 in (ln 1e-24, 0]: B/A is monotone in m1, about 1 + (3/4)(1 - m1)
    # near the circle and ~ 2/(m1 ln(1/m1)) for a slender ellipse, so ln m1 spreads both ends.
    lo = math.log(_MIN_AXIS_RATIO_SQ)
    f_lo = _diff_b(_MIN_AXIS_RATIO_SQ) / _diff_a(_MIN_AXIS_RATIO_SQ) - ratio
    if f_lo < 0.0:
        raise ValueError(f"curvature ratio B/A = {ratio:.6g} is beyond the solver's range "
                         f"(b/a below 1e-12)")

    def f(t: float) -> float:
        m1 = math.exp(t)
        return _diff_b(m1) / _diff_a(m1) - ratio

    t = brentq(f, lo, 0.0, xtol=1e-15, rtol=1e-15, maxiter=200)
    return math.exp(t)


def eccentricity_squared(a_curv: float, b_curv: float) -> float:
    """m = e^2 = 1 - b^2/a^2 of the contact ellipse for relative curvatures A <= B."""
    return 1.0 - _axis_ratio_sq(b_curv / a_curv)


@dataclass(frozen=True)
class EllipticContact:
    """Johnson's solution for one load: semi-axes a >= b (a along A's direction), m = e^2."""

    load: float
    a: float
    b: float
    approach: float
    peak_pressure: float
    m: float


def _check_modulus(e_star: float) -> None:
    if not e_star > 0.0:
        raise ValueError(f"contact modulus E* must be > 0 Pa, got {e_star!r}")


def _shape(a_curv: float, b_curv: float) -> tuple[float, float, float]:
    """(m1, (K - E)/m, K) for the geometry: everything that does not scale with the load."""
    if not 0.0 < a_curv <= b_curv:
        raise ValueError(f"relative curvatures must satisfy 0 < A <= B, "
                         f"got A = {a_curv!r}, B = {b_curv!r}")
    m1 = _axis_ratio_sq(b_curv / a_curv)
    # ellipkm1 takes 1 - m: K(m) stays exact as the ellipse grows slender (m -> 1)
    return m1, _diff_a(m1), float(ellipkm1(m1))


def elliptic_contact(load: float, a_curv: float, b_curv: float,
                     e_star: float) -> EllipticContact:
    """Contact ellipse, approach and peak pressure under normal ``load`` (SI units).

    From A = p0 b D / (E* a^2) with D = (K - E)/m and p0 = 3P/(2 pi a b):
    a^3 = 3 P D / (2 pi E* A), b = a sqrt(1 - m), delta = 3 P K / (2 pi E* a).
    """
    if not load >= 0.0:
        raise ValueError(f"normal load must be >= 0 N, got {load!r}")
    _check_modulus(e_star)
    m1, d, k = _shape(a_curv, b_curv)
    a = (3.0 * load * d / (2.0 * math.pi * e_star * a_curv)) ** (1.0 / 3.0)
    b = a * math.sqrt(m1)
    if load == 0.0:
        return EllipticContact(0.0, 0.0, 0.0, 0.0, 0.0, 1.0 - m1)
    approach = 3.0 * load * k / (2.0 * math.pi * e_star * a)
    p0 = 3.0 * load / (2.0 * math.pi * a * b)
    return EllipticContact(load, a, b, approach, p0, 1.0 - m1)


def hertz_stiffness(a_curv: float, b_curv: float, e_star: float) -> float:
    """K of P = K delta^(3/2) for the geometry: (2 pi E*/3) sqrt(D/A) K(m)^(-3/2).

    (Eliminating a between the two lines of ``elliptic_contact``.) The circle gives
    (4/3) E* sqrt(R), R = 1/(A + B).
    """
    _check_modulus(e_star)
    _, d, k = _shape(a_curv, b_curv)
    return 2.0 * math.pi * e_star / 3.0 * math.sqrt(d / a_curv) * k ** -1.5


def equivalent_radius(a_curv: float, b_curv: float) -> float:
    """R_eq with (4/3) E* sqrt(R_eq) delta^(3/2) = P(delta): (pi^2/4) D / (A K(m)^3).

    The sphere-law coefficient's radius, so the existing Hertz law (``contact_laws``,
    B = (4/3) sqrt(r_eff) E') is exact for this geometry with r_eff = R_eq.
    """
    _, d, k = _shape(a_curv, b_curv)
    return math.pi ** 2 / 4.0 * d / (a_curv * k ** 3)


def pressure_radius(a_curv: float, b_curv: float) -> float:
    """R_p with (2 E*/pi) sqrt(delta / R_p) = p0(delta): the radius the sphere's peak
    pressure formula needs to give the ellipse's peak pressure at approach delta. Hertz is
    self-similar (p0 and sqrt(delta) both grow as P^(1/3)), so one R_p serves every load
    and modulus: R_p = delta (2 E*/(pi p0))^2 at a unit load and E*. The circle gives
    R = 1/(A + B), as ``equivalent_radius`` does; an ellipse gives less than its R_eq (a
    higher peak pressure at the same approach).
    """
    c = elliptic_contact(1.0, a_curv, b_curv, 1.0)
    return c.approach * (2.0 / (math.pi * c.peak_pressure)) ** 2


def load_for_approach(approach: float, a_curv: float, b_curv: float, e_star: float) -> float:
    """P(delta) = K delta^(3/2): the load a DEM contact needs for a given approach."""
    if not approach >= 0.0:
        raise ValueError(f"approach must be >= 0 m, got {approach!r}")
    return hertz_stiffness(a_curv, b_curv, e_star) * approach ** 1.5



def _scaled_radius(u: float) -> float:
    """2 sqrt(A B) R_eq at B/A = e^u: 1 at the circle, smooth in u."""
    ratio = math.exp(u)
    return equivalent_radius(1.0, ratio) * 2.0 * math.sqrt(ratio)


def equivalent_radius_table(max_ratio: float = 1e4, degree: int = 32) -> np.ndarray:
    """Chebyshev coefficients of 2 sqrt(AB) R_eq in t = 2 ln(B/A)/ln(max_ratio) - 1.

    The first entry is ln(max_ratio) (the kernel's range), the rest the series. Fitted at
    the Chebyshev nodes from the exact solver: setup-time, once per run.
    """
    if not max_ratio > 1.0:
        raise ValueError(f"max_ratio must be > 1, got {max_ratio!r}")
    u_max = math.log(max_ratio)
    t = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    values = [_scaled_radius(0.5 * (ti + 1.0) * u_max) for ti in t]
    return np.concatenate(([u_max], chebyshev.chebfit(t, values, degree)))
