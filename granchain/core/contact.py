"""Contact laws (docs/model.md sections 2-3), unit-free numba functions shared by every model level.

Normal: the Hertz-Tsuji law, one law declared in one place below: its force
f_n = A d^(3/2) + gamma d^(1/4) d' clipped at 0 (``hertz_normal``, ``hertz_normal_root``),
its elastic stiffness dF_el/dd = (3/2) A d^(1/2) (``hertz_stiffness``,
``hertz_stiffness_of_root``) and its stored energy (2/5) A d^(5/2) = (2/5) d F_el
(``hertz_energy``, ``HERTZ_ENERGY_FRACTION``).
Tangential: Mindlin spring K = k sqrt(d) with dashpot, Coulomb-capped.

Every normal law, this one included, is reached through core/normal_law.py's one entry
``normal_force`` (docs/model.md section 2.7), whose HERTZ branch is ``hertz_normal_root``;
an all-Hertz chain's kernels call the functions here directly (bit-identical, as fast).
What else assumes Hertz, and why (a new normal law must revisit each; docs/extending.md
"A contact law" says which run it already):

* Psi-bar (analysis.transmitted_energy) is the Hertz energy of the sensor contact at the
  measured force, (2/5) A_w^(-2/3) F^(5/3), by definition: the paper's quantity, not the
  energy of whatever law the run used.
* Takahashi-Imada (core/chain1d.py) modifies the force with the contact stiffness K and
  processes its output with it: it takes ``hertz_stiffness_of_root``, and its processed
  contact energy uses (2/5) d F_el = (2/5) K d^2 / (3/2).
* The chain1d kernels book each contact's energy as (2/5) d F_el from the force loop
  (``HERTZ_ENERGY_FRACTION``), which holds for F_el ~ d^(3/2) only.
* Tsuji's damping gamma d^(1/4) d' with gamma = alpha sqrt(m A) (assembly.tsuji_coefficient)
  gives a restitution independent of the impact speed for Hertz's d^(3/2) only.
* The dt bound (models/base.py: the stiffness (3/2) A^(2/3) F^(1/3) at the peak-force
  bound, and that bound from the energy (2/5) A d^(5/2)), and the static preload of the
  settled chain (models/chain1d.py: d = (W / A)^(2/3)) invert the Hertz force by hand for
  an all-Hertz chain; another law's twin (contact_laws.py) gives both for its own.
* The 2-D levels' Verlet kernel (core/dem2d.py) and chain1d's Verlet and DOPRI5 kernels
  run their contacts by their law when given ``laws`` / ``guide_laws``; the 2-D DOPRI5
  kernel (core/dem2d_dopri5.py) is Hertz's (the config refuses another law there). The 2-D
  settle (models/settle.py) solves on each contact's loading curve, and a tube holder's
  guide law is the law's own projection (contact_laws.NormalLaw.tube_holder).
"""

from __future__ import annotations

import math

from numba import njit

# Plain njit, not inline="always": scalars in and out, so a call holds no reference counts,
# and LLVM inlines each into its callers (the same step time). numba's IR inlining re-typed
# them at every call site: a third of dem2d_forces' compile (docs/performance.md, "Issue 25
# item 3, again").

# --- the Hertz-Tsuji normal law: force, stiffness and stored energy -------------------------

# stored energy over (overlap x elastic force): (2/5) A d^(5/2) = (2/5) d F_el
HERTZ_ENERGY_FRACTION = 0.4


@njit(cache=True)
def hertz_normal_root(delta: float, delta_dot: float, a_coef: float, gamma_coef: float):
    """``hertz_normal`` and sqrt(delta), for a caller that also needs the contact stiffness
    (``hertz_stiffness_of_root``) without a second square root."""
    root = math.sqrt(delta)
    f_el = a_coef * delta * root
    f = f_el + gamma_coef * math.sqrt(root) * delta_dot
    if f < 0.0:
        f = 0.0
    return f, f_el, root


@njit(cache=True)
def hertz_normal(delta: float, delta_dot: float, a_coef: float, gamma_coef: float):
    """Return (applied force, elastic part) for overlap ``delta`` > 0 closing at ``delta_dot``.

    The applied force never pulls (clipped at 0); ``applied - elastic`` is the damping force
    that actually acts, so ``(applied - elastic) * delta_dot >= 0`` is the dissipated power.
    """
    f, f_el, _ = hertz_normal_root(delta, delta_dot, a_coef, gamma_coef)
    return f, f_el


@njit(cache=True)
def hertz_stiffness_of_root(a_coef: float, root: float) -> float:
    """Elastic stiffness dF_el/d delta = (3/2) A sqrt(delta), from ``root`` = sqrt(delta)."""
    return 1.5 * a_coef * root


@njit(cache=True)
def hertz_stiffness(delta: float, a_coef: float) -> float:
    """Elastic stiffness dF_el/d delta = (3/2) A sqrt(delta) of a Hertz contact."""
    return hertz_stiffness_of_root(a_coef, math.sqrt(delta))


@njit(cache=True)
def hertz_energy(delta: float, a_coef: float) -> float:
    """Elastic energy (2/5) A d^(5/2) = HERTZ_ENERGY_FRACTION d F_el stored in a Hertz
    contact."""
    return 0.4 * a_coef * delta * delta * math.sqrt(delta)


# --- the Mindlin-Coulomb tangential law ------------------------------------------------------


# forceinline (LLVM's alwaysinline, not numba's IR inlining): LLVM's own cost model left a
# bead-guide call of it un-inlined in the plain chain's dem2d_forces (a 1.2x slower step)
@njit(cache=True, forceinline=True)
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
    * K changes with delta. Incremental (our default), the Mindlin-Deresiewicz rule
      dF = -K dxi + F dK / K on unloading (dK < 0: the contact shrinks), dF = -K dxi on
      loading. Over a step the unloading rule is exact (F / K - xi is conserved); loading
      takes K at the step's midpoint, (K_old + K_new) / 2, which makes the spring second
      order (K_new alone made a stuck contact's force first order in dt). The energy the
      rule removes is the stiffness dissipation (>= 0 in the continuum). Total: xi is
      kept, so the stored energy follows K up and down, and the change is booked with its
      sign (the paper's form is not conservative: loading at fixed xi creates energy).
    * The account: the work put into the spring over the step is the trapezoid of the
      spring forces the beads felt at its two ends, as in their Verlet kick, times the
      increment; that minus the change of the stored energy is the step's loss, booked as
      sliding dissipation beyond the stiffness part when the cap acts (exactly
      mu |f_n| x slip in steady sliding, and also the energy released when the cap drops),
      and as stiffness dissipation otherwise. So the balance closes to the integrator's
      order: second (it was first when the trapezoid began at the rescaled force).
    * The spring part is capped at mu |f_n| (docs/model.md section 2.3); the total
      (spring + dashpot) is also held to mu |f_n| (a stiff dashpot could exceed Coulomb
      at stick onset).
    """
    root = math.sqrt(delta)
    k = k_coef * root
    xi_new = xi + xi_step
    if incremental:
        e_prev = 0.5 * spring_prev * spring_prev / k_prev if k_prev > 0.0 else 0.0
        spring0 = spring_prev
        k_step = k
        if k_prev > 0.0:
            if k < k_prev:  # unloading: F / K - xi is conserved, exactly so over the step
                spring0 = spring_prev * (k / k_prev)
            else:  # loading: dF = -K dxi with K at the step's midpoint (second order)
                k_step = 0.5 * (k_prev + k)
        rescale_loss = e_prev - 0.5 * spring0 * spring0 / k if k > 0.0 else e_prev
        spring = spring0 - k_step * xi_step
    else:
        e_prev = 0.5 * k_prev * xi * xi
        rescale_loss = 0.5 * (k_prev - k) * xi * xi
        spring = -k * xi_new
    cap = mu * abs(f_n)
    damp = -gamma_t_coef * math.sqrt(root) * xi_dot
    capped = abs(spring) > cap
    if capped:
        spring = math.copysign(cap, spring)
        xi_new = -spring / k if k > 0.0 else 0.0
        damp = 0.0  # a sliding contact transmits only the Coulomb force
    elif abs(spring + damp) > cap:
        damp = math.copysign(cap, spring + damp) - spring
    # the work the beads put into the spring over the step (the trapezoid of the forces they
    # felt, as in their Verlet kick) minus the change of the stored energy is the loss
    e_new = 0.5 * spring * spring / k if k > 0.0 else 0.0
    loss = -0.5 * (spring_prev + spring) * xi_step - (e_new - e_prev)
    if capped:  # the loss beyond the stiffness change's is the sliding's
        stiff = rescale_loss
        slide = loss - rescale_loss
    else:
        stiff = loss
        slide = 0.0
    return spring + damp, xi_new, spring, k, slide, stiff, damp
