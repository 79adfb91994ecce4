"""The normal-law interface (docs/model.md section 2.7): one numba entry for every normal law,
unit-free and pure, dispatched on an integer law id.

``normal_force(law, params, state, delta, delta_dot)`` returns (applied force, elastic
force, elastic stiffness dF_el/d delta, stored elastic energy) of a contact with overlap
``delta`` > 0 closing at ``delta_dot``, and advances the contact's ``state`` row in place
(a history law's memory, e.g. Thornton's largest overlap). ``params`` is the contact's row
of ``LAW_PARAMS`` floats (``PARAM_*``), ``state`` its row of ``LAW_STATE`` floats
(``STATE_*``). The Python twin of each law (granchain/contact_laws.py) builds the rows and
inverts the loading curve for the dt bound, the preload and the settle.

Every law adds Tsuji's damping gamma d^(1/4) d' to its elastic force and clips the sum at
0, as Hertz-Tsuji does (core/contact.py). The HERTZ branch is ``contact.hertz_normal_root``
itself, with the same floating-point operations in the same order, so a Hertz contact is
bit-identical whichever way it is called; the hot loops of an all-Hertz chain call that
function directly (the branch on the law id is taken once per run, not per contact).

Thornton (1997), elastic-perfectly-plastic spheres: Hertz up to the limiting contact
pressure p_y, reached at delta_y = (pi p_y / (2 E*))^2 R*, F_y = A delta_y^(3/2); beyond,
F = F_y + pi p_y R* (delta - delta_y) while loading; unloading (and reloading up to the
largest overlap delta_m, the state) is Hertzian about the plastic radius R_p from the
plastic overlap delta_p: F = (4/3) E* sqrt(R_p) (delta - delta_p)^(3/2)
= F_m ((delta - delta_p) / u)^(3/2), with F_m the force at delta_m, the contact radius
a_m^2 = (2 F_m + F_y) / (2 pi p_y), R_p = 4 E* a_m^3 / (3 F_m) and
u = delta_m - delta_p = 3 F_m / (4 E* a_m). The plastic work, the area between the loading
and the unloading curve, depends on delta_m alone (``plastic_work``).
"""

from __future__ import annotations

import math

from numba import njit

from granchain.core.contact import hertz_normal_root

# the law ids (contact_laws.LAWS names them)
HERTZ = 0
THORNTON = 1

# columns of a contact's parameter row: Hertz A (elastic force A d^(3/2)), Tsuji gamma
# (damping gamma d^(1/4) d'), E*, R*, the limiting pressure p_y, and Thornton's derived
# delta_y, F_y and plastic stiffness pi p_y R* (a Hertz row leaves them 0)
(PARAM_HERTZ, PARAM_TSUJI, PARAM_MODULUS, PARAM_RADIUS, PARAM_YIELD_PRESSURE,
 PARAM_YIELD_OVERLAP, PARAM_YIELD_FORCE, PARAM_PLASTIC_STIFFNESS) = range(8)
LAW_PARAMS = 8
# columns of a contact's state row: the largest overlap so far (every law), and Thornton's
# unloading curve from it, kept so that a step off the loading line takes no square root:
# F_m, delta_p and u = delta_m - delta_p (0 until the contact yields)
STATE_MAX_OVERLAP, STATE_PEAK_FORCE, STATE_PLASTIC_OVERLAP, STATE_UNLOADING_SPAN = range(4)
LAW_STATE = 4


@njit(cache=True, inline="always")
def _thornton_unloading(p, d_max):
    """(F_m, delta_p, u = delta_m - delta_p) of the unloading curve from d_max > delta_y."""
    f_m = p[PARAM_YIELD_FORCE] + p[PARAM_PLASTIC_STIFFNESS] * (d_max - p[PARAM_YIELD_OVERLAP])
    a_m = math.sqrt((2.0 * f_m + p[PARAM_YIELD_FORCE]) / (2.0 * math.pi * p[PARAM_YIELD_PRESSURE]))
    u = 3.0 * f_m / (4.0 * p[PARAM_MODULUS] * a_m)
    return f_m, d_max - u, u


@njit(cache=True, inline="always")
def thornton_elastic(delta, state, p):
    """(elastic force, stiffness, stored energy) of Thornton's law at overlap ``delta`` >= 0,
    advancing the state row (the largest overlap and the unloading curve from it)."""
    d_y = p[PARAM_YIELD_OVERLAP]
    loading = delta >= state[STATE_MAX_OVERLAP]
    if loading:
        state[STATE_MAX_OVERLAP] = delta
    if state[STATE_MAX_OVERLAP] <= d_y:  # elastic so far: Hertz
        root = math.sqrt(delta)
        f_el = p[PARAM_HERTZ] * delta * root
        return f_el, 1.5 * p[PARAM_HERTZ] * root, 0.4 * delta * f_el
    if loading:  # on the plastic line; the stored part is the unloading curve's
        f_m, d_p, u = _thornton_unloading(p, delta)
        state[STATE_PEAK_FORCE] = f_m
        state[STATE_PLASTIC_OVERLAP] = d_p
        state[STATE_UNLOADING_SPAN] = u
        return f_m, p[PARAM_PLASTIC_STIFFNESS], 0.4 * f_m * u
    s = delta - state[STATE_PLASTIC_OVERLAP]
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    x = s / state[STATE_UNLOADING_SPAN]
    f_el = state[STATE_PEAK_FORCE] * x * math.sqrt(x)
    return f_el, 1.5 * f_el / s, 0.4 * f_el * s


@njit(cache=True, inline="always")
def plastic_work(law, p, state):
    """The energy a contact has dissipated by yielding: the area between its loading curve up
    to its largest overlap and the unloading curve from there (0 for Hertz, or below yield)."""
    if law != THORNTON:
        return 0.0
    d_max = state[STATE_MAX_OVERLAP]
    d_y = p[PARAM_YIELD_OVERLAP]
    if d_max <= d_y:
        return 0.0
    f_y = p[PARAM_YIELD_FORCE]
    x = d_max - d_y
    return (0.4 * f_y * d_y + f_y * x + 0.5 * p[PARAM_PLASTIC_STIFFNESS] * x * x
            - 0.4 * state[STATE_PEAK_FORCE] * state[STATE_UNLOADING_SPAN])


@njit(cache=True, inline="always")
def normal_force(law, p, state, delta, delta_dot):
    """(applied force, elastic force, stiffness, stored energy) of law ``law`` with parameter
    row ``p`` and state row ``state`` (advanced in place) at overlap ``delta`` >= 0 closing
    at ``delta_dot``. The applied force never pulls; ``applied - elastic`` is the damping
    force that acts."""
    if law == HERTZ:
        f, f_el, root = hertz_normal_root(delta, delta_dot, p[PARAM_HERTZ], p[PARAM_TSUJI])
        return f, f_el, 1.5 * p[PARAM_HERTZ] * root, 0.4 * p[PARAM_HERTZ] * delta * delta * root
    f_el, k, energy = thornton_elastic(delta, state, p)
    f = f_el + p[PARAM_TSUJI] * math.sqrt(math.sqrt(delta)) * delta_dot
    if f < 0.0:
        f = 0.0
    return f, f_el, k, energy


@njit(cache=True, inline="always")
def law_normal(laws, c, delta, ddot):
    """(applied, elastic) normal force of contact c of ``laws`` (structs.Chain1dLaws) at
    overlap ``delta`` > 0 closing at ``ddot``, its state advanced (the largest overlap kept
    for every law, as chain1d keeps it): the 2-D and 3-D kernels' pair and guide contacts."""
    fn, fel, _k, _e = normal_force(laws.law[c], laws.params[c], laws.state[c], delta, ddot)
    laws.state[c, STATE_MAX_OVERLAP] = max(laws.state[c, STATE_MAX_OVERLAP], delta)
    return fn, fel


@njit(cache=True, inline="always")
def stored_energy(laws, c, delta):
    """The elastic energy contact c of ``laws`` stores at overlap ``delta`` > 0, on a copy
    of its state row (an energy sample must not advance the law)."""
    row = laws.state[c].copy()
    return normal_force(laws.law[c], laws.params[c], row, delta, 0.0)[3]


@njit(cache=True, inline="always")
def plastic_total_of(laws, state):
    """The work of yielding summed over the contacts of ``laws`` (structs.Chain1dLaws) with
    the state rows ``state`` (laws.state, or a DOPRI5 kernel's copy of it)."""
    total = 0.0
    for c in range(state.shape[0]):
        total += plastic_work(laws.law[c], laws.params[c], state[c])
    return total


@njit(cache=True, inline="always")
def plastic_total(laws):
    """The work of yielding summed over the contacts of ``laws`` at their own state."""
    return plastic_total_of(laws, laws.state)
