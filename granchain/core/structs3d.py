"""The dem3d-fe kernel's interfaces (core/dem3d.py; docs/model.md section 15.7; issue 26
item 1): the NamedTuples it takes, the columns of the arrays they pack, and the set-up that
assembles a list of core.beam3d tubes into one DOF vector (the dem3d-fe level's,
models/dem3d.py).

Bodies: beads 0..N-1, top to bottom, with 3 translations and 3 rotations (spins in global
axes: a sphere's inertia is isotropic, so no orientation is integrated); the striker, a
flat face (or a ball of Dem3dModel.striker_radius, its lowest point the striker's y) moving
along y above bead 0; the sensor, a flat face at y = w below bead N-1
(w = 0: fixed; the cap's displacement on its spring, core/sensor.py, where
Dem3dModel.sensor_cap_mass > 0); T tubes of core.beam3d elements. Pair contact c = 0 is
striker / bead 0, c = 1..N-1 joins bead c-1 (body i) and bead c (body j), c = N is bead
N-1 / sensor. Bead-tube pair k = i T + t.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from granchain.core.beam3d import E3_L, N_STRAIN3
from granchain.core.contact3d import HISTORY3_COLUMNS
from granchain.core.lanes import NO_LANES  # Dem3dModel.elem_lanes' default: refused
from granchain.core.mass3d import NO_MASS_CHOLESKY, grow_massless, tube_mass_cholesky
from granchain.core.prony3d import ARM3_COLUMNS
from granchain.core.structs import (
    CAP_ENTRIES,
    DISSIPATION_CHANNELS,
    EXTREMA_ENTRIES,
    OVERLAP_ENTRIES,
    POWER_ALL_ENTRIES,
    POWER_SPLIT,
)
from granchain.core.tie3d import NO_TIES3

# columns of Dem3dModel.beads
BEAD3_MASS, BEAD3_INERTIA, BEAD3_RADIUS = range(3)
BEAD3_COLUMNS = 3

# columns of a contact's law row (Dem3dModel.pairs, .tube_pairs): Hertz A, Tsuji gamma_n,
# the Mindlin k_t (K = k_t sqrt(delta)), the tangential dashpot gamma_t (x delta^(1/4)), mu
LAW3_HERTZ, LAW3_TSUJI, LAW3_MINDLIN, LAW3_TANGENTIAL_DAMPING, LAW3_FRICTION = range(5)
LAW3_COLUMNS = 5

# Dem3dModel.flags: friction on, the incremental tangential law (else total), and the
# skip of open bead-tube pairs that cannot have closed (dem3d_forces)
FLAG3_FRICTION, FLAG3_INCREMENTAL, FLAG3_SKIP_OPEN = range(3)
FLAG3_ENTRIES = 3

# Dem3dModel.rayleigh: the tubes' damping C = alpha M + beta K
RAYLEIGH3_MASS, RAYLEIGH3_STIFFNESS = range(2)

# columns of Dem3dHistories.energy: the energies (the sensor cap's kinetic and spring
# energy 0 without a cap), the cumulative dissipation, and the error (the sum of all the
# others minus the initial total)
(ENERGY3_BEAD_TRANSLATION, ENERGY3_BEAD_ROTATION, ENERGY3_STRIKER, ENERGY3_TUBE_KINETIC,
 ENERGY3_TUBE_STRAIN, ENERGY3_HERTZ, ENERGY3_SPRING, ENERGY3_GRAVITY,
 ENERGY3_DISSIPATED_NORMAL, ENERGY3_DISSIPATED_TANGENTIAL, ENERGY3_DISSIPATED_SLIDING,
 ENERGY3_DISSIPATED_RAYLEIGH, ENERGY3_CAP_KINETIC, ENERGY3_CAP_SPRING,
 ENERGY3_ERROR) = range(15)
# appended past the error (its sums skip ENERGY3_ERROR alone): the top sliders' Coulomb
# work F_c sum |ds| (0 without sliders; core.top_plate)
ENERGY3_DISSIPATED_TOP_SLIDER = 15
# the tubes' Maxwell arms'
# dissipation (core.prony3d; 0 for elastic tubes)
ENERGY3_DISSIPATED_VISCOELASTIC = 16
ENERGY3_ENTRIES = 17
ENERGY3_NAMES = ("bead_translation", "bead_rotation", "striker", "tube_kinetic",
                 "tube_strain", "hertz", "spring", "gravity", "dissipated_normal",
                 "dissipated_tangential", "dissipated_sliding", "dissipated_rayleigh",
                 "cap_kinetic", "cap_spring", "error", "dissipated_top_slider",
                 "dissipated_viscoelastic")

# entries of the force evaluation's power vector (Dem3dWork.power): the normal and
# tangential damping powers dissipated, the step's sliding and stiffness losses, the tubes'
# Rayleigh power
POWER3_NORMAL, POWER3_TANGENTIAL, LOSS3_SLIDING, LOSS3_STIFFNESS, POWER3_RAYLEIGH = range(5)
POWER3_ENTRIES = 5
assert POWER3_ENTRIES <= POWER_SPLIT
# then the same four contact terms by contact type at core.by_contact's place for them
# (dem2d's POWER_SPLIT, so that its functions serve both levels: type t's SPLIT_* entries
# from POWER_SPLIT + t SPLIT_PER_TYPE, core.by_contact.SPLIT_*; the entries between are
# unused)
POWER3_ALL_ENTRIES = POWER_ALL_ENTRIES

# no Maxwell arms (elastic tubes): the empty arm table and arm state (core.prony3d)
NO_ARMS3 = np.zeros((0, ARM3_COLUMNS))
NO_VISCO3 = np.zeros((0, 0))


class Dem3dModel(NamedTuple):
    """What the scene is (unit-free, SI in practice)."""

    beads: np.ndarray  # (N, BEAD3_COLUMNS)
    pairs: np.ndarray  # (N + 1, LAW3_COLUMNS): pair contacts 0..N
    tube_pairs: np.ndarray  # (N T, LAW3_COLUMNS): bead i on tube t in row i T + t
    striker_mass: float
    gravity: float  # along -y
    flags: np.ndarray  # (FLAG3_ENTRIES,) int
    elem_nodes: np.ndarray  # (n_el, 2) int: every tube's elements, nodes numbered globally
    elem: np.ndarray  # (n_el, beam3d.N_ELEM3_COLS)
    tube_elems: np.ndarray  # (T, 2) int: tube t is elements tube_elems[t, 0]..[t, 1] - 1
    tube_radius: np.ndarray  # (T,)
    mass_diagonal: np.ndarray  # (n_dof,) the lumped mass (0 on fixed and rigid DOF)
    inverse_mass: np.ndarray  # (n_dof,) 1 / mass; 0 on fixed DOF and every rigid tube's
    rayleigh: np.ndarray  # (2,) alpha, beta (RAYLEIGH3_*)
    longest_element: float  # the tubes' longest element (the open-pair skip's speed bound)
    # the sensor cap on its spring (core/sensor.py): k_s and m_c; m_c = 0: a fixed face
    sensor_stiffness: float = 0.0
    sensor_cap_mass: float = 0.0
    # the top sliders (core.top_plate's slider table: each tube's top axial DOF held by a
    # stick spring in series with a Coulomb element, its slip a massless DOF after the
    # tubes'); empty: none (the kernel's slider branch never runs)
    top_slider: np.ndarray = np.zeros(0)
    # (n_arms, prony3d.ARM3_COLUMNS): the tubes' Maxwell arms (core.prony3d, viscoelastic
    # tubes built with E_inf); no rows: elastic tubes, the kernel's arm code never runs
    arms: np.ndarray = NO_ARMS3
    # (sides, 2) int: each side's two tube indices, for the holder's escape check at the
    # slow samples (core.tube_contact.holder_crossing); no rows: no check
    tube_sides: np.ndarray = np.zeros((0, 2), dtype=np.int64)
    # (12, n_dof) the consistent mass's banded Cholesky factor (core.mass3d; fixed DOF
    # decoupled); (0, 0): a lumped mass, the diagonal above (mass_diagonal, inverse_mass:
    # with consistent mass M's diagonal, whose zeros still mark the DOF that do not move)
    mass_cholesky: np.ndarray = NO_MASS_CHOLESKY
    # the top plate (core.top_plate's table, TP_*, of six DOF: a pseudo-node after the
    # tubes' DOF, each tube's top node a slave u_s = T_s q); empty: none (the kernel's plate
    # branch never runs)
    top_plate: np.ndarray = np.zeros(0)
    # (ties, tie3d.TIE3_COLUMNS): the ties between a side's tubes (core.tie3d); no rows: none
    # (the kernel's tie branch never runs)
    ties: np.ndarray = NO_TIES3
    # m: the striker's radius at bead 0, a ball's (striker.shape: sphere; the contact is
    # core.contact3d.ball_face3d's, sphere_sphere3d's of a spin-free sphere); 0: the flat
    # face. A run-time value: both are one numba type, one kernel
    striker_radius: float = 0.0
    # N: the precompression F0 held on bead 0 (bead 1 of the chain) towards the sensor along
    # -y, the striker's guide, as dem2d's (striker.precompression; docs/model.md section
    # 23), in dem3d_forces and in the energy's potential (F0 times bead 0's height); 0: none
    # (the same bits). A float always: one numba type, one kernel
    precompression: float = 0.0
    # m/s^2: gravity across the chain in the bending plane, g sin(gravity_angle) towards -x
    # (Scene.gravity_lateral; docs/model.md section 22), on every bead (not the striker,
    # guided along the chain), in dem3d_forces and in the energy's potential (m g_l x), as
    # dem2d's Dem2dBodies.gravity_lateral; 0: a vertical chain (the same bits: both places
    # guarded). A float always: one numba type, one kernel
    gravity_lateral: float = 0.0
    # core.beam3d.element_lanes(elem, elem_nodes): the element table as structure of arrays
    # and its scratch, for internal_force_lanes (bit for bit internal_force, vectorised
    # across elements: docs/performance.md, "Issue 26: the dem3d-fe step"); dem3d_forces
    # writes its scratch rows. Required by dem3d_forces (left empty, it raises ValueError)
    elem_lanes: np.ndarray = NO_LANES


class Dem3dState(NamedTuple):
    """What moves (advanced in place)."""

    pos: np.ndarray  # (N, 3)
    vel: np.ndarray  # (N, 3)
    spin: np.ndarray  # (N, 3) angular velocities, global axes
    striker: np.ndarray  # (2,) face height y, velocity
    tube_dof: np.ndarray  # (n_dof,) nodal-frame displacements of every tube
    tube_vel: np.ndarray  # (n_dof,)
    tan_pairs: np.ndarray  # (N + 1, HISTORY3_COLUMNS) core.contact3d's H3_* rows
    tan_tubes: np.ndarray  # (N T, HISTORY3_COLUMNS)
    tube_element: np.ndarray  # (N T,) int: the warm start of each bead-tube search
    tube_xi: np.ndarray  # (N T,)
    # the open-pair skip (FLAG3_SKIP_OPEN): the travel (its bead's plus its tube's) at
    # which pair k must be searched again (< 0: every step), and each bead's and each
    # tube's travel so far (beads 0..N-1, then tubes)
    tube_revisit: np.ndarray  # (N T,)
    travel: np.ndarray  # (N + T,)
    # (CAP_ENTRIES,) the sensor cap's displacement w (the face's height) and velocity
    # (structs.CAP_*; zeros for a fixed face)
    sensor_cap: np.ndarray
    # (n_el, prony3d.VISCO3_PER_ARM x n_arms): the arms' internal forces (core.prony3d);
    # zero after the settle (relaxed); (0, 0) without arms
    visco: np.ndarray = NO_VISCO3


class Dem3dRun(NamedTuple):
    dt: float
    n_steps: int
    fast_every: int  # steps between two fast rows (forces); row 0 is the initial state
    slow_every: int  # steps between two slow rows (energies, deflections), a multiple of it
    # the stability guard (core.status.energy_guard), at every slow sample: a non-finite
    # energy, or a balance drifted by more than energy_tolerance x energy_scale, stops the run
    energy_scale: float  # the impact energy
    energy_tolerance: float
    # after this step (a slow sample's, past the fast rows) the steps are slow_multiple x dt,
    # every slow stride as long in time (models.dem_plan.slow_multiple); 1: off
    switch_step: int
    slow_multiple: int


# rows of Dem3dHistories.monitor_dof and .monitor_weight: the guide deflection in the
# bending plane (global x) and out of it (global z), each a weighted sum of tube DOF
MONITOR3_IN_PLANE, MONITOR3_OUT_OF_PLANE = range(2)
MONITOR3_ENTRIES = 2


class Dem3dHistories(NamedTuple):
    """Fast rows (every Dem3dRun.fast_every steps while rows remain) and slow rows (every
    slow stride to the end), both from row 0, the initial state."""

    time: np.ndarray  # (n_fast,)
    contact_force: np.ndarray  # (n_fast, N + 1) pair contacts' normal forces (N: the sensor)
    striker: np.ndarray  # (n_fast, 2) face height, velocity
    bead_position: np.ndarray  # (n_fast, N, 3)
    energy: np.ndarray  # (n_slow, ENERGY3_ENTRIES)
    deflection: np.ndarray  # (n_slow, MONITOR3_ENTRIES) from the initial state
    bead_out_of_plane: np.ndarray  # (n_slow, N): each bead's z
    # (n_slow, beam3d.N_STRAIN3): the tubes' strain energy by mechanism (STRAIN3_*), the
    # plane's normal global z
    tube_strain: np.ndarray
    monitor_dof: np.ndarray  # (MONITOR3_ENTRIES, K) int: the tube DOF each deflection sums
    monitor_weight: np.ndarray  # (MONITOR3_ENTRIES, K)
    # over every step of a run that returns STATUS_OK: the largest sensor force and its
    # time within the fast rows' span (EXTREMA_*, core.structs), the largest |in-plane
    # deflection|, and the largest overlap of each contact type (OVERLAP_*)
    extrema: np.ndarray  # (EXTREMA_ENTRIES,)
    max_overlap: np.ndarray  # (OVERLAP_ENTRIES,)
    sensor_signal: np.ndarray  # (n_fast,) the transducer's k_s (-w) (0 without a cap)
    # (n_slow,): the pair contacts' cumulative work of yielding (normal_law.plastic_work
    # summed; 0 for Hertz), in the energy error's account
    dissipated_plastic: np.ndarray
    # (DISSIPATION_CHANNELS, OVERLAP_ENTRIES): the normal, tangential and sliding dissipation
    # by contact type at the last slow sample (core.by_contact)
    dissipated_by_contact: np.ndarray
    # (1,): the largest core.tube_contact.holder_crossing over the slow samples (m; -inf
    # without a check): how near a bead came to passing between the two tubes of a side
    holder_crossing: np.ndarray


class Dem3dStates(NamedTuple):
    """The state histories (solver.state_sample_rate): row k the state at fast row k x
    ``every``, the first the initial state."""

    every: int
    bead_position: np.ndarray  # (n_state, N, 3)
    bead_velocity: np.ndarray  # (n_state, N, 3)
    bead_spin: np.ndarray  # (n_state, N, 3)
    contact_normal_force: np.ndarray  # (n_state, N + 1)
    # (n_state, nodes, 3): each tube node's displacement in global x, y, z (the nodes of all
    # tubes in order, tube t's from its first); (n_state, 0, 3) for none
    tube_displacement: np.ndarray
    node_frames: np.ndarray  # (nodes, 3, 3) rows: each recorded node's axes, global


def dem3d_states(every: int, n_state: int, bead_count: int,
                 node_frames: np.ndarray | None = None) -> Dem3dStates:
    """Output arrays of ``n_state`` state rows; ``node_frames`` the tube nodes to record
    (None: none)."""
    frames = np.zeros((0, 3, 3)) if node_frames is None else np.ascontiguousarray(node_frames)
    return Dem3dStates(every, np.zeros((n_state, bead_count, 3)),
                       np.zeros((n_state, bead_count, 3)), np.zeros((n_state, bead_count, 3)),
                       np.zeros((n_state, bead_count + 1)),
                       np.zeros((n_state, frames.shape[0], 3)), frames)


class Dem3dWork(NamedTuple):
    """What dem3d_forces writes (and its scratch); core.dem3d.dem3d_work makes one."""

    bead_force: np.ndarray  # (N, 3), gravity included
    bead_torque: np.ndarray  # (N, 3)
    tube_force: np.ndarray  # (n_dof,) contact loads - K u - Rayleigh
    normal_force: np.ndarray  # (N + 1,) pair contacts' f_n (N: the sensor)
    pair_delta: np.ndarray  # (N + 1,) overlaps (<= 0: open)
    tube_delta: np.ndarray  # (N T,)
    power: np.ndarray  # (POWER3_ALL_ENTRIES,): POWER3_*, then by contact type
    local_dof: np.ndarray  # (12,) scratch
    local_load: np.ndarray  # (12,) scratch
    scratch: np.ndarray  # (n_dof,)


class Dem3dTubes(NamedTuple):
    """Tubes assembled into one DOF vector (``assemble_tubes``)."""

    elem_nodes: np.ndarray
    elem: np.ndarray
    tube_elems: np.ndarray
    mass_diagonal: np.ndarray
    inverse_mass: np.ndarray
    dof_start: np.ndarray  # (T + 1,) tube t's DOF are dof_start[t]..dof_start[t + 1] - 1
    longest_element: float
    mass_cholesky: np.ndarray = NO_MASS_CHOLESKY  # consistent tubes' (core.mass3d)


def assemble_tubes(tubes: list, rigid: list[bool]) -> Dem3dTubes:
    """core.beam3d Tubes (lumped, nodal frames: a diagonal mass; or all consistent, their M
    as core.mass3d's banded factor, the diagonal then M's) one after another in one DOF
    vector. A rigid tube's DOF never move (inverse mass 0, as a fixed DOF's), and it keeps
    its mass out of the kinetic energy (0 there)."""
    elem_nodes, elems, ranges, mass, inverse, starts = [], [], [], [], [], [0]
    node0 = 0
    el0 = 0
    consistent = not tubes[0].lumped
    for k, (tube, held) in enumerate(zip(tubes, rigid, strict=True)):
        m = tube.mass.toarray()
        if tube.lumped == consistent:
            kind = "consistent" if consistent else "lumped"
            raise ValueError(f"tubes: expected every tube's mass {kind} as tube 0's, got "
                             f"another in tube {k}")
        if not consistent and np.count_nonzero(m - np.diag(np.diag(m))):
            raise ValueError(f"tubes: expected lumped tubes with a diagonal mass (nodal "
                             f"frames), got a lumped mass with 3x3 blocks in tube {k}")
        diag = np.diag(m).copy()
        free = tube.free.copy()
        if held:
            free[:] = False
        diag[~free] = 0.0
        inv = np.zeros_like(diag)
        inv[free] = 1.0 / diag[free]
        elem_nodes.append(tube.elem_nodes + node0)
        elems.append(tube.elem)
        ranges.append((el0, el0 + tube.elem.shape[0]))
        mass.append(diag)
        inverse.append(inv)
        node0 += tube.nodes.shape[0]
        el0 += tube.elem.shape[0]
        starts.append(starts[-1] + tube.n_dof)
    inverse = np.concatenate(inverse)
    return Dem3dTubes(np.ascontiguousarray(np.vstack(elem_nodes), dtype=np.int64),
                      np.ascontiguousarray(np.vstack(elems)),
                      np.array(ranges, dtype=np.int64), np.concatenate(mass),
                      inverse, np.array(starts, dtype=np.int64),
                      float(max(tube.elem[:, E3_L].max() for tube in tubes)),
                      tube_mass_cholesky(tubes, inverse > 0.0) if consistent
                      else NO_MASS_CHOLESKY)


def grow_massless_dof(assembled: Dem3dTubes, count: int) -> Dem3dTubes:
    """``assembled`` with ``count`` massless, fixed DOF appended after the tubes' (the top
    sliders' slips): zero mass and inverse mass, decoupled in a consistent factor."""
    grow = np.zeros(count)
    return assembled._replace(
        mass_diagonal=np.concatenate([assembled.mass_diagonal, grow]),
        inverse_mass=np.concatenate([assembled.inverse_mass, grow]),
        mass_cholesky=grow_massless(assembled.mass_cholesky, count))


def dem3d_state(pos: np.ndarray, vel: np.ndarray, spin: np.ndarray, striker: np.ndarray,
                n_dof: int, tube_elems: np.ndarray, visco: np.ndarray | None = None
                ) -> Dem3dState:
    """A state with the tubes at rest in their reference, no tangential history, each
    bead-tube search starting on the tube's first element, the sensor cap (if any) at rest
    unloaded (w = 0); ``visco`` the Maxwell arms' state (prony3d.visco_state3d; None: no
    arms)."""
    n = pos.shape[0]
    t = tube_elems.shape[0]
    return Dem3dState(np.array(pos, float), np.array(vel, float), np.array(spin, float),
                      np.array(striker, float), np.zeros(n_dof), np.zeros(n_dof),
                      np.zeros((n + 1, HISTORY3_COLUMNS)), np.zeros((n * t, HISTORY3_COLUMNS)),
                      np.tile(tube_elems[:, 0], n).astype(np.int64), np.full(n * t, 0.5),
                      np.full(n * t, -1.0), np.zeros(n + t), np.zeros(CAP_ENTRIES),
                      NO_VISCO3 if visco is None else np.ascontiguousarray(visco, float))


def dem3d_histories(n_fast: int, n_slow: int, bead_count: int,
                    monitor_dof: np.ndarray | None = None,
                    monitor_weight: np.ndarray | None = None) -> Dem3dHistories:
    """Zeroed histories; no monitor (None): both deflections 0."""
    if monitor_dof is None:
        monitor_dof = np.zeros((MONITOR3_ENTRIES, 1), dtype=np.int64)
        monitor_weight = np.zeros((MONITOR3_ENTRIES, 1))
    return Dem3dHistories(np.zeros(n_fast), np.zeros((n_fast, bead_count + 1)),
                          np.zeros((n_fast, 2)), np.zeros((n_fast, bead_count, 3)),
                          np.zeros((n_slow, ENERGY3_ENTRIES)),
                          np.zeros((n_slow, MONITOR3_ENTRIES)), np.zeros((n_slow, bead_count)),
                          np.zeros((n_slow, N_STRAIN3)),
                          np.ascontiguousarray(monitor_dof, dtype=np.int64),
                          np.ascontiguousarray(monitor_weight, dtype=float),
                          np.zeros(EXTREMA_ENTRIES), np.zeros(OVERLAP_ENTRIES),
                          np.zeros(n_fast), np.zeros(n_slow),
                          np.zeros((len(DISSIPATION_CHANNELS), OVERLAP_ENTRIES)),
                          np.full(1, -np.inf))
