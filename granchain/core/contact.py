"""Contact laws (MODEL.md sections 2-3), unit-free numba functions shared by every model level.

Normal: damped Hertz with Tsuji damping, f_n = A d^(3/2) + gamma d^(1/4) d', clipped at 0.
Tangential: Mindlin spring K = k sqrt(d) with dashpot, Coulomb-capped.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def hertz_normal_root(delta: float, delta_dot: float, a_coef: float, gamma_coef: float):
    """``hertz_normal`` and sqrt(delta), for a caller that also needs the contact stiffness
    dF_el/d delta = (3/2) A sqrt(delta) without a second square root."""
    root = math.sqrt(delta)
    f_el = a_coef * delta * root
    f = f_el + gamma_coef * math.sqrt(root) * delta_dot
    if f < 0.0:
        f = 0.0
    return f, f_el, root


@njit(cache=True, inline="always")
def hertz_normal(delta: float, delta_dot: float, a_coef: float, gamma_coef: float):
    """Return (applied force, elastic part) for overlap ``delta`` > 0 closing at ``delta_dot``.

    The applied force never pulls (clipped at 0); ``applied - elastic`` is the damping force
    that actually acts, so ``(applied - elastic) * delta_dot >= 0`` is the dissipated power.
    """
    f, f_el, _ = hertz_normal_root(delta, delta_dot, a_coef, gamma_coef)
    return f, f_el


@njit(cache=True, inline="always")
def hertz_energy(delta: float, a_coef: float) -> float:
    """Elastic energy (2/5) A d^(5/2) stored in a Hertz contact."""
    return 0.4 * a_coef * delta * delta * math.sqrt(delta)


@njit(cache=True, inline="always")
def mindlin_coulomb(
    xi: float,
    xi_dot: float,
    xi_step: float,
    delta: float,
    k_coef: float,
    gamma_t_coef: float,
    mu: float,
    f_n: float,
    incremental: bool,
    spring_prev: float,
    k_prev: float,
):
    """One step of a Mindlin spring + dashpot with a Coulomb cap, with its energy account.

    ``xi`` is the stored tangential displacement (total form, the paper's: spring = -K xi),
    ``xi_step`` its change over the step, ``xi_dot`` the sliding rate the dashpot sees. A
    Verlet step passes the half-step rate times dt as ``xi_step`` (the midpoint rule, as for
    the positions; the end-of-step rate would make the spring a first-order backward-Euler
    sum, docs/model.md) and the predicted end-of-step rate as ``xi_dot``.
    ``spring_prev`` the stored spring force (incremental form: dF = -K dxi) and ``k_prev``
    the stiffness K = k_coef sqrt(delta) of the previous step (0 for a new contact).
    Returns (tangential force, new xi, new spring force, new K, sliding dissipation,
    stiffness dissipation, damping force).

    * Stored energy: spring^2 / (2 K) (incremental) or K xi^2 / 2 (total).
    * K changes with delta. Incremental (our default): on unloading the spring force is
      scaled by K_new / K_old (the contact shrinks, as in Mindlin-Deresiewicz unloading), so
      a change of K never raises the stored energy; the energy it removes is returned as
      stiffness dissipation (>= 0). Total: xi is kept, so the stored energy follows K up and
      down; the change is returned with its sign (the paper's form is not conservative:
      loading at fixed xi creates energy). Either way the energy balance closes.
    * Sliding dissipation = work put into the spring over the step (trapezoid rule, which
      is exact for the elastic spring) minus the change of its stored energy: exactly
      mu |f_n| x slip in steady sliding, and it also books the energy released when the
      cap drops (unloading), so the balance closes.
    * The spring part is capped at mu |f_n| (MODEL.md); the total (spring + dashpot) is also
      held to mu |f_n| (our choice: a stiff dashpot could exceed Coulomb at stick onset).
    """
    root = math.sqrt(delta)
    k = k_coef * root
    xi_new = xi + xi_step
    stiff = 0.0
    if incremental:
        spring0 = spring_prev
        if k_prev > 0.0:
            if k < k_prev:
                spring0 = spring_prev * (k / k_prev)
            stiff = 0.5 * spring_prev * spring_prev / k_prev - 0.5 * spring0 * spring0 / k
        spring = spring0 - k * xi_step
    else:
        stiff = 0.5 * (k_prev - k) * xi * xi
        spring0 = -k * xi
        spring = -k * xi_new
    cap = mu * abs(f_n)
    slide = 0.0
    damp = -gamma_t_coef * math.sqrt(root) * xi_dot
    if abs(spring) > cap:
        trial = spring
        spring = math.copysign(cap, trial)
        if k > 0.0:
            # work put in over the step (trapezoid, as the elastic part) minus energy stored
            slide = (-0.5 * (spring0 + spring) * xi_step
                     + 0.5 * (spring0 * spring0 - spring * spring) / k)
        xi_new = -spring / k if k > 0.0 else 0.0
        damp = 0.0  # a sliding contact transmits only the Coulomb force
    elif abs(spring + damp) > cap:
        damp = math.copysign(cap, spring + damp) - spring
    return spring + damp, xi_new, spring, k, slide, stiff, damp
