"""Named kernel interfaces: the NamedTuples the kernels take instead of long positional lists,
and the column indices of the arrays they pack, defined once for producers and readers.

numba passes a NamedTuple of arrays and numbers by value (its fields are unboxed once per
call, not per step); a kernel reads the fields by name at its top. One section per model
level.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# =========================================================================================
# chain1d (core/chain1d.py): bodies 0..N on one axis, 0 the striker, 1..N the beads top to
# bottom; contacts 0..N, contact c between body c and body c + 1 (N: last bead on the sensor)
# =========================================================================================


class Chain1d(NamedTuple):
    """What the chain is: its bodies, its contacts, and the gravity they fall in (gravity
    is physics, not a numerical setting: it sets the weights and the static preload)."""

    mass: np.ndarray  # (N + 1,) body masses
    contact_length: np.ndarray  # (N + 1,) L_c: the radii that meet at contact c (a face: 0)
    hertz_coef: np.ndarray  # (N + 1,) Hertz A_c: elastic force A d^(3/2)
    tsuji_coef: np.ndarray  # (N + 1,) Tsuji gamma_c / d^(1/4): damping force gamma d'
    gravity: float


class Chain1dState(NamedTuple):
    """Where the bodies are and how fast they move; the kernels advance it in place."""

    height: np.ndarray  # (N + 1,) striker face height, then bead centre heights
    velocity: np.ndarray  # (N + 1,) upward velocities


class Chain1dFixedSteps(NamedTuple):
    """A fixed-step run (Verlet, Takahashi-Imada) and its stability guard."""

    dt: float
    n_steps: int
    sample_every: int  # steps between samples; the first sample is the initial state
    energy_scale: float  # the impact energy
    energy_tolerance: float  # the guard stops a run whose balance drifts by more (x scale)


class Chain1dAdaptiveSteps(NamedTuple):
    """An adaptive DOPRI5 run, sampled from its dense output, and its stability guard."""

    sample_interval: float
    n_samples: int
    rtol: float
    atol: float
    first_step: float
    energy_scale: float
    energy_tolerance: float


class Chain1dSamples(NamedTuple):
    """The kernels' output, one row per sample."""

    contact_force: np.ndarray  # (n_samples, N + 1): column c is contact c
    energy: np.ndarray  # (n_samples, 4): CHAIN1D_ENERGY_COLUMNS


# columns of Chain1dSamples.energy (the gravitational energy is sum m g z, not relative to
# its start) and of Chain1dSamples.contact_force, for the kernels and their readers alike
CHAIN1D_ENERGY_COLUMNS = ("kinetic", "contact", "gravity", "dissipated")
CHAIN1D_KINETIC_ENERGY = 0
CHAIN1D_CONTACT_ENERGY = 1
CHAIN1D_GRAVITY_ENERGY = 2
CHAIN1D_DISSIPATED_ENERGY = 3
CHAIN1D_STRIKER_CONTACT = 0
CHAIN1D_SENSOR_CONTACT = -1  # the last contact


def chain1d_samples(n_samples: int, n_contacts: int) -> Chain1dSamples:
    """Output arrays for ``n_samples`` samples (every row is written by a run that returns
    STATUS_OK)."""
    return Chain1dSamples(np.empty((n_samples, n_contacts)),
                          np.empty((n_samples, len(CHAIN1D_ENERGY_COLUMNS))))
