"""The contact dissipation by contact type (docs/model.md section 6.3): the normal dashpots,
the tangential dashpots (with the springs' stiffness-change loss) and sliding, each split
over the contact types of assembly.CONTACT_TYPES (striker_bead, bead_bead,
bead_sensor, bead_guide).

The totals (DISSIPATED_*) are accumulated as before, untouched; the split is accumulated
beside them from the same per-contact terms, so it sums to the totals to rounding. Verlet
(dem2d): each contact books its terms in ``Dem2dWork.power`` after POWER_ENTRIES
(``book_by_contact``), the stepper integrates them as it does the totals
(``accumulate_by_contact``). DOPRI5 (dem2d): DOPRI5_SPLIT_STATES extra ODE states, kept out
of the error norm. chain1d: the per-contact dashpot work its kernels already keep.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.structs import (
    BY_CONTACT_NORMAL,
    BY_CONTACT_SLIDING,
    BY_CONTACT_TANGENTIAL,
    OVERLAP_BEAD_BEAD,
    OVERLAP_BEAD_GUIDE,
    OVERLAP_BEAD_SENSOR,
    OVERLAP_ENTRIES,
    OVERLAP_STRIKER_BEAD,
    POWER_SPLIT,
    SPLIT_NORMAL,
    SPLIT_PER_TYPE,
    SPLIT_SLIDING,
    SPLIT_STIFFNESS,
    SPLIT_TANGENTIAL,
    TANGENTIAL_SPRING,
    TANGENTIAL_STIFFNESS,
)

# where each contact type books its share in Dem2dWork.power
SPLIT_STRIKER_BEAD = POWER_SPLIT + OVERLAP_STRIKER_BEAD * SPLIT_PER_TYPE
SPLIT_BEAD_BEAD = POWER_SPLIT + OVERLAP_BEAD_BEAD * SPLIT_PER_TYPE
SPLIT_BEAD_SENSOR = POWER_SPLIT + OVERLAP_BEAD_SENSOR * SPLIT_PER_TYPE
SPLIT_BEAD_GUIDE = POWER_SPLIT + OVERLAP_BEAD_GUIDE * SPLIT_PER_TYPE


# --- dem2d, Verlet ---------------------------------------------------------------------------

@njit(cache=True, inline="always")
def book_by_contact(pw, split, normal_power, damp_power, sliding_loss, stiffness_loss):
    """One contact's dashpot powers and step losses, booked for its type at ``split``."""
    pw[split + SPLIT_NORMAL] += normal_power
    pw[split + SPLIT_TANGENTIAL] -= damp_power
    pw[split + SPLIT_SLIDING] += sliding_loss
    pw[split + SPLIT_STIFFNESS] += stiffness_loss


@njit(cache=True, inline="always")
def accumulate_by_contact(diss, p_old, pw, half):
    """One Verlet step of the split, as the stepper's totals: the dashpots' trapezoid from
    the powers ``p_old`` at the step's start (then updated) to ``pw``'s, the step's losses;
    ``diss`` uses the same entries as ``pw``."""
    for t in range(OVERLAP_ENTRIES):
        b = POWER_SPLIT + t * SPLIT_PER_TYPE
        diss[b + SPLIT_NORMAL] += half * (p_old[b + SPLIT_NORMAL] + pw[b + SPLIT_NORMAL])
        diss[b + SPLIT_TANGENTIAL] += half * (p_old[b + SPLIT_TANGENTIAL]
                                              + pw[b + SPLIT_TANGENTIAL])
        diss[b + SPLIT_TANGENTIAL] += pw[b + SPLIT_STIFFNESS]
        diss[b + SPLIT_SLIDING] += pw[b + SPLIT_SLIDING]
        p_old[b + SPLIT_NORMAL] = pw[b + SPLIT_NORMAL]
        p_old[b + SPLIT_TANGENTIAL] = pw[b + SPLIT_TANGENTIAL]


@njit(cache=True, inline="always")
def record_by_contact(out, diss):
    """``out`` (DISSIPATION_CHANNELS x contact types) from the accumulated split."""
    for t in range(OVERLAP_ENTRIES):
        b = POWER_SPLIT + t * SPLIT_PER_TYPE
        out[BY_CONTACT_NORMAL, t] = diss[b + SPLIT_NORMAL]
        out[BY_CONTACT_TANGENTIAL, t] = diss[b + SPLIT_TANGENTIAL]
        out[BY_CONTACT_SLIDING, t] = diss[b + SPLIT_SLIDING]


# --- dem2d, DOPRI5: per type the work of the normal and tangential dashpots, the work put
# into the tangential springs W and their stiffness-change loss S, as the totals' states ------

DOPRI5_NORMAL, DOPRI5_TANGENTIAL, DOPRI5_SPRINGS, DOPRI5_STIFFNESS = range(4)
DOPRI5_PER_TYPE = 4
DOPRI5_SPLIT_STATES = OVERLAP_ENTRIES * DOPRI5_PER_TYPE


@njit(cache=True, inline="always")
def pair_type(k, n_pairs):
    """The contact type of contact row k of n_pairs (striker, bead-bead..., sensor)."""
    if k == 0:
        return OVERLAP_STRIKER_BEAD
    return OVERLAP_BEAD_SENSOR if k == n_pairs - 1 else OVERLAP_BEAD_BEAD


@njit(cache=True, inline="always")
def dashpot_rates_by_contact(dy, o_s, pw):
    """The split states' rates from the dashpots (and clear the springs' for
    ``add_spring_rates``)."""
    for t in range(OVERLAP_ENTRIES):
        o = o_s + t * DOPRI5_PER_TYPE
        b = POWER_SPLIT + t * SPLIT_PER_TYPE
        dy[o + DOPRI5_NORMAL] = pw[b + SPLIT_NORMAL]
        dy[o + DOPRI5_TANGENTIAL] = pw[b + SPLIT_TANGENTIAL]
        dy[o + DOPRI5_SPRINGS] = 0.0
        dy[o + DOPRI5_STIFFNESS] = 0.0


@njit(cache=True, inline="always")
def add_spring_rates(dy, o_s, t, w, s):
    """A tangential spring's power in ``w`` and stiffness loss ``s``, for type t."""
    dy[o_s + t * DOPRI5_PER_TYPE + DOPRI5_SPRINGS] += w
    dy[o_s + t * DOPRI5_PER_TYPE + DOPRI5_STIFFNESS] += s


@njit(cache=True, inline="always")
def _stored(tan, k):
    if tan[k, TANGENTIAL_STIFFNESS] <= 0.0:
        return 0.0
    return 0.5 * tan[k, TANGENTIAL_SPRING] * tan[k, TANGENTIAL_SPRING] / tan[k,
                                                                          TANGENTIAL_STIFFNESS]


@njit(cache=True)
def record_by_contact_states(out, y, o_s, tan_pairs, tan_guides):
    """``out`` from the split states at ``y``: sliding = W - stored - S per type, as the
    totals (the springs' stored energy of each type's contacts at this state)."""
    stored = np.zeros(OVERLAP_ENTRIES)
    n_pairs = tan_pairs.shape[0]
    for k in range(n_pairs):
        stored[pair_type(k, n_pairs)] += _stored(tan_pairs, k)
    for k in range(tan_guides.shape[0]):
        stored[OVERLAP_BEAD_GUIDE] += _stored(tan_guides, k)
    for t in range(OVERLAP_ENTRIES):
        o = o_s + t * DOPRI5_PER_TYPE
        out[BY_CONTACT_NORMAL, t] = y[o + DOPRI5_NORMAL]
        out[BY_CONTACT_TANGENTIAL, t] = y[o + DOPRI5_TANGENTIAL] + y[o + DOPRI5_STIFFNESS]
        out[BY_CONTACT_SLIDING, t] = y[o + DOPRI5_SPRINGS] - stored[t] - y[o + DOPRI5_STIFFNESS]


# --- chain1d: contact c's dashpot work, c = 0 the striker, N the sensor --------------------

@njit(cache=True)
def chain1d_by_contact(dissipated, out):
    """``out`` (contact types) from the per-contact dashpot work ``dissipated``; NaN where the
    chain has no contact of the type (bead_bead of one bead, bead_guide)."""
    nb = dissipated.shape[0]
    bead_bead = math.nan if nb < 3 else 0.0
    for c in range(1, nb - 1):
        bead_bead += dissipated[c]
    out[OVERLAP_STRIKER_BEAD] = dissipated[0]
    out[OVERLAP_BEAD_BEAD] = bead_bead
    out[OVERLAP_BEAD_SENSOR] = dissipated[nb - 1]
    out[OVERLAP_BEAD_GUIDE] = math.nan
