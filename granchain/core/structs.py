"""Named kernel interfaces: the NamedTuples the kernels take instead of long positional lists,
and the column indices of the arrays they pack, defined once for producers and readers (the
history arrays' columns numbered from the histories' declaration, core/history_table.py).

numba passes a NamedTuple of arrays and numbers by value (its fields are unboxed once per
call, not per step); a kernel reads the fields by name at its top. One section per model
level.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from granchain.core.history_table import CONTACT_TYPES, HISTORIES, layout
from granchain.core.normal_law import HERTZ, LAW_PARAMS, LAW_STATE, PARAM_HERTZ, PARAM_TSUJI

# The columns of the kernels' packed history arrays and their widths, numbered from the one
# declaration of the histories (core/history_table.py, ``layout``): FAST_* and FAST_ENTRIES;
# SLOW_DEFLECTION, SLOW_ENERGY + ENERGY_*, SLOW_DISSIPATED + DISSIPATED_* and SLOW_ENTRIES
# (ENERGY_ENTRIES, DISSIPATED_ENTRIES: the energy and dissipation vectors copied in);
# CHAIN1D_*_ENERGY and CHAIN1D_ENERGY_ENTRIES; EXTREMA_* and EXTREMA_ENTRIES. Module ints
# like every constant here (numba freezes them at compile time); a history declared with a
# new constant gets it here, the kernel's write is its one other edit.
_COLUMN_CONSTANTS, _ = layout(HISTORIES)
globals().update(_COLUMN_CONSTANTS)
# the widths this module allocates with (the same ints, named for the linter)
EXTREMA_ENTRIES, CHAIN1D_ENERGY_ENTRIES, FAST_ENTRIES, SLOW_ENTRIES = (
    _COLUMN_CONSTANTS[name] for name in ("EXTREMA_ENTRIES", "CHAIN1D_ENERGY_ENTRIES",
                                         "FAST_ENTRIES", "SLOW_ENTRIES"))

# =========================================================================================
# what every level's kernels find over every step (not only at the samples)
# =========================================================================================

# entries of an extrema vector (Chain1dSamples.extrema, Dem2dHistories.extrema), EXTREMA_*
# (above), stored as the histories step_peak_force, step_peak_time and step_max_deflection:
# the largest sensor force and its time, the largest |guide deflection| (0 without a
# deflection history

# entries of a max-overlap vector (the largest overlap of each contact type over the run,
# NaN for a type the chain does not have), in the order of CONTACT_TYPES (declared
# with the max_overlap history, core/history_table.py)
OVERLAP_STRIKER_BEAD, OVERLAP_BEAD_BEAD, OVERLAP_BEAD_SENSOR, OVERLAP_BEAD_GUIDE = range(4)
OVERLAP_ENTRIES = len(CONTACT_TYPES)


# entries of a sensor cap state (core/sensor.py): displacement from the unloaded position (up
# positive, so a loaded cap has a negative one) and velocity
CAP_DISPLACEMENT, CAP_VELOCITY = range(2)
CAP_ENTRIES = 2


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
    # the sensor face on a spring (core/sensor.py): its stiffness k_s and cap mass m_c;
    # 0, 0: a rigid, fixed face
    sensor_stiffness: float = 0.0
    sensor_cap_mass: float = 0.0
    # a steady force on bead 1 (body 1) towards the far end, held through the run (the
    # precompression); 0: none
    precompression: float = 0.0
    # False: every tsuji_coef is 0 (no damping), and the contact loop skips its square root
    damped: bool = True


class Chain1dState(NamedTuple):
    """Where the bodies are and how fast they move; the kernels advance it in place."""

    height: np.ndarray  # (N + 1,) striker face height, then bead centre heights
    velocity: np.ndarray  # (N + 1,) upward velocities
    # (CAP_ENTRIES,): the sensor cap's displacement from its unloaded position and velocity
    # (core/sensor.py); a rigid sensor never reads or writes it
    cap: np.ndarray = np.zeros(2)


class Chain1dLaws(NamedTuple):
    """The contacts' normal laws (core/normal_law.py), for a chain whose laws are not all
    Hertz; the kernels take None for an all-Hertz chain (and compile their Hertz loop alone).
    Contacts 0..N in chain order: striker / bead 1, bead i / bead i + 1, bead N / sensor,
    the chain1d contacts and the 2-D levels' pair contacts alike (core/dem2d.py)."""

    law: np.ndarray  # (N + 1,) int64 law ids
    params: np.ndarray  # (N + 1, normal_law.LAW_PARAMS) parameter rows
    # (N + 1, normal_law.LAW_STATE): the law states, advanced in place (DOPRI5: the rows
    # committed at its accepted steps, contact_laws.STAGE_COPY)
    state: np.ndarray
    # (n_samples,): the work of yielding at each sample (normal_law.plastic_work, summed over
    # the contacts); here, not in Chain1dSamples, so that an all-Hertz run's structures are
    # those of before the law interface (chain1d's DOPRI5 step was 8.6 % slower with it there)
    dissipated_plastic: np.ndarray = np.zeros(0)


def chain_laws_state(rows: tuple[np.ndarray, np.ndarray] | None) -> Chain1dLaws | None:
    """Chain1dLaws with a zero state from (law ids, parameter rows) of contacts 0..N
    (models.base.chain_laws); None (an all-Hertz chain) stays None."""
    if rows is None:
        return None
    return Chain1dLaws(law=rows[0], params=rows[1], state=np.zeros((rows[0].shape[0], LAW_STATE)))


def hertz_laws_state(hertz: np.ndarray, tsuji: np.ndarray) -> Chain1dLaws:
    """Chain1dLaws whose every row is Hertz's with these coefficients (A and gamma per
    contact) and a zero state: the law path's twin of a kernel's Hertz calls, bit for bit
    (tests/core/test_dem3d_thornton.py::test_hertz_rows_through_the_laws_are_the_hertz_kernel_bit_for_bit).
    dem3d-fe passes it for its all-Hertz role beside a role with laws, so that its kernel has
    one law variant to compile, not three."""
    n = hertz.shape[0]
    params = np.zeros((n, LAW_PARAMS))
    params[:, PARAM_HERTZ] = hertz
    params[:, PARAM_TSUJI] = tsuji
    return Chain1dLaws(np.full(n, HERTZ, dtype=np.int64), params, np.zeros((n, LAW_STATE)))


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
    """The kernels' output: one row per sample, and the extrema over every step."""

    contact_force: np.ndarray  # (n_samples, N + 1): column c is contact c
    energy: np.ndarray  # (n_samples, CHAIN1D_ENERGY_ENTRIES): CHAIN1D_*_ENERGY
    extrema: np.ndarray  # (EXTREMA_ENTRIES,)
    max_overlap: np.ndarray  # (OVERLAP_ENTRIES,)
    # (OVERLAP_ENTRIES,): the dashpots' work by contact type at the last sample (NaN: none)
    dissipated_by_contact: np.ndarray
    # (n_samples,): what the transducer reads, k_s x the cap's compression (sensor on only)
    sensor_signal: np.ndarray


class Chain1dStates(NamedTuple):
    """The state histories (solver.state_sample_rate): row k the state at sample k x
    ``every`` (the first the initial state); beads 1..N, contacts 0..N."""

    every: int  # samples (rows of Chain1dSamples) between two state rows
    bead_position: np.ndarray  # (n_state, N): the height z
    bead_velocity: np.ndarray  # (n_state, N)
    contact_normal_force: np.ndarray  # (n_state, N + 1)


def chain1d_states(every: int, n_state: int, bead_count: int) -> Chain1dStates:
    """Output arrays of ``n_state`` state rows (every row written by a run that returns
    STATUS_OK)."""
    return Chain1dStates(every, np.empty((n_state, bead_count)),
                         np.empty((n_state, bead_count)), np.empty((n_state, bead_count + 1)))


# Chain1dSamples.energy's columns are CHAIN1D_*_ENERGY (above; the gravitational energy is
# sum m g z, not relative to its start)


def chain1d_samples(n_samples: int, n_contacts: int) -> Chain1dSamples:
    """Output arrays for ``n_samples`` samples (every row is written by a run that returns
    STATUS_OK)."""
    return Chain1dSamples(np.empty((n_samples, n_contacts)),
                          np.empty((n_samples, CHAIN1D_ENERGY_ENTRIES)),
                          np.zeros(EXTREMA_ENTRIES), np.zeros(OVERLAP_ENTRIES),
                          np.zeros(OVERLAP_ENTRIES), np.zeros(n_samples))


# =========================================================================================
# dem2d / dem-fe (core/dem2d.py, core/dem2d_dopri5.py): beads 0..nb-1 top to bottom, with
# spin, a flat striker above bead 0, a flat sensor below bead nb-1 and one or more guides of
# frame elements (core/beam.py). Contact c = 0 is striker / bead 0, c = 1..nb-1 joins bead
# c-1 and bead c, c = nb is bead nb-1 / sensor; bead-guide pair k = i * n_guides + g.
# =========================================================================================


class Dem2dBodies(NamedTuple):
    """The beads (per bead, 0..nb-1 from the striker end) and the striker, and the gravity
    they fall in."""

    # (nb, BEAD_COLUMNS): one array, not five (each array in the struct costs the step a
    # reference count pair per call)
    beads: np.ndarray
    striker_mass: float
    gravity: float  # along the chain (-y); the striker, guided, feels this part alone
    # the sensor face on a spring (core/sensor.py): its stiffness k_s and cap mass m_c;
    # 0, 0: a rigid, fixed face
    sensor_stiffness: float = 0.0
    sensor_cap_mass: float = 0.0
    # gravity across the chain in the bending plane, on the beads, towards -x (an inclined
    # chain); 0: a vertical chain
    gravity_lateral: float = 0.0
    # a steady force on bead 0 towards the far end (-y), held through the run (the
    # precompression); 0: none
    precompression: float = 0.0


# columns of Dem2dContacts.pairs (one row per contact c) and entries of Dem2dContacts.guide
# (one row per bead: its law on either guide): Hertz A, Tsuji gamma_n, Mindlin k (K = k sqrt(d)),
# tangential damping gamma_t, Coulomb mu; the guide's radius and its longest element
PAIR_HERTZ, PAIR_TSUJI, PAIR_MINDLIN, PAIR_TANGENTIAL_DAMPING, PAIR_FRICTION = range(5)
PAIR_COLUMNS = 5
(GUIDE_HERTZ, GUIDE_TSUJI, GUIDE_MINDLIN, GUIDE_TANGENTIAL_DAMPING, GUIDE_FRICTION,
 GUIDE_RADIUS, GUIDE_LONGEST_ELEMENT) = range(7)
# cos(theta) of the tube holder (docs/model.md section 15): the in-plane reach (R + R_G) cos
# and the in-plane lever arms R cos, R_G cos of the tangential force (1: one tube per side)
GUIDE_TUBE_COS = 7
GUIDE_ENTRIES = 8


class Dem2dContacts(NamedTuple):
    """The contact laws' constants (core/contact.py)."""

    pairs: np.ndarray  # (nb + 1, PAIR_COLUMNS): striker, bead-bead and sensor contacts
    guide: np.ndarray  # (nb, GUIDE_ENTRIES): bead i's pairs with the guides


def guide_contact_law(hertz: float, tsuji: float, mindlin: float, tangential_damping: float,
                      friction: float, radius: float, longest_element: float,
                      tube_cos: float = 1.0) -> np.ndarray:
    """Dem2dContacts.guide (the coefficients already summed over a side's tubes)."""
    law = np.zeros(GUIDE_ENTRIES)
    law[GUIDE_HERTZ] = hertz
    law[GUIDE_TSUJI] = tsuji
    law[GUIDE_MINDLIN] = mindlin
    law[GUIDE_TANGENTIAL_DAMPING] = tangential_damping
    law[GUIDE_FRICTION] = friction
    law[GUIDE_RADIUS] = radius
    law[GUIDE_LONGEST_ELEMENT] = longest_element
    law[GUIDE_TUBE_COS] = tube_cos
    return law


# columns of Dem2dBodies.beads: radius, mass, moment of inertia about the centre, and the
# inverses of mass and inertia (computed once: 1 / m per bead, as the scalar was)
BEAD_RADIUS, BEAD_MASS, BEAD_INERTIA, BEAD_INVERSE_MASS, BEAD_INVERSE_INERTIA = range(5)
BEAD_COLUMNS = 5


def dem2d_bodies(radius: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
                 striker_mass: float, gravity: float, gravity_lateral: float = 0.0,
                 precompression: float = 0.0) -> Dem2dBodies:
    """Dem2dBodies of per-bead values (beads from the striker end), inverses computed once."""
    radius, mass, inertia = (np.asarray(a, dtype=np.float64) for a in (radius, mass, inertia))
    beads = np.empty((radius.shape[0], BEAD_COLUMNS))
    beads[:, BEAD_RADIUS] = radius
    beads[:, BEAD_MASS] = mass
    beads[:, BEAD_INERTIA] = inertia
    beads[:, BEAD_INVERSE_MASS] = 1.0 / mass
    beads[:, BEAD_INVERSE_INERTIA] = 1.0 / inertia
    return Dem2dBodies(beads=beads, striker_mass=float(striker_mass), gravity=float(gravity),
                       gravity_lateral=float(gravity_lateral),
                       precompression=float(precompression))


# entries of Dem2dGuides.damping: Rayleigh alpha (of M) and beta (of K), and a viscous drag
# on the beads (per unit mass; a relaxation, not physics)
RAYLEIGH_MASS, RAYLEIGH_STIFFNESS, BEAD_DRAG = range(3)
DAMPING_ENTRIES = 3


def guide_damping(rayleigh_mass: float, rayleigh_stiffness: float,
                  bead_drag: float = 0.0) -> np.ndarray:
    """Dem2dGuides.damping."""
    damping = np.zeros(DAMPING_ENTRIES)
    damping[RAYLEIGH_MASS] = rayleigh_mass
    damping[RAYLEIGH_STIFFNESS] = rayleigh_stiffness
    damping[BEAD_DRAG] = bead_drag
    return damping


class Dem2dGuides(NamedTuple):
    """The guides' FE model (``beam.Frame``) as the kernels use it: element by element, and
    the guide mass as a diagonal (lumped) or element matrices and a banded factor
    (consistent); nothing of size n_dof^2."""

    elem_nodes: np.ndarray  # (n_el, 2) int
    elem: np.ndarray  # (n_el, beam.N_ELEM_COLS)
    element_stiffness: np.ndarray  # (n_el, 6, 6) nodal-frame DOF
    element_mass: np.ndarray  # (n_el, 6, 6) nodal-frame DOF
    guide_elems: np.ndarray  # (n_guides, 2) int: element range [first, last) of each guide
    mass_diagonal: np.ndarray  # (n_dof,) of M
    inverse_mass_diagonal: np.ndarray  # (n_dof,) of M^-1 if lumped; 0 marks a fixed DOF
    mass_cholesky: np.ndarray  # banded factor of M (consistent mass; unused if lumped)
    damping: np.ndarray  # (DAMPING_ENTRIES,)
    # (n_arms, prony.ARM_COLUMNS): the Maxwell arms of viscoelastic guides (FLAG_VISCOELASTIC)
    arms: np.ndarray = np.zeros((0, 3))
    # the top plate's table (core.top_plate; empty: no plate, the guides' ends as fixed)
    top_plate: np.ndarray = np.zeros(0)
    # the top sliders' table (core.top_plate; empty: none)
    top_slider: np.ndarray = np.zeros(0)


# entries of Dem2dModel.flags (int, 0 or 1)
FLAG_BEAM, FLAG_INCREMENTAL, FLAG_FRICTION, FLAG_LUMPED, FLAG_RAYLEIGH = range(5)
FLAG_VISCOELASTIC = 5  # the guides' Maxwell arms (core/prony.py)
FLAG_ENTRIES = 6


def dem2d_flags(beam: bool, incremental: bool, friction: bool, lumped: bool,
                rayleigh: bool, viscoelastic: bool = False) -> np.ndarray:
    """Dem2dModel.flags."""
    flags = np.zeros(FLAG_ENTRIES, dtype=np.int64)
    flags[FLAG_BEAM] = beam
    flags[FLAG_INCREMENTAL] = incremental
    flags[FLAG_FRICTION] = friction
    flags[FLAG_LUMPED] = lumped
    flags[FLAG_RAYLEIGH] = rayleigh
    flags[FLAG_VISCOELASTIC] = viscoelastic
    return flags


class Dem2dModel(NamedTuple):
    """Everything constant in a run: the bodies, the contact laws, the guides and which
    parts of the model are on (``flags``: the guides integrated (else rigid), the
    incremental tangential form (else total), friction, lumped guide mass, Rayleigh)."""

    bodies: Dem2dBodies
    contacts: Dem2dContacts
    guides: Dem2dGuides
    flags: np.ndarray  # (FLAG_ENTRIES,) int64


# columns of a tangential history (one row per contact): the displacement xi, the spring
# force, the stiffness K, and the rates xi' and K'/K the DOPRI5 driver reads
(TANGENTIAL_XI, TANGENTIAL_SPRING, TANGENTIAL_STIFFNESS, TANGENTIAL_RATE,
 TANGENTIAL_STIFFNESS_RATE) = range(5)
TANGENTIAL_COLUMNS = 5
# columns of Dem2dState.guide_search: row k (a bead-guide pair) = (xi of its closest point,
# the travel at which an open pair is looked at again); the last row's SEARCH_XI column
# holds the travel so far (SEARCH_TRAVEL)
SEARCH_XI, SEARCH_REVISIT = range(2)
SEARCH_TRAVEL = SEARCH_XI


class Dem2dState(NamedTuple):
    """What the kernels advance in place. Bead-guide search state: ``guide_element[i, g]``
    the element of bead i's closest point on guide g, ``guide_search`` its parameter and
    when an open pair is looked at again."""

    pos: np.ndarray  # (nb, 2) bead centres
    vel: np.ndarray  # (nb, 2)
    spin: np.ndarray  # (nb,) counter-clockwise
    striker: np.ndarray  # (2,) face height, vertical velocity
    guide_dof: np.ndarray  # (n_dof,) nodal-frame displacements u
    guide_vel: np.ndarray  # (n_dof,)
    tan_pairs: np.ndarray  # (nb + 1, TANGENTIAL_COLUMNS) per contact c
    tan_guides: np.ndarray  # (nb * n_guides, TANGENTIAL_COLUMNS) per bead-guide pair
    guide_element: np.ndarray  # (nb, n_guides) int
    guide_search: np.ndarray  # (nb * n_guides + 1, 2)
    # (CAP_ENTRIES,): the sensor cap's displacement and velocity (core/sensor.py); a rigid
    # sensor never reads or writes it
    sensor_cap: np.ndarray = np.zeros(2)
    # (n_el, prony.VISCO_PER_ARM * n_arms): the Maxwell arms' internal forces (FLAG_VISCOELASTIC)
    visco: np.ndarray = np.zeros((0, 0))


class Dem2dVelocities(NamedTuple):
    """Velocities alone: those that advance the tangential springs over a step."""

    vel: np.ndarray  # (nb, 2)
    spin: np.ndarray  # (nb,)
    guide_vel: np.ndarray  # (n_dof,)


# entries of Dem2dWork.power: the powers of the normal and tangential dashpots and of the
# structural damping (Rayleigh, bead drag); the step's sliding and tangential-stiffness
# losses (energies, not powers)
POWER_NORMAL, POWER_TANGENTIAL, POWER_STRUCTURAL, LOSS_SLIDING, LOSS_STIFFNESS = range(5)
LOSS_TOP_SLIDER = 5  # the step's top-slider loss (core.top_plate.slider_forces)
POWER_ENTRIES = 6


class Dem2dWork(NamedTuple):
    """What ``dem2d_forces`` writes (and its scratch)."""

    bead_force: np.ndarray  # (nb, 2), gravity included
    bead_torque: np.ndarray  # (nb,)
    guide_force: np.ndarray  # (n_dof,) nodal forces (zero for rigid guides)
    normal_force: np.ndarray  # (nb + 1,) per contact c
    max_overlap: np.ndarray  # (OVERLAP_ENTRIES,) the largest overlap of each contact type
    power: np.ndarray  # (POWER_ALL_ENTRIES,): POWER_*, then by contact type (SPLIT_*)
    local_dof: np.ndarray  # (6,) scratch: an element's local DOF
    local_rate: np.ndarray  # (6,) scratch: their rates
    # (nb + 1,) per contact c: f_t on its bead i (core.dem2d._pair_contact) along
    # t = (-n_y, n_x), n the unit normal from the other body to i; i is bead c - 1 (0-based;
    # contact 0: bead 0), the one nearer the striker (docs/store.md)
    tangential_force: np.ndarray
    # beam.element_lanes(guides.elem, guides.elem_nodes): the guides' element table as
    # structure of arrays, and the scratch of the vectorised K u (beam.internal_force_lanes).
    # The last field of the last struct dem2d_forces takes, not a Dem2dGuides field: there
    # it moved every argument after it, and the step measured no faster than before
    # (docs/performance.md "The guides' internal force vectorised across elements")
    guide_lanes: np.ndarray


# entries of an energy vector (``dem2d_energy``), ENERGY_* (above): kinetic (beads, striker,
# guides), contact (Hertz and tangential springs), guide strain, gravity (zero at y = 0)
# entries of Dem2dHistories.monitor: the DOF whose global x displacement is the guide
# deflection (its axial DOF; < 0: none) and cos, sin of that node's frame angle
MONITOR_DOF, MONITOR_COS, MONITOR_SIN = range(3)
MONITOR_ENTRIES = 3


def dem2d_monitor(dof: int, frame_angle: float) -> np.ndarray:
    """Dem2dHistories.monitor: ``dof`` the node's axial DOF (< 0: no deflection history),
    ``frame_angle`` its nodal frame's angle."""
    monitor = np.zeros(MONITOR_ENTRIES)
    monitor[MONITOR_DOF] = dof
    monitor[MONITOR_COS] = math.cos(frame_angle)
    monitor[MONITOR_SIN] = math.sin(frame_angle)
    return monitor
# the fast history's columns are FAST_* (FAST_SIGNAL, written with the sensor on; the forces
# are ``contact_force``),
# the slow one's SLOW_DEFLECTION, the energies (ENERGY_* from SLOW_ENERGY) and the dissipated
# energies (DISSIPATED_* from SLOW_DISSIPATED), all numbered from the declaration (above)


class Dem2dHistories(NamedTuple):
    """The kernels' output: one row per sample, the first the initial state, and the
    extrema over every step."""

    fast: np.ndarray  # (n_fast, FAST_ENTRIES)
    slow: np.ndarray  # (n_slow, SLOW_ENTRIES)
    monitor: np.ndarray  # (MONITOR_ENTRIES,): which DOF the deflection is
    extrema: np.ndarray  # (EXTREMA_ENTRIES,)
    max_overlap: np.ndarray  # (OVERLAP_ENTRIES,)
    # (DISSIPATION_CHANNELS, OVERLAP_ENTRIES): at the last slow sample
    dissipated_by_contact: np.ndarray
    # (n_fast, nb + 1): every contact's normal force (Dem2dWork.normal_force, c = 0 the
    # striker .. nb the sensor) at every fast sample, as chain1d's contact_force: the
    # histories contact_forces, sensor_force (c = nb) and striker_force (c = 0) and the
    # probes' probe_force are read from it
    contact_force: np.ndarray
    # (n_slow,): the work of yielding (normal_law.plastic_total) at each slow sample;
    # written with laws only (integrate_dem2d's ``laws``)
    dissipated_plastic: np.ndarray


def dem2d_histories(n_fast: int, n_slow: int, monitor: np.ndarray,
                    contacts: int = 0) -> Dem2dHistories:
    """Output arrays of ``n_fast`` fast and ``n_slow`` slow rows; ``contacts`` the chain's
    nb + 1 contacts whose forces each fast row records (0: none, a kernel test that reads
    no force history)."""
    return Dem2dHistories(np.zeros((n_fast, FAST_ENTRIES)),
                          np.zeros((n_slow, SLOW_ENTRIES)), monitor,
                          np.zeros(EXTREMA_ENTRIES), np.zeros(OVERLAP_ENTRIES),
                          np.zeros((len(DISSIPATION_CHANNELS), OVERLAP_ENTRIES)),
                          np.zeros((n_fast, contacts)), np.zeros(n_slow))


class Dem2dStates(NamedTuple):
    """The state histories (solver.state_sample_rate): row k the state at fast sample k x
    ``every``, the first the initial state; beads 0..nb-1, contacts 0..nb, each guide's
    nodes bottom to top."""

    every: int
    bead_position: np.ndarray  # (n_state, nb, 2)
    bead_velocity: np.ndarray  # (n_state, nb, 2)
    bead_spin: np.ndarray  # (n_state, nb)
    contact_normal_force: np.ndarray  # (n_state, nb + 1)
    contact_tangential_force: np.ndarray  # (n_state, nb + 1): Dem2dWork.tangential_force
    # (n_state, n_guides, nodes, 2): each node's displacement from the frame's reference
    # line in x and y (its nodal-frame DOF u_axial, u_lateral turned by the node's angle:
    # the guide deflection's own formula); (n_state, 0, 0, 2) for rigid guides
    guide_displacement: np.ndarray
    # (n_guides, nodes, 2): cos, sin of each recorded node's frame angle (beam.Frame)
    guide_axes: np.ndarray


def dem2d_states(every: int, n_state: int, bead_count: int,
                 guide_axes: np.ndarray | None = None) -> Dem2dStates:
    """Output arrays of ``n_state`` state rows; ``guide_axes`` (n_guides, nodes, 2): the
    guides' nodes to record (None: none)."""
    axes = np.zeros((0, 0, 2)) if guide_axes is None else np.ascontiguousarray(guide_axes)
    return Dem2dStates(every, np.zeros((n_state, bead_count, 2)),
                       np.zeros((n_state, bead_count, 2)), np.zeros((n_state, bead_count)),
                       np.zeros((n_state, bead_count + 1)), np.zeros((n_state, bead_count + 1)),
                       np.zeros((n_state, *axes.shape)), axes)


class Dem2dVerletRun(NamedTuple):
    """A velocity-Verlet run and its stability guard (checked at every slow sample)."""

    dt: float
    n_steps: int
    fast_every: int  # steps between fast samples (while rows remain)
    slow_every: int  # steps between slow samples
    energy_scale: float  # the impact energy
    energy_tolerance: float  # the guard stops a run whose balance drifts by more (x scale)
    # at this step (a slow sample's, after the last fast one) the step grows to
    # slow_multiple x dt and the slow stride shrinks by as much
    switch_step: int = 1 << 62
    slow_multiple: int = 1


class Dem2dDopri5Run(NamedTuple):
    """An adaptive DOPRI5 run landing on every sample time, and its stability guard."""

    sample_interval: float  # between fast samples
    slow_ratio: int  # fast intervals per slow sample
    rtol: float
    atol: float
    first_step: float
    energy_scale: float
    energy_tolerance: float


# =========================================================================================
# the contact dissipation by contact type (CONTACT_TYPES order), every level
# =========================================================================================

# rows of Dem2dHistories.dissipated_by_contact (and of the run's energy_dissipated_by_contact
# history): the normal dashpots, the tangential dashpots with the springs' stiffness-change
# loss, and sliding, as the totals DISSIPATED_NORMAL, _TANGENTIAL and _SLIDING split them
DISSIPATION_CHANNELS = ("normal", "tangential", "sliding")
BY_CONTACT_NORMAL, BY_CONTACT_TANGENTIAL, BY_CONTACT_SLIDING = range(3)
# Dem2dWork.power after POWER_ENTRIES: per contact type t, SPLIT_PER_TYPE entries from
# POWER_SPLIT + t * SPLIT_PER_TYPE, as POWER_NORMAL, POWER_TANGENTIAL, LOSS_SLIDING and
# LOSS_STIFFNESS of that type's contacts alone
SPLIT_NORMAL, SPLIT_TANGENTIAL, SPLIT_SLIDING, SPLIT_STIFFNESS = range(4)
SPLIT_PER_TYPE = 4
POWER_SPLIT = POWER_ENTRIES
POWER_ALL_ENTRIES = POWER_SPLIT + OVERLAP_ENTRIES * SPLIT_PER_TYPE
