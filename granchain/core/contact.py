"""Contact laws (MODEL.md sections 2-3), unit-free numba functions shared by every model level.

Normal: damped Hertz with Tsuji damping, f_n = A d^(3/2) + gamma d^(1/4) d', clipped at 0.
Tangential: Mindlin spring K = k sqrt(d) with dashpot, Coulomb-capped.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def hertz_normal(delta: float, delta_dot: float, a_coef: float, gamma_coef: float):
    """Return (applied force, elastic part) for overlap ``delta`` > 0 closing at ``delta_dot``.

    The applied force never pulls (clipped at 0); ``applied - elastic`` is the damping force
    that actually acts, so ``(applied - elastic) * delta_dot >= 0`` is the dissipated power.
    """
    root = math.sqrt(delta)
    f_el = a_coef * delta * root
    f = f_el + gamma_coef * math.sqrt(root) * delta_dot
    if f < 0.0:
        f = 0.0
    return f, f_el


@njit(cache=True, inline="always")
def hertz_energy(delta: float, a_coef: float) -> float:
    """Elastic energy (2/5) A d^(5/2) stored in a Hertz contact."""
    return 0.4 * a_coef * delta * delta * math.sqrt(delta)


@njit(cache=True, inline="always")
def mindlin_tangential(
    xi: float,
    xi_dot: float,
    dt: float,
    delta: float,
    k_coef: float,
    gamma_t_coef: float,
    mu: float,
    f_n: float,
    incremental: bool,
    spring_prev: float,
):
    """Advance one Mindlin-Coulomb contact by ``dt``.

    ``xi`` is the stored tangential displacement (total form) and ``spring_prev`` the stored
    spring force (incremental form: dF = K dxi). Returns
    (tangential force, new xi, new spring force, slid) with the force along +t opposing xi.
    The spring part is capped at mu |f_n|; when capped, xi is reset to the cap so the spring
    stores no more than the cap (MODEL.md section 2).
    """
    root = math.sqrt(delta)
    k = k_coef * root
    xi_new = xi + xi_dot * dt
    if incremental:
        spring = spring_prev - k * xi_dot * dt
    else:
        spring = -k * xi_new
    cap = mu * abs(f_n)
    slid = False
    if abs(spring) > cap:
        spring = math.copysign(cap, spring)
        xi_new = -spring / k if k > 0.0 else 0.0
        slid = True
    damp = -gamma_t_coef * math.sqrt(root) * xi_dot
    if slid:
        damp = 0.0  # a sliding contact transmits only the Coulomb force
    return spring + damp, xi_new, spring, slid


@njit(cache=True, inline="always")
def mindlin_coulomb(
    xi: float,
    xi_dot: float,
    dt: float,
    delta: float,
    k_coef: float,
    gamma_t_coef: float,
    mu: float,
    f_n: float,
    incremental: bool,
    spring_prev: float,
):
    """``mindlin_tangential`` plus the energy the step dissipated by sliding.

    Returns (tangential force, new xi, new spring force, sliding dissipation, damping force).
    Sliding dissipation = cap x slip, slip = (|trial spring| - cap) / K: the Coulomb work of
    the part of the tangential displacement the capped spring did not take up. The total
    (spring + dashpot) is also held to mu |f_n| (our choice: MODEL.md caps the spring part;
    without this a stiff dashpot could exceed Coulomb at the onset of stick).
    """
    root = math.sqrt(delta)
    k = k_coef * root
    xi_new = xi + xi_dot * dt
    if incremental:
        spring = spring_prev - k * xi_dot * dt
    else:
        spring = -k * xi_new
    cap = mu * abs(f_n)
    slide = 0.0
    damp = -gamma_t_coef * math.sqrt(root) * xi_dot
    if abs(spring) > cap:
        if k > 0.0:
            slide = cap * (abs(spring) - cap) / k
        spring = math.copysign(cap, spring)
        xi_new = -spring / k if k > 0.0 else 0.0
        damp = 0.0  # a sliding contact transmits only the Coulomb force
    elif abs(spring + damp) > cap:
        # our choice: the dashpot may not push the total past Coulomb either
        damp = math.copysign(cap, spring + damp) - spring
    return spring + damp, xi_new, spring, slide, damp
