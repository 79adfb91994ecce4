"""A scene's four-tube holder as the dem3d-fe kernel's arrays (issue 26 item 1; docs/model.md
section 15.8), which the dem3d-fe level (models/dem3d.py) builds and settles.

From a Scene: the beads, striker and pair-contact laws are the assembly's (granchain.assembly,
the rows every level integrates); the holder is geometry3d's (each side's
``guides.tubes_per_side`` tubes at +-``guides.tube_angle``); each tube is a core.beam3d curved
tube with the guides' section, material, mesh, end conditions and Rayleigh damping; each
bead-tube contact is one tube's law, the sphere on a straight cylinder with the exact
equivalent radius of its elliptical Hertz contact (core.elliptic_hertz; the bending-plane
model's lambda R, contact.sphere_cylinder_lambda, is its fit to 0.2 %).

``in_plane=True`` holds every tube node in its plane z = const: out-of-plane translation,
out-of-plane bending rotation and twist fixed, so the tubes bend as dem-fe's guides do (the
reduction docs/model.md section 15.8 tests against dem-fe).

``settle`` finds the chain's static equilibrium under gravity and the held precompression
(striker.precompression, Dem3dModel.precompression; at g = 0 under it alone), the placed or
the squeezed holder's, by models.settle's Newton continuation (``settle_fire``: the same by
FIRE, a check; docs/model.md 15.9).

The sensor cap on its spring (sensor.stiffness, sensor.cap_mass; core/sensor.py) is the
model's; ``settle`` puts it under the chain's weight as dem-fe does (models.settle's
``sensor_cap_rounds``). The top sliders (guides.top_slide_force) hold each tube's
top end along it (``_top_sliders``), or the top plate's y where there is one: the plate
(guides.top_plate; ``_top_plate``, core.top_plate.attach3d) clamps every tube's top end,
its six DOF a pseudo-node after the tubes' DOF. A viscoelastic material's tubes are built with its
relaxed modulus E_inf and carry its Maxwell arms (core.prony3d; the model's ``arms``, the
state's ``visco``, zero after the settle), as dem-fe's guides. guides.mass_matrix:
consistent builds consistent tubes, their M the model's banded factor (core.mass3d).
Per-bead radii: each bead's tube law has its own exact R_eq (``tube_lambda``, one lambda per
bead), the tubes at the largest bead's reach (geometry3d); a curved chain of them settles
from the rigid beads' rest state (``_rest_start``). A free far end (far_end: free): the
sensor face infinitely far below (``_strike``). What the 3-D holder does not model yet (one
or more than two tubes a side, a bead narrow enough to pass between a side's two tubes, ...)
is refused by models.dem3d_scope's list, at config load and again here (the normal laws:
their twins' kernels).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from granchain import viscoelastic
from granchain.assembly import HERTZ_PAIR_COLUMNS, assemble
from granchain.contact_laws import BY_ID, HERTZ_LAW, LAWS
from granchain.core import compiled_entry
from granchain.core.beam3d import (
    DOF_PER_NODE,
    E3_L,
    Tube,
    build_curved_tube,
    circular_section,
    element_lanes,
)
from granchain.core.beam3d import direction_cosines as frame_of
from granchain.core.dem3d import dem3d_energy, dem3d_forces, dem3d_work
from granchain.core.dem3d_settle import SETTLE_OK, relax_dem3d
from granchain.core.elliptic_hertz import equivalent_radius, sphere_on_tube_curvatures
from granchain.core.normal_law import plastic_total
from granchain.core.prony3d import arm_table3d, visco_state3d
from granchain.core.structs import CAP_DISPLACEMENT, Chain1dLaws
from granchain.core.structs3d import (
    ENERGY3_ENTRIES,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_TUBE_STRAIN,
    FLAG3_ENTRIES,
    FLAG3_FRICTION,
    FLAG3_INCREMENTAL,
    FLAG3_SKIP_OPEN,
    LAW3_HERTZ,
    RAYLEIGH3_MASS,
    RAYLEIGH3_STIFFNESS,
    Dem3dModel,
    Dem3dState,
    Dem3dTubes,
    assemble_tubes,
    dem3d_state,
    grow_massless_dof,
)
from granchain.core.tie3d import (
    NO_TIES3,
    tie_forces,
    tie_nodes,
    tie_nodes_at,
    tie_table,
    tube_length,
)
from granchain.core.top_plate import (
    NO_PLATE,
    PLATE3_DOF,
    PLATE3_RX,
    PLATE3_RY,
    PLATE3_Y,
    PLATE3_Z,
    Plate3d,
    attach3d,
    plate_forces,
    plate_free_dof,
    plate_place,
    slider_forces,
    slider_table,
    top_plate_slaves,
)
from granchain.geometry import REST_FACE, REST_PAIR, resting_placement
from granchain.geometry3d import Holder3D, build_holder, plane_gaps, tube_from_line
from granchain.histories import DEM3D
from granchain.models.base import guide_laws
from granchain.models.dem3d_scope import refusals
from granchain.models.settle import (
    FOOT_FOLDS,
    RAMP_ITERATIONS,
    RAMP_STEPS,
    clique_pattern,
    fd_hessian,
    fd_plan,
    folded_foot,
    levenberg_scale,
    load_continuation,
    load_scale,
    negative_modes,
    pressed_shift,
    recall,
    remember,
    rest_loads,
    sensor_cap_rounds,
    static_accept,
)
from granchain.roles import CONTACT_ROLES
from granchain.scene import Scene, auto_slide_stiffness

# dem-fe's end conditions (scene.DOFS) as core.beam3d's END_DOFS names: a 2-D clamp of the
# rotation is both bending rotations and the twist in 3-D
_END_DOFS_3D = {"axial": ("axial",), "lateral": ("lateral",), "rotation": ("rotation", "torsion")}
# with frames (t, z, t x z): the DOF of a node that leave its plane z = const
_OUT_OF_PLANE = (1, 3, 5)  # v along z, the twist, the rotation about the in-plane normal


@dataclass(frozen=True)
class Dem3dSetup:
    holder: Holder3D
    tubes: list[Tube]
    assembled: Dem3dTubes
    model: Dem3dModel
    # R_eq / R of one bead on one straight tube; one per bead (a tuple) where beads.radius
    # is (per-bead radii: each bead's own, ``tube_lambda``)
    tube_lambda: float | tuple[float, ...]
    # the bead-tube pairs' law ids and rows (k = bead x T + tube, each tube's own law, as
    # tube_pairs), None where they are Hertz (models.base.guide_laws of the one-tube scene)
    tube_laws: tuple[np.ndarray, np.ndarray] | None = None
    # the top plate (guides.top_plate; core.top_plate.attach3d), None: none
    plate: Plate3d | None = None


def tube_lambda(scene: Scene) -> float | tuple[float, ...]:
    """R_eq / R of the sphere on one straight tube (core.elliptic_hertz: the exact equivalent
    radius of the elliptical contact), the 3-D holder's contact.sphere_cylinder_lambda; with
    per-bead radii (beads.radius a tuple) a tuple of each bead's own (R_eq / R depends on R),
    which the assembly takes per bead (assembly.sphere_lambda)."""
    radius = scene.beads.radius
    if isinstance(radius, tuple):
        return tuple(_lambda_of(r, scene.guides.radius) for r in radius)
    return _lambda_of(radius, scene.guides.radius)


def _lambda_of(radius: float, tube_radius: float) -> float:
    return equivalent_radius(*sphere_on_tube_curvatures(radius, tube_radius)) / radius


def _refuse(scene: Scene) -> None:
    """What the holder does not model (models.dem3d_scope, and the laws' twins), refused in
    one line."""
    for key, expected, given in refusals(scene):
        raise ValueError(f"dem3d setup: {key}: expected {expected}, got {given!r}")
    for role in CONTACT_ROLES:
        law = LAWS[scene.contact.law(role)]
        if DEM3D not in (law.guide_kernels if role == "steel_guide" else law.kernels):
            raise ValueError(f"dem3d setup: contact.normal_law: expected hertz ({role}), got "
                             f"{scene.contact.law(role)!r}")


def _in_plane_tube(line, scene: Scene, section, bottom, top) -> Tube:
    """A tube whose node frames are (t, z, t x z): its out-of-plane DOF are plain DOF."""
    z = np.array([0.0, 0.0, 1.0])
    frames = np.array([frame_of(t, z) for t in line.tangents])
    chords = np.diff(line.nodes, axis=0)
    axes = np.array([frame_of(c, z) for c in chords])
    mat = scene.guides.material
    relaxed = viscoelastic.relaxed_and_arms(mat)[0]  # E_inf: the arms are core.prony3d's
    tube = build_curved_tube(line.nodes, frames, relaxed, mat.poisson_ratio,
                             section, mat.density, lumped=scene.guides.mass_matrix == "lumped",
                             element_axes=axes,
                             bottom_fixed=bottom, top_fixed=top)
    free = tube.free.copy()
    for node in range(tube.nodes.shape[0]):
        free[[DOF_PER_NODE * node + k for k in _OUT_OF_PLANE]] = False
    return dataclasses.replace(tube, free=free)


def holder_setup(scene: Scene, in_plane: bool = False, rigid: bool = False,
                 clearance: float | None = None, out_of_plane: float = 0.0,
                 out_of_plane_mode: int = 1) -> Dem3dSetup:
    """The kernel's model of ``scene`` in its four-tube holder (module docstring); ``rigid``
    holds every tube still; ``clearance`` the radial gap between a bead and each tube
    (negative: an interference that squeezes the beads; None: the scene's guides.clearance,
    dem-fe's in-plane gap, over cos theta); ``out_of_plane`` the amplitude of the bead
    centres' out-of-plane profile, sin(k pi s / H) with k = ``out_of_plane_mode``
    (geometry3d.out_of_plane_profile; the tubes stay where they are). Raises ValueError
    naming what the holder does not model yet."""
    _refuse(scene)
    g = scene.guides
    lam = tube_lambda(scene)
    # one tube's law with the exact equivalent radius: the assembly of the same scene with
    # one tube in the plane (no holder projection) and that lambda (each bead's own, rows
    # per bead, where the radii differ)
    one_tube = scene.replace(
        guides=dataclasses.replace(g, tubes_per_side=1, tube_angle=0.0),
        contact=dataclasses.replace(scene.contact, sphere_cylinder_lambda=lam))
    x = assemble(scene)
    x1 = assemble(one_tube)
    # geometry3d's clearance is the radial gap to each tube; the scene's is dem-fe's in-plane
    # gap, cos(theta) of it (docs/model.md section 15.4)
    gap = g.clearance / g.tube_cos if clearance is None else clearance
    holder = build_holder(g.shape, scene.offset, scene.beads.count, scene.beads.radius,
                          g.radius, gap, g.elements, g.tubes_per_side, g.tube_angle,
                          out_of_plane_amplitude=out_of_plane,
                          out_of_plane_mode=out_of_plane_mode)
    section = circular_section(g.area, g.second_moment)
    bottom = tuple(d for name in g.bottom_fixed for d in _END_DOFS_3D[name])
    top = tuple(d for name in g.top_fixed for d in _END_DOFS_3D[name])
    if g.top_plate.on and not rigid:  # the plate holds the top ends (_top_plate)
        top = ()
    mat = g.material
    # a viscoelastic material's relaxed modulus E_inf, its arms the kernel's (core.prony3d)
    relaxed, arms = viscoelastic.relaxed_and_arms(mat)
    if in_plane:
        tubes = [_in_plane_tube(line, scene, section, bottom, top) for line in holder.tubes]
    else:
        tubes = [tube_from_line(line, relaxed, mat.poisson_ratio, section, mat.density,
                                lumped=g.mass_matrix == "lumped", bottom_fixed=bottom,
                                top_fixed=top)
                 for line in holder.tubes]
    assembled = assemble_tubes(tubes, [rigid] * len(tubes))
    t = len(tubes)
    assembled, plate = _top_plate(scene, tubes, assembled, in_plane, rigid)
    assembled, slider = _top_sliders(scene, assembled, rigid, plate)
    beads = np.column_stack([x.mass[1:], x.inertia[1:], x.radius[1:]])
    pairs = np.ascontiguousarray(x.params[x.chain][:, HERTZ_PAIR_COLUMNS])
    tube_law = x1.params[x1.guide][:, HERTZ_PAIR_COLUMNS]  # one row per bead
    flags = np.zeros(FLAG3_ENTRIES, dtype=np.int64)
    flags[FLAG3_FRICTION] = int(scene.contact.mu_steel_steel > 0
                                or scene.contact.mu_steel_guide > 0)
    flags[FLAG3_INCREMENTAL] = int(scene.contact.tangential == "incremental")
    flags[FLAG3_SKIP_OPEN] = 1  # bit for bit the full search (tests/core/test_dem3d.py)
    rayleigh = np.zeros(2)
    rayleigh[RAYLEIGH3_MASS], rayleigh[RAYLEIGH3_STIFFNESS] = g.rayleigh_alpha, g.rayleigh_beta
    model = Dem3dModel(
        beads=np.ascontiguousarray(beads), pairs=pairs,
        tube_pairs=np.ascontiguousarray(np.repeat(tube_law, t, axis=0)),
        striker_mass=float(scene.striker.mass), gravity=float(scene.gravity_along),
        flags=flags, elem_nodes=assembled.elem_nodes, elem=assembled.elem,
        tube_elems=assembled.tube_elems, tube_radius=np.full(t, g.radius),
        mass_diagonal=assembled.mass_diagonal, inverse_mass=assembled.inverse_mass,
        rayleigh=rayleigh, longest_element=assembled.longest_element, top_slider=slider,
        arms=arm_table3d(() if rigid else arms, mat.poisson_ratio, section),
        tube_sides=tube_sides(holder), mass_cholesky=assembled.mass_cholesky,
        top_plate=NO_PLATE if plate is None else plate.table,
        ties=_ties(scene, holder, tubes, assembled),
        precompression=float(scene.striker.precompression),  # on bead 1, along -y
        gravity_lateral=float(scene.gravity_lateral),  # on every bead, along -x
        elem_lanes=element_lanes(assembled.elem, assembled.elem_nodes))  # vectorised K u
    if scene.striker.shape == "sphere":  # a ball (docs/model.md section 15.11)
        model = model._replace(striker_radius=float(scene.striker.radius))
    if scene.sensor_spring:  # the sensor cap on its spring (docs/model.md section 2.6)
        model = model._replace(sensor_stiffness=float(scene.sensor_stiffness),
                               sensor_cap_mass=float(scene.sensor_cap_mass))
    return Dem3dSetup(holder=holder, tubes=tubes, assembled=assembled, model=model,
                      tube_lambda=lam, tube_laws=guide_laws(one_tube, t), plate=plate)


def _ties(scene: Scene, holder: Holder3D, tubes: list[Tube], assembled: Dem3dTubes
          ) -> np.ndarray:
    """core.tie3d's table of guides.ties (docs/model.md section 15.15): on each side
    guides.ties.count ties between its two tubes (core.tie3d.tie_nodes), or one at the node
    nearest each of guides.ties.positions along the side's tubes (core.tie3d.tie_nodes_at),
    at the same node of each, of guides.ties.stiffness each; no rows without ties."""
    ties = scene.guides.ties
    if not ties.on:
        return NO_TIES3
    dofs, frames = [], []
    for a, b in tube_sides(holder):
        elements = tubes[a].elem_nodes.shape[0]
        if ties.positions is None:
            nodes = tie_nodes(ties.count, elements)
        else:
            nodes = tie_nodes_at(ties.positions, tube_length(holder.tubes[a].nodes), elements)
            if len(set(nodes)) < len(nodes) or min(nodes) < 1 or max(nodes) >= elements:
                raise ValueError(f"dem3d setup: guides.ties.positions: expected positions on "
                                 f"distinct interior nodes of the {elements} elements, got "
                                 f"nodes {nodes}")
        for node in nodes:
            dofs.append(tuple(int(assembled.dof_start[k]) + DOF_PER_NODE * node
                              for k in (a, b)))
            frames.append((tubes[a].node_frames[node], tubes[b].node_frames[node]))
    return tie_table(dofs, frames, float(ties.stiffness))


def tube_sides(holder: Holder3D) -> np.ndarray:
    """(sides, 2) int: the two tubes of each side with two (Dem3dModel.tube_sides: the
    kernel's check that every bead stays between them)."""
    pairs = [[k for k, line in enumerate(holder.tubes) if line.side == side] for side in (-1, 1)]
    return np.array([p for p in pairs if len(p) == 2], dtype=np.int64).reshape(-1, 2)


def plate_inertia(scene: Scene) -> np.ndarray:
    """kg m^2: the top plate's inertia tensor in global axes about its centre,
    diag(J_x, J_y, J_z): guides.top_plate.tilt_inertia (about x), .twist_inertia (about the
    chain axis y), .inertia (about the out-of-plane axis z, its 2-D meaning); a tilt or
    twist inertia not given is .inertia's (docs/model.md section 15.13)."""
    p = scene.guides.top_plate
    j_z = float(p.inertia)
    return np.diag([j_z if p.tilt_inertia is None else p.tilt_inertia,
                    j_z if p.twist_inertia is None else p.twist_inertia, j_z])


def plate_springs(scene: Scene) -> np.ndarray:
    """The top plate's six springs on (x, y, z, rx, ry, rz): .lateral_stiffness on x and
    .rotational_stiffness on rz (their 2-D meanings), .out_of_plane_stiffness on z,
    .tilt_stiffness on rx, .twist_stiffness on ry; none on y (the chain axis: the top
    slider's, or free)."""
    p = scene.guides.top_plate
    return np.array([p.lateral_stiffness, 0.0, p.out_of_plane_stiffness, p.tilt_stiffness,
                     p.twist_stiffness, p.rotational_stiffness])


def _top_plate(scene: Scene, tubes: list[Tube], assembled: Dem3dTubes, in_plane: bool,
               rigid: bool) -> tuple[Dem3dTubes, Plate3d | None]:
    """The tubes with the top plate (guides.top_plate; docs/model.md section 15.13): its six
    DOF a pseudo-node after the tubes' DOF, every tube's top node its slave. The plate's y
    is held where guides.top_fixed holds axial (as dem-fe's), its z, tilt and twist where
    the tubes are held in their planes. None on rigid tubes or without a plate."""
    g = scene.guides
    if not g.top_plate.on or rigid:
        return assembled, None
    fixed = np.zeros(PLATE3_DOF, dtype=bool)
    fixed[PLATE3_Y] = "axial" in g.top_fixed
    if in_plane:
        fixed[[PLATE3_Z, PLATE3_RX, PLATE3_RY]] = True
    positions = np.concatenate([tube.nodes for tube in tubes])
    frames = np.concatenate([tube.node_frames for tube in tubes])
    tops = [int(d) // DOF_PER_NODE - 1 for d in assembled.dof_start[1:]]
    consistent = assembled.mass_cholesky.size > 0
    tube_mass = (sparse.block_diag([tube.mass for tube in tubes], format="csr") if consistent
                 else None)
    mdiag, inv, plate, low = attach3d(assembled.mass_diagonal, assembled.inverse_mass,
                                      positions, frames, tops, float(g.top_plate.mass),
                                      plate_inertia(scene), plate_springs(scene), fixed,
                                      tube_mass)
    assembled = assembled._replace(mass_diagonal=mdiag, inverse_mass=inv)
    if low is not None:  # the tubes' and the plate's own mass (core.top_plate.attach3d)
        assembled = assembled._replace(mass_cholesky=low)
    return assembled, plate


def _top_sliders(scene: Scene, assembled: Dem3dTubes, rigid: bool,
                 plate: Plate3d | None = None) -> tuple[Dem3dTubes, np.ndarray]:
    """The tubes with the top sliders (guides.top_slide_force; docs/model.md sections 15.11
    and 16.2), and core.top_plate's slider table: one slider at each tube's top node's
    axial DOF (the nodal frame's DOF 0, along the tube), each with its share of a side's
    slider, F_c / n and k_s / n for the n = guides.tubes_per_side tubes dem-fe's one guide
    per side stands for (so a symmetric scene is dem-fe's); the slips T massless, fixed DOF
    appended after the tubes' (zero mass and inverse mass: the integrator leaves them to
    the slider). With a top plate one slider holds the plate's y with the whole F_c and
    k_s, as dem-fe's. None on rigid tubes (as dem-fe's rigid guides) or without the key."""
    g = scene.guides
    if g.top_slide_force is None or rigid:
        return assembled, NO_PLATE
    n = g.tubes_per_side
    ends = assembled.dof_start[1:] - DOF_PER_NODE  # each tube's top node's first DOF
    if plate is not None:  # the plate's y (the config refuses it held axially)
        ends, n = np.array([plate.base + PLATE3_Y]), 1
    elif (assembled.inverse_mass[ends] == 0.0).any():
        raise ValueError("dem3d setup: guides.top_fixed: expected a top end free axially "
                         "with guides.top_slide_force, got it held")
    stiffness = g.top_slide_stiffness
    if stiffness is None:  # auto
        stiffness = auto_slide_stiffness(scene)
    nd = int(assembled.inverse_mass.size)  # after the tubes' DOF and the plate's
    table = slider_table([int(d) for d in ends], list(range(nd, nd + ends.size)),
                         g.top_slide_force / n, stiffness / n)
    return grow_massless_dof(assembled, ends.size), table


def placed_state(scene: Scene, s: Dem3dSetup, positions: np.ndarray | None = None
                 ) -> Dem3dState:
    """The placed chain at rest (``positions``, or the holder's bead centres), the tubes in
    their reference, and the striker's face touching the top bead at the impact speed."""
    pos = s.holder.beads if positions is None else np.asarray(positions, float)
    n = pos.shape[0]
    state = dem3d_state(pos, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(2),
                        s.assembled.inverse_mass.size, s.assembled.tube_elems,
                        visco_state3d(s.model.elem_nodes.shape[0], s.model.arms)
                        if s.model.arms.shape[0] else None)
    _strike(scene, s, state)
    return state


def _strike(scene: Scene, s: Dem3dSetup, state: Dem3dState) -> None:
    """The striker's face on the top bead at the impact speed: the flat face at the bead's
    top, a ball (Dem3dModel.striker_radius R_s) touching it along its guide, the chain's
    axis: its lowest point lower by (R_s + R) - sqrt((R_s + R)^2 - r^2) for the bead's
    distance r from the axis (0, the flat face's height, for a bead on it). A free end
    (far_end: free) has no sensor face: one infinitely far below never closes (dem-fe's
    models.dem.at_impact; core.contact3d.sphere_face3d's overlap there is -inf, its force 0)."""
    if scene.free_end:
        state.sensor_cap[CAP_DISPLACEMENT] = -np.inf
    top = state.pos[0, 1] + s.model.beads[0, 2]
    reach = s.model.striker_radius + s.model.beads[0, 2]
    if s.model.striker_radius > 0.0:
        r2 = state.pos[0, 0] ** 2 + state.pos[0, 2] ** 2
        top -= r2 / (reach + np.sqrt(reach * reach - r2))  # the lift, without cancellation
    state.striker[:] = (top, -scene.striker.impact_velocity)


def _frictionless(s: Dem3dSetup) -> Dem3dModel:
    """The model with friction off: the settle's potential has none (dem-fe's neither)."""
    flags = s.model.flags.copy()
    flags[FLAG3_FRICTION] = 0
    return s.model._replace(flags=flags)


# the settle's out-of-balance force, over a bead's weight, at which the chain is at rest
SETTLE_TOLERANCE = 1e-9
SETTLE_MAX_STEPS = 2_000_000
SETTLE_STEP_GROWTH = 10.0  # FIRE's largest step over the first (Bitzek et al.'s dt_max)


def settle_fire(scene: Scene, s: Dem3dSetup, state: Dem3dState, dt: float,
                tolerance: float = SETTLE_TOLERANCE, max_steps: int = SETTLE_MAX_STEPS
                ) -> dict:
    """``settle``'s equilibrium by another method, FIRE from steps of dt (up to
    SETTLE_STEP_GROWTH dt; core.dem3d_settle): an independent check of it, ten to a
    hundred times slower (docs/model.md section 15.9). In place, then the striker's face on
    the top bead at the impact speed. Returns diagnostics; raises ValueError where FIRE
    does not converge."""
    model = _frictionless(s)
    if s.model.top_plate.size:  # nor the plate's condensation
        raise ValueError("dem3d settle: FIRE: expected no guides.top_plate (the check does "
                         "not move the plate's slaves)")
    if model.ties.size:  # nor the ties (core.tie3d)
        raise ValueError("dem3d settle: FIRE: expected no guides.ties (the check does not "
                         "hold the ties' springs)")
    if model.top_slider.size:  # core.dem3d_settle's FIRE has no stick springs
        raise ValueError("dem3d settle: FIRE: expected no guides.top_slide_force (the check "
                         "does not hold the top sliders' springs)")
    weight = float(s.model.beads[:, 0].min() * scene.gravity_along)
    if scene.gravity_angle != 0.0:  # a tilted chain: a bead's whole weight (as ``settle``'s)
        weight = float(s.model.beads[:, 0].min() * scene.gravity)
    if weight <= 0.0:  # the held force alone: the residual's scale (as ``settle``'s)
        weight = float(s.model.precompression)
    if weight <= 0.0:
        raise ValueError(NOTHING_TO_SETTLE)
    if scene.free_end:
        raise ValueError(FREE_END_UNSETTLED)
    rotation = np.arange(s.assembled.inverse_mass.size) % DOF_PER_NODE >= 3
    status, steps, residual = relax_dem3d(model, state, dt, SETTLE_STEP_GROWTH * dt,
                                          max_steps, tolerance, weight,
                                          float(s.model.elem[:, E3_L].max()), rotation)
    if status != SETTLE_OK:
        raise ValueError(f"dem3d settle: FIRE left an out-of-balance force of "
                         f"{residual:.3g} bead weights after {steps} steps, expected below "
                         f"{tolerance:g}")
    _strike(scene, s, state)
    return {"settle_steps": steps, "settle_residual": residual}


class _Static3d:
    """The frictionless static problem of the 3-D holder at a fraction of gravity, for
    models.settle's Newton continuation (the same interface as its 2-D ``_Static``).

    Unknowns z = (bead centres, free tube DOF); r(z) = the bead forces and tube nodal forces
    of ``dem3d_forces`` at zero velocity = -dPi/dz, Pi = Hertz energy + tube strain +
    gravity (on a tilted chain its lateral part m g_l x too, and the held
    precompression's F0 y_1, both ramped with gravity) (+ the top
    sliders' stick springs, their slips held: the settle never slips, so the settled
    preload of a top end is the spring's, as dem-fe's); the Hessian by coloured
    finite differences on the coupling pattern (a bead with itself and its neighbours, each
    element's twelve DOF, each bead with its contact element on each tube). ``laws``,
    ``tube_laws``: the pair and the bead-tube contacts' laws on their loading curves, as
    models.settle's 2-D problem takes them (each evaluation from a zero law state; Pi holds
    their stored energy plus the work of yielding)."""

    def __init__(self, scene: Scene, s: Dem3dSetup, state: Dem3dState,
                 laws: Chain1dLaws | None = None, tube_laws: Chain1dLaws | None = None):
        self.s, self.x, self.laws, self.tube_laws = s, state, laws, tube_laws
        self.n = n = scene.beads.count
        self.model = _frictionless(s)
        nd = s.assembled.inverse_mass.size
        self.work = dem3d_work(n, s.model.tube_elems.shape[0], nd)
        self.zero, self.zero_d = np.zeros((n, 3)), np.zeros(nd)
        self.weights = s.model.beads[:, 0] * scene.gravity_along
        # the held precompression on bead 1, ramped with gravity (2-D's ``_Static.steady``)
        self.held = float(s.model.precompression)
        # a tilted chain's lateral weights along -x, ramped with gravity (2-D's
        # ``_Static.steady``); None: a vertical chain (the operations as before)
        lateral = s.model.gravity_lateral
        self.lateral = None if lateral == 0.0 else s.model.beads[:, 0] * lateral
        # the residual's scale: the heaviest bead's whole weight, or the held force where
        # gravity is off (the 2-D settles')
        self.weight = load_scale(scene, s.model.beads[:, 0])
        # the tubes' moving DOF and the plate's (its slaves follow it: ``put``)
        self.plate = s.model.top_plate
        self.free = np.union1d(np.flatnonzero(s.assembled.inverse_mass > 0.0),
                               plate_free_dof(self.plate))
        size = 3 * n + self.free.size
        rotation = np.zeros(size, dtype=bool)
        rotation[3 * n:] = self.free % DOF_PER_NODE >= 3
        self.step = np.where(rotation, 1e-8, 1e-10)  # finite-difference steps: m, and rad
        self.scale = np.where(rotation, float(s.model.elem[:, E3_L].max()), 1.0)
        self.col = np.full(nd, -1, dtype=np.int64)
        self.col[self.free] = 3 * n + np.arange(self.free.size)
        self.size = size
        self.frac = 1.0
        self.evaluations = 0
        self._plan_key = None
        self._plan_value = ()
        # the laws passed even when None: the integrator's types, one compilation; through
        # the compiled entry (no type resolution of the structs at each call)
        self._force_args = (self.model, self.x.pos, self.zero, self.zero, self.zero,
                            self.zero, np.inf, 0.0, 0.0, self.x.tube_dof, self.zero_d,
                            self.zero_d, self.x, 0.0, self.work, self.laws, self.tube_laws)
        self._forces = compiled_entry(dem3d_forces, *self._force_args)

    def z(self) -> np.ndarray:
        return np.concatenate([self.x.pos.ravel(), self.x.tube_dof[self.free]])

    def put(self, z: np.ndarray) -> None:
        self.x.pos[:] = z[:3 * self.n].reshape(self.n, 3)
        self.x.tube_dof[self.free] = z[3 * self.n:]
        if self.plate.size:  # the tubes' top ends follow the plate
            plate_place(self.plate, self.x.tube_dof)

    def _evaluate(self, z: np.ndarray) -> None:
        self.put(z)
        for t in (self.laws, self.tube_laws):  # the loading curve at every call
            if t is not None:
                t.state[:] = 0.0
        self._forces(*self._force_args)
        if self.model.top_slider.size:  # the stick springs, never slipping (dem-fe's settle)
            slider_forces(self.model.top_slider, self.x.tube_dof, self.work.tube_force, False)
        if self.model.ties.size:  # the ties' springs (core.tie3d)
            tie_forces(self.model.ties, self.x.tube_dof, self.work.tube_force)
        if self.plate.size:  # the slaves' forces onto the plate, its springs
            plate_forces(self.plate, self.x.tube_dof, self.work.tube_force)
        self.evaluations += 1

    def force(self, z: np.ndarray) -> np.ndarray:
        self._evaluate(z)
        fb = self.work.bead_force
        fb[:, 1] += (1.0 - self.frac) * self.weights  # the part of gravity not yet on
        if self.held > 0.0:  # and of the held force
            fb[0, 1] += (1.0 - self.frac) * self.held
        if self.lateral is not None:  # and of the lateral weights
            fb[:, 0] += (1.0 - self.frac) * self.lateral
        return np.concatenate([fb.ravel(), self.work.tube_force[self.free]])

    def energy(self, z: np.ndarray) -> float:
        self._evaluate(z)
        out = np.zeros(ENERGY3_ENTRIES)
        dem3d_energy(self.model, self.x, self.work, np.zeros(6), out, self.laws,
                     self.tube_laws)
        pi = out[ENERGY3_HERTZ] + out[ENERGY3_TUBE_STRAIN] + out[ENERGY3_GRAVITY] + sum(
            plastic_total(t) for t in (self.laws, self.tube_laws) if t is not None)
        if self.held > 0.0:  # the held force's part not on (its potential F0 y_1 is in Pi)
            pi -= (1.0 - self.frac) * self.held * float(z[1])
        if self.lateral is not None:  # the lateral weights' part not on (m g_l x is in Pi)
            pi -= (1.0 - self.frac) * float(self.lateral @ z[0:3 * self.n:3])
        return pi - (1.0 - self.frac) * float(self.weights @ z[1:3 * self.n:3])

    def levenberg_scale(self, hess) -> np.ndarray:
        return levenberg_scale(hess, self.scale != 1.0)

    def overlaps(self, z: np.ndarray) -> np.ndarray:
        """Bead-bead overlaps (m; negative: open) and the last bead's on the sensor (its
        face at the cap's displacement)."""
        p = z[:3 * self.n].reshape(self.n, 3)
        radius = self.s.model.beads[:, 2]
        return np.append((radius[:-1] + radius[1:]) - np.linalg.norm(np.diff(p, axis=0),
                                                                      axis=1),
                         radius[-1] - (p[-1, 1] - self.x.sensor_cap[CAP_DISPLACEMENT]))

    def gap(self, z: np.ndarray) -> float:
        return float(-self.overlaps(z)[:-1].min(initial=np.inf))

    def pattern(self) -> sparse.csr_matrix:
        n, t = self.n, self.s.model.tube_elems.shape[0]
        b = np.arange(n)
        own = np.column_stack([3 * b, 3 * b + 1, 3 * b + 2])
        cliques = [own, np.hstack([own[:-1], own[1:]])]
        elem_nodes = self.s.model.elem_nodes

        def dof(nodes):  # (m, k) nodes -> (m, 6k) unknowns
            d = DOF_PER_NODE * nodes[:, :, None] + np.arange(DOF_PER_NODE)
            return self.col[d.reshape(nodes.shape[0], -1)]

        cliques.append(dof(elem_nodes))
        contact = self.x.tube_element.reshape(n, t)
        for k in range(t):
            cliques.append(np.hstack([own, dof(elem_nodes[contact[:, k]])]))
        if self.plate.size:
            cliques.append(self._plate_clique(dof, contact))
        if self.model.ties.size:  # each tie's two nodes (core.tie3d)
            cliques.append(dof(self.model.ties[:, :2].astype(np.int64) // DOF_PER_NODE))
        return clique_pattern(cliques, self.size)

    def _plate_clique(self, dof, contact: np.ndarray) -> np.ndarray:
        """The plate's unknowns with those its slaves (the tubes' top nodes) couple to: the
        DOF of the elements at the slaves and the beads in contact with those elements."""
        elem_nodes = self.s.model.elem_nodes
        top = np.flatnonzero(np.isin(elem_nodes, top_plate_slaves(self.plate)).any(axis=1))
        beads = np.flatnonzero(np.isin(contact, top).any(axis=1))
        unknowns = [self.col[plate_free_dof(self.plate)], dof(elem_nodes[top]).ravel(),
                    3 * beads, 3 * beads + 1, 3 * beads + 2]
        return np.unique(np.concatenate(unknowns))[None, :]

    def hessian(self, z: np.ndarray, r: np.ndarray):
        key = self.x.tube_element.tobytes()
        if self._plan_key != key:
            self._plan_key, self._plan_value = key, fd_plan(self.pattern(), self.step)
        return fd_hessian(self, z, r, self._plan_value, self.step)


LOOSE_STEPS = 8  # a loose holder's clearance is opened in this many equal steps (at most)
# m: a gap below this is a snug holder (the gravity ramp as before): reach - R - R_G of a
# zero clearance rounds to ~1e-19 m, and a nanometre is far below the contacts' µm overlaps
LOOSE_MIN = 1e-9


def loose_gap(s: Dem3dSetup) -> float:
    """m: the radial gap between the largest bead and every tube in the placed holder
    (Holder3D.reach - R - R_G; above LOOSE_MIN: a loose holder, guides.clearance > 0)."""
    return float(s.holder.reach - s.model.beads[:, 2].max() - s.model.tube_radius.max())


class _Opening:
    """A loose holder's static problem as models.settle's continuation sees it, the
    "fraction" the part of the clearance opened (gravity all on): the tubes' contact radius
    r + (1 - fraction) gap, so fraction 0 is the snug holder (every bead touching every
    tube at placement) and 1 the real one (exactly r). Why: from the placed chain in a loose
    holder no bead touches a tube, and a curved chain of beads on normal contacts alone is a
    mechanism (its Hessian indefinite across the chain, its compression a negative lateral
    stiffness), so Newton's first load step wanders (docs/model.md section 15.9)."""

    def __init__(self, p: _Static3d, tube_radius: np.ndarray, gap: float):
        self.p, self.radius, self.gap_m = p, tube_radius, gap
        self._frac = 0.0

    def __getattr__(self, name: str):
        return getattr(self.p, name)

    @property
    def frac(self) -> float:
        return self._frac

    @frac.setter
    def frac(self, value: float) -> None:
        self._frac = value
        r = self.radius if value == 1.0 else self.radius + (1.0 - value) * self.gap_m
        self.p.model = self.p.model._replace(tube_radius=r.copy())


def _unsettled_hint(scene: Scene) -> str:
    """The way out of a failed 3-D settle: a curved chain with no load along it (horizontal,
    no precompression) has nothing to hold it in its curve, which a held force gives;
    otherwise the placed chain (no settle)."""
    if scene.offset != 0.0 and scene.gravity_along <= 0.0 and (
            scene.striker.precompression <= 0.0):
        return ("; a curved chain with no load along it (horizontal, no "
                "striker.precompression) has nothing holding it in its curve: set "
                "striker.precompression, or solver.settle: false")
    return "; set solver.settle: false to start from the placed chain"


# with no gravity (along or across the chain) and no held force there is nothing to settle under
NOTHING_TO_SETTLE = ("dem3d settle: expected gravity (along or across the chain) or a "
                     "precompression (striker.precompression)")
# nor with a free end: nothing below holds the chain against its load
FREE_END_UNSETTLED = ("dem3d settle: expected far_end: wall (a free end has no static state "
                      "under gravity or a precompression)")

# the contact searches' warm starts and the open-pair skip's bookkeeping, which every force
# evaluation moves
_SEARCH_FIELDS = ("tube_element", "tube_xi", "tube_revisit", "travel")
# the state arrays the settle writes (all but the striker's, which _strike sets after it)
_SETTLED_FIELDS = ("pos", "vel", "spin", "tube_dof", "tube_vel", "tan_pairs", "tan_tubes",
                   "tube_element", "tube_xi", "tube_revisit", "travel", "sensor_cap")


def settle(scene: Scene, s: Dem3dSetup, state: Dem3dState,
           laws: Chain1dLaws | None = None, tube_laws: Chain1dLaws | None = None) -> dict:
    """``state`` moved to the static equilibrium under gravity (on a tilted chain its part
    across the chain too, Dem3dModel.gravity_lateral, pressing the beads towards -x) and the
    held precompression F0 (Dem3dModel.precompression, on bead 1 along the chain; at g = 0
    under F0 alone; a horizontal chain under its lateral weights and F0, if any) by
    models.settle's Newton continuation (frictionless, the striker away), in place, on a
    fixed sensor face; with the sensor cap, then the cap compressed by the chain's weight
    and F0 and the chain in equilibrium on it (models.settle.sensor_cap_rounds, dem-fe's
    fixed point); then the striker's face on the top bead at the impact speed. ``laws``
    and ``tube_laws`` (the pair and the bead-tube contacts' laws, None: Hertz) are left in
    the states the settled overlaps imply. Returns diagnostics; raises ValueError where the
    load path ends or the residual stays above models.settle's acceptance.

    Cached per process in models.settle's store (a sweep's strikers share one settle, as on
    dem-fe), on everything the static problem reads (``_settle_key``), for a placed state:
    a hit copies the stored state (or raises the stored failure)."""
    if (scene.gravity_along <= 0.0 and s.model.gravity_lateral <= 0.0
            and s.model.precompression <= 0.0):
        raise ValueError(NOTHING_TO_SETTLE)
    if scene.free_end:  # the config refuses it (nothing below holds the chain up)
        raise ValueError(FREE_END_UNSETTLED)
    placed = (np.array_equal(state.pos, s.holder.beads) and not state.tube_dof.any()
              and not state.sensor_cap.any())
    key = _settle_key(scene, s, state, laws, tube_laws) if placed else None
    got = recall(key) if key is not None else None
    if isinstance(got, str):
        raise ValueError(got)
    if got is not None:
        arrays, law_states, diag = got
        for name, value in zip(_SETTLED_FIELDS, arrays, strict=True):
            getattr(state, name)[:] = value
        for t, value in zip((laws, tube_laws), law_states, strict=True):
            if t is not None:
                t.state[:] = value
        _strike(scene, s, state)
        return {**diag, "settle_cached": 1}
    try:
        diag = _settle(scene, s, state, laws, tube_laws)
    except ValueError as err:
        if key is not None:
            remember(key, str(err))
        raise
    if key is not None:
        remember(key, (tuple(getattr(state, name).copy() for name in _SETTLED_FIELDS),
                       tuple(None if t is None else t.state.copy() for t in (laws, tube_laws)),
                       diag))
    return {**diag, "settle_cached": 0}


def _settle_key(scene: Scene, s: Dem3dSetup, state: Dem3dState, laws: Chain1dLaws | None,
                tube_laws: Chain1dLaws | None) -> tuple:
    """Everything the 3-D static problem reads: the placed beads, the bodies, the contacts'
    Hertz coefficients, the tubes (their element table, connectivity, radii and which DOF
    move), the laws' rows, gravity along and across the chain, the held precompression and
    the sensor cap. Damping and friction are left out: the settle is frictionless at rest."""
    m = s.model
    h = hashlib.sha256()
    for a in (state.pos, m.beads, m.pairs[:, LAW3_HERTZ], m.tube_pairs[:, LAW3_HERTZ], m.elem,
              m.elem_nodes, m.tube_radius, m.inverse_mass, m.flags, m.top_slider, m.top_plate,
              m.ties):
        h.update(np.ascontiguousarray(a).tobytes())
    for t in (laws, tube_laws):
        h.update(b"-" if t is None else np.ascontiguousarray(t.law).tobytes()
                 + np.ascontiguousarray(t.params).tobytes())
    return ("dem3d", h.hexdigest(), scene.gravity_along, m.gravity_lateral, m.precompression,
            m.sensor_stiffness, m.sensor_cap_mass)


def _settle(scene: Scene, s: Dem3dSetup, state: Dem3dState, laws: Chain1dLaws | None,
            tube_laws: Chain1dLaws | None) -> dict:
    """``settle``'s solve, uncached."""
    state.vel[:] = state.spin[:] = state.tube_vel[:] = 0.0
    state.tan_pairs[:] = state.tan_tubes[:] = 0.0
    state.sensor_cap[:] = 0.0
    p = _Static3d(scene, s, state, laws, tube_laws)
    placed = p.z()
    hertz = s.model.pairs[:, LAW3_HERTZ]
    n = p.n
    above = np.cumsum(s.model.beads[:, 0])
    held = s.model.precompression

    def guess(frac: float) -> np.ndarray:  # the 1-D preload at this fraction
        if held > 0.0:  # contact c carries the beads above it and the held force (2-D's)
            below = ((above * scene.gravity_along + held) * frac / hertz[1:]) ** (2 / 3)
        else:  # the operations as before F0
            below = (above * (frac * scene.gravity_along) / hertz[1:]) ** (2 / 3)
        z = placed.copy()
        z[1:3 * n:3] -= np.cumsum(below[::-1])[::-1]
        return z

    radius = float(s.model.beads[:, 2].max())
    rest = _rest_start(scene, s, p, placed, laws, tube_laws)
    if rest is not None:  # unequal radii, curved: from the rigid beads' rest state in the
        # real holder (its gaps the smaller beads'), pressed into the contacts
        z, res, iterations, steps, collapse = load_continuation(
            p, rest, 1.0 / RAMP_STEPS, RAMP_ITERATIONS, radius)
        res = float(res / p.weight)
        if collapse is not None or not np.isfinite(res) or res > static_accept(n):
            where = ("" if collapse is None or collapse[0] >= 1.0
                     else f", the load path ending at {100 * collapse[0]:.2g}% of the load")
            raise ValueError(f"dem3d settle: no static equilibrium found for this curved "
                             f"chain of unequal radii from the rigid beads' rest state "
                             f"(residual {res:.3g} bead weights after {iterations} Newton "
                             f"iterations{where}){_unsettled_hint(scene)}")
        return _settled(scene, s, state, p, z, res, iterations, steps)
    gap = loose_gap(s)
    if gap > LOOSE_MIN:  # a loose holder: gravity on in the snug one, then the gap opened
        p.model = p.model._replace(tube_radius=s.model.tube_radius + gap)
    z, res, iterations, steps, collapse = load_continuation(
        p, guess, 1.0 / RAMP_STEPS, RAMP_ITERATIONS, radius)
    if gap > LOOSE_MIN and collapse is None:
        opening, snug = _Opening(p, s.model.tube_radius, gap), z
        z, res, more, more_steps, collapse = load_continuation(
            opening, lambda _frac: snug, 1.0 / LOOSE_STEPS, RAMP_ITERATIONS, radius)
        iterations, steps = iterations + more, steps + more_steps
        where = "" if collapse is None else (
            f" opening the {gap * 1e6:.3g} um clearance, at {collapse[0] * gap * 1e6:.3g} um")
    elif gap > LOOSE_MIN:
        where = f" in the snug holder at {collapse[0]:.3g} of gravity"
    else:
        where = ""
    res = float(res / p.weight)
    if collapse is not None or not np.isfinite(res) or res > static_accept(n):
        raise ValueError(f"dem3d settle: no static equilibrium found{where} (residual "
                         f"{res:.3g} bead weights after {iterations} Newton iterations)"
                         f"{_unsettled_hint(scene)}")
    return _settled(scene, s, state, p, z, res, iterations, steps)


def _settled(scene: Scene, s: Dem3dSetup, state: Dem3dState, p: _Static3d, z: np.ndarray,
             res: float, iterations: int, steps: int) -> dict:
    """The solution ``z`` in ``state``, the sensor cap under it, the striker on it, and the
    settle's diagnostics, with its Hessian's non-positive modes (models.settle's
    negative_modes; 0: a minimum of the energy)."""
    # the Hessian's perturbed evaluations move the contact searches' warm starts: restored,
    # so that the state at the solution is the one the settle left (the same bits)
    search = [getattr(state, name).copy() for name in _SEARCH_FIELDS]
    hess, _colours = p.hessian(z, p.force(z))
    negative = negative_modes(hess)
    for name, saved in zip(_SEARCH_FIELDS, search, strict=True):
        getattr(state, name)[:] = saved
    p.force(z)  # the state at the solution, not perturbed
    diag = {"settle_residual": res, "settle_iterations": iterations,
            "settle_load_steps": steps, "settle_evaluations": p.evaluations,
            "settle_negative_modes": negative}
    if scene.sensor_spring:  # raises models.base.SimulationError where Newton fails there
        diag.update(sensor_cap_rounds(scene, p, state.sensor_cap))
    _strike(scene, s, state)
    return diag


def _rest_start(scene: Scene, s: Dem3dSetup, p: _Static3d, placed: np.ndarray,
                laws: Chain1dLaws | None, tube_laws: Chain1dLaws | None):
    """A curved chain of unequal radii's first guess (docs/model.md section 15.9), as the
    2-D settle's (models.settle ``_settle``, its ``loose`` branch): the rigid beads' rest
    state in the undeformed holder (geometry.resting_placement, SLSQP: each bead's
    clearance the 3-D holder's own, geometry3d.plane_gaps; the potential the beads' weights
    along the chain and the held force on bead 1), which lies in the bending plane: the
    holder is symmetric about z = 0 (each side's tubes at +-theta, gravity and the held
    force in the plane). Its centres' x, y replace the placed chain's, z kept (0, or
    beads.out_of_plane's profile: the imperfection stays in the start, and Newton finds
    where it rests; the level adds beads.out_of_plane after the settle, so its start is in
    the plane); each load step's guess presses it into its contacts at that fraction
    (models.settle.pressed_shift, the 2-D rule): a pair's and the sensor's law at the rest
    force, a tube row's force F shared by the side's two tubes, each F / (2 cos phi_i),
    closing the in-plane gap by its overlap / cos phi_i (cos phi_i = sqrt((R_i + R_G)^2 -
    d^2 sin^2 theta) / (R_i + R_G), the contact's angle to the plane), less the overlap the
    kernel's contact already sees there at rest (its tubes' cubic centre lines part from
    the exact axes the rest state touches where an inner tube turns tight). No start but
    the 1-D preload (None) for equal radii, a straight chain, or no load along the chain
    (horizontal, nothing held: the centre line, as before, and its hint). A tilted chain's
    weights across it (m g sin of the tilt, towards -x) are in the rest state's potential
    too. Raises ValueError
    where the rest state's foot folds (FOOT_FOLDS)."""
    radius = scene.beads.radius
    n = p.n
    loads = rest_loads(scene, s.model.beads[:, 0])
    if loads is None:
        return None
    g = scene.guides
    gaps = plane_gaps(s.holder, radius, n, g.radius)
    rest = resting_placement(g.shape, scene.offset, n, radius, g.radius, g.clearance,
                             s.holder.height, loads[0], gaps=gaps, lateral=loads[1])
    beside = folded_foot(rest, p.weight)
    if beside is not None:
        raise ValueError(FOOT_FOLDS.format(head="dem3d settle", bead=beside, n=n,
                                           level="dem3d-fe does"))
    t = len(s.tubes)
    out = s.holder.reach * math.sin(s.holder.tube_angle)  # the tubes' z, d sin(theta)
    wide = s.model.beads[:, 2] + g.radius
    cos_phi = np.sqrt(wide * wide - out * out) / wide
    sides = 2 if out > 0.0 else 1  # the tubes a bead touches on one side
    # each bead's overlap with a side's tubes at the rest state as the kernel's contact
    # sees them (its cubic centre lines, not the exact axes the rest state touches: they
    # part where the inner tubes turn tight, near the fold), taken off the press
    start = placed.copy()
    start[:3 * n].reshape(n, 3)[:, :2] = rest.centres
    probe = start.copy()
    probe[:3 * n].reshape(n, 3)[:, 2] = 0.0  # in the plane (beads.out_of_plane's aside)
    p.force(probe)
    seen = p.work.tube_delta.reshape(n, t)
    first = {side: next(k for k, line in enumerate(s.holder.tubes) if line.side == side)
             for side in (-1, 1)}
    offset = {side: seen[:, k].copy() for side, k in first.items()}

    def closure(kind: int, bead: int, force: float, side: int) -> float:
        if kind in (REST_PAIR, REST_FACE):
            c = bead + 1 if kind == REST_PAIR else n
            law, row = ((BY_ID[int(laws.law[c])], laws.params[c]) if laws is not None else
                        (HERTZ_LAW, HERTZ_LAW.coefficient_row(s.model.pairs[c, LAW3_HERTZ])))
            return law.overlap_at_force(row, force)
        c = bead * t  # every tube of a bead has its law (holder_setup)
        law, row = ((BY_ID[int(tube_laws.law[c])], tube_laws.params[c])
                    if tube_laws is not None else
                    (HERTZ_LAW, HERTZ_LAW.coefficient_row(s.model.tube_pairs[c, LAW3_HERTZ])))
        return (law.overlap_at_force(row, force / (sides * cos_phi[bead]))
                - float(offset[side][bead])) / cos_phi[bead]

    def guess(frac: float) -> np.ndarray:
        z = start.copy()
        shift = pressed_shift(rest, frac, closure)
        if shift is not None:
            z[:3 * n].reshape(n, 3)[:, :2] += shift.reshape(n, 2)
        return z

    return guess


__all__ = ["Dem3dSetup", "holder_setup", "placed_state", "settle", "settle_fire",
           "tube_lambda"]
