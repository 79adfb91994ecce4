"""Status codes every kernel returns, and the stability guard that sets two of them."""

from __future__ import annotations

import math

from numba import njit

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_ENERGY_GROWTH = 2
STATUS_WALL_TIME = 3
# dem3d-fe: a bead passed between the two tubes of a side (core.tube_contact.holder_crossing)
STATUS_LEFT_HOLDER = 4


@njit(cache=True, inline="always")
def energy_guard(total, e0, allowed):
    """The stability guard's verdict on a sample's total energy: STATUS_NONFINITE,
    STATUS_ENERGY_GROWTH (drift from e0 beyond ``allowed``) or STATUS_OK."""
    if not math.isfinite(total):
        return STATUS_NONFINITE
    if abs(total - e0) > allowed:
        return STATUS_ENERGY_GROWTH
    return STATUS_OK


def status_text(status: int, energy_tolerance: float) -> str:
    """What a failed kernel's status means, for the failure message of any level."""
    if status == STATUS_NONFINITE:
        return "a non-finite value appeared"
    if status == STATUS_ENERGY_GROWTH:
        return (f"the energy balance drifted by more than {energy_tolerance:g} of the impact "
                "energy")
    if status == STATUS_LEFT_HOLDER:
        return "a bead left the holder between the two tubes of a side"
    return "it stopped"
