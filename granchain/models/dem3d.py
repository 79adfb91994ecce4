"""dem3d-fe: the four-tube holder in three dimensions (docs/model.md section 15.11; issue 26).

scene -> models.dem3d_setup (the assembly's laws, geometry3d's tubes as core.beam3d 3-D
beams, each bead-tube contact one tube's elliptical Hertz law) -> settle (models.dem3d_setup:
the Newton continuation of models.settle on the 3-D static problem, under gravity (along
the chain and, tilted by gravity_angle, across it) and the held precompression
striker.precompression; the sensor cap, if any, under the chain's
weight and the held force) -> the out-of-plane imperfection (beads.out_of_plane) added to the
settled chain -> core.dem3d's velocity Verlet -> RunResult, with the histories the 2-D
levels store (granchain.histories, kernel DEM3D; sensor_signal with the cap) and the 3-D
ones: the deflection out of the plane, each bead's z, the tubes' strain energy
by mechanism.

The numerics are dem-fe's (models.dem_plan: the dt rule, t_end: auto, the samples and the
slow phase's longer step), with the built tubes' highest frequency and first bending period.
guides.out_of_plane: fixed holds every tube node in its plane (the reduction to dem-fe);
free lets the tubes bend, twist and spread out of it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from granchain import probes
from granchain.core import load_kernel
from granchain.core.beam import held_mass
from granchain.core.beam3d import (
    DOF_PER_NODE,
    STRAIN3_AXIAL,
    STRAIN3_BENDING_IN_PLANE,
    STRAIN3_BENDING_OUT_OF_PLANE,
    STRAIN3_TORSION,
)
from granchain.core.dem3d import integrate_dem3d
from granchain.core.status import STATUS_LEFT_HOLDER, STATUS_OK
from granchain.core.structs import chain_laws_state, hertz_laws_state
from granchain.core.structs3d import (
    ENERGY3_BEAD_ROTATION,
    ENERGY3_BEAD_TRANSLATION,
    ENERGY3_CAP_KINETIC,
    ENERGY3_CAP_SPRING,
    ENERGY3_DISSIPATED_NORMAL,
    ENERGY3_DISSIPATED_RAYLEIGH,
    ENERGY3_DISSIPATED_SLIDING,
    ENERGY3_DISSIPATED_TANGENTIAL,
    ENERGY3_DISSIPATED_TOP_SLIDER,
    ENERGY3_DISSIPATED_VISCOELASTIC,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_SPRING,
    ENERGY3_STRIKER,
    ENERGY3_TUBE_KINETIC,
    ENERGY3_TUBE_STRAIN,
    LAW3_HERTZ,
    LAW3_TSUJI,
    MONITOR3_ENTRIES,
    MONITOR3_IN_PLANE,
    MONITOR3_OUT_OF_PLANE,
    Dem3dHistories,
    Dem3dRun,
    Dem3dStates,
    dem3d_histories,
    dem3d_states,
)
from granchain.core.tie3d import (
    TIE3_DOF_A,
    TIE3_DOF_B,
    TIE3_STIFFNESS,
    tie_bound,
    tie_stiffness,
)
from granchain.core.top_plate import (
    PLATE3_DOF,
    PLATE3_Y,
    TS_COUNT,
    TS_SLIDER0,
    TS_STIFFNESS,
    plate3d_bound,
    plate_free_dof,
    plate_inverse_mass,
    plate_reduction,
    stick_bound,
)
from granchain.core.tube_contact import holder_crossing
from granchain.energy import by_contact_meta
from granchain.geometry3d import out_of_plane_profile
from granchain.histories import pack
from granchain.models.base import (
    RunResult,
    SimulationError,
    chain_laws,
    check_step_budget,
    state_rows,
)
from granchain.models.dem import _viscoelastic_frequencies, budget_hint, failure_message
from granchain.models.dem3d_setup import Dem3dSetup, holder_setup, placed_state, settle
from granchain.models.dem_plan import plan
from granchain.models.plan import RunPlan
from granchain.models.registry import LEVELS
from granchain.scene import Scene, impact_energy

LEVEL = "dem3d-fe"


def setup(scene: Scene) -> Dem3dSetup:
    """The scene's holder (models.dem3d_setup.holder_setup): the tubes held in their planes
    for guides.out_of_plane: fixed, rigid for guides.rigid; the beads placed in the plane
    (their imperfection is added after the settle: ``simulate``)."""
    return holder_setup(scene, in_plane=scene.guides.out_of_plane == "fixed",
                        rigid=scene.guides.rigid)


def frequencies(scene: Scene, s: Dem3dSetup) -> tuple[float, float]:
    """(rad/s, s): Irons' bound on the tubes' highest frequency (the largest of any tube's
    elements, or a top slider's stick spring on its top node: core.top_plate.stick_bound)
    and the first bending period of the slowest tube (0 for rigid tubes, whose plan has no
    guide period). The period is the tubes' own, with the sliders sliding (no stick
    spring), as dem-fe's t_end takes it. With a top plate the period is the coupled
    structure's (``coupled_modes``) and the bound has the plate's own spring-mass
    frequencies and a slider's stick spring on the plate's y. Viscoelastic tubes (built
    with E_inf) as dem-fe's guides: the bound at the instantaneous modulus, the mode at the
    storage modulus of its own frequency."""
    if scene.guides.rigid:
        return 0.0, 0.0
    bound = max(tube.max_frequency_bound() for tube in s.tubes)
    if s.plate is not None:  # one structure: the tubes clamped to the plate (15.13)
        lowest = coupled_modes(s)[0][0]
        bound = max(bound, plate3d_bound(s.plate))
    elif s.model.ties.size:  # one structure: the tubes tied (15.15)
        lowest = coupled_modes(s)[0][0]
    else:
        lowest = min(float(tube.eigen(1)[0][0]) for tube in s.tubes)
    lowest, bound = _viscoelastic_frequencies(scene.guides.material, lowest, bound)
    slider = s.model.top_slider
    if s.plate is not None and slider.size:  # the stick spring on the plate's y
        held = (s.plate.coupled_mass[PLATE3_Y, PLATE3_Y] if s.model.mass_cholesky.size == 0
                else 1.0 / plate_inverse_mass(s.plate.table)[PLATE3_Y, PLATE3_Y])
        bound = max(bound, math.sqrt(slider[TS_STIFFNESS] / held))
    else:  # on the mass its DOF alone carries, 1 / (M^-1)_aa (core.beam.held_mass: the
        # diagonal when lumped; with consistent mass M_aa would overstate it)
        held = [int(slider[TS_SLIDER0 + 2 * j]) for j in range(int(slider[TS_COUNT]))
                ] if slider.size else []
        bound = max(bound, stick_bound(slider, held_mass(s.model.mass_diagonal,
                                                         s.model.mass_cholesky, held)))
    if s.model.ties.size:  # each tie on its two nodes' held masses (core.tie3d.tie_bound)
        ties = s.model.ties
        nodes = ties[:, [TIE3_DOF_A, TIE3_DOF_B]].astype(np.int64).ravel()
        held = [int(d) + a for d in nodes for a in range(3)]
        bound = max(bound, tie_bound(ties, held_mass(s.model.mass_diagonal,
                                                     s.model.mass_cholesky, held)))
    return bound, 2.0 * math.pi / lowest if lowest > 0.0 else 0.0


def coupled_modes(s: Dem3dSetup, count: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The lowest ``count`` angular frequencies (rad/s) and mode shapes (the tubes' and the
    plate's DOF) of the tubes and the top plate as one structure: the tubes' K and M with
    the plate's springs and own mass, reduced by core.top_plate.plate_reduction (the
    tubes' moving DOF and the plate's; the slaves through T_s; the top sliders sliding);
    with ties (core.tie3d) their springs in K; ties without a plate: the tubes' moving
    DOF."""
    from scipy import sparse
    from scipy.linalg import eigh

    from granchain.core.beam import DENSE_EIGEN_MAX, eigsh_lowest

    plate = s.plate
    ks, ms = [t.stiffness for t in s.tubes], [t.mass for t in s.tubes]
    if plate is None:  # the tubes tied (15.15) without a plate
        n = sum(t.n_dof for t in s.tubes)
        free = np.flatnonzero(s.model.inverse_mass[:n] > 0.0)
        t = sparse.identity(n, format="csr")[:, free]
    else:
        n = plate.base + PLATE3_DOF
        ks, ms = [*ks, sparse.diags(plate.stiffness)], [*ms, sparse.csr_matrix(plate.own_mass)]
        free = np.union1d(np.flatnonzero(s.model.inverse_mass[:n] > 0.0),
                          plate_free_dof(plate.table))
        t = plate_reduction(n, free, plate.table)
    k = sparse.block_diag(ks) + tie_stiffness(s.model.ties, n)  # with the ties' springs
    m = sparse.block_diag(ms)
    kr, mr = (t.T @ k @ t).tocsc(), (t.T @ m @ t).tocsc()
    if kr.shape[0] <= DENSE_EIGEN_MAX:
        w2, vec = eigh(kr.toarray(), mr.toarray(), subset_by_index=(0, count - 1))
    else:
        w2, vec = eigsh_lowest(kr, mr, count)  # its fixed start: the same run every time
    return np.sqrt(np.maximum(w2, 0.0)), t @ vec


def run_plan(scene: Scene, s: Dem3dSetup) -> RunPlan:
    """dem-fe's plan (models.dem_plan.plan) with the built tubes' frequencies."""
    bound, period = frequencies(scene, s)
    return plan(scene, LEVELS[LEVEL], bound if bound > 0.0 else None, period)


def monitor(s: Dem3dSetup) -> tuple[np.ndarray, np.ndarray]:
    """(dof, weight) rows MONITOR3_*: the right side's tubes (x > 0) at their nodes nearest
    mid-height, the mean of their global x (in the plane) and of their global z (out of it)
    displacements, from the nodal-frame DOF."""
    right = [k for k, line in enumerate(s.holder.tubes) if line.side > 0]
    dof, weight = [], []
    for k in right:
        tube = s.tubes[k]
        node = int(np.argmin(np.abs(tube.nodes[:, 1] - 0.5 * s.holder.top)))
        first = int(s.assembled.dof_start[k]) + DOF_PER_NODE * node
        frame = tube.node_frames[node]  # rows: the node's axes in global coordinates
        dof.extend(first + a for a in range(3))
        weight.append(np.stack([frame[:, 0], frame[:, 2]]) / len(right))
    rows = np.tile(np.array(dof, dtype=np.int64), (MONITOR3_ENTRIES, 1))
    return rows, np.hstack(weight)


def simulate(scene: Scene) -> RunResult:
    """Run ``scene`` at dem3d-fe (module docstring); base.simulate, the entry point, has
    checked the level and its integrator, the config the scene's keys."""
    s = setup(scene)
    p = run_plan(scene, s)
    dt, n_steps = p.dt, p.steps
    every, slow_every = p.strides["t"], p.strides["t_guide"]
    check_step_budget(scene, n_steps, dt, p.t_end, budget_hint(scene, p))  # before the settle
    x = placed_state(scene, s)
    # the pair and the bead-tube contacts' laws (None: all Hertz, the kernel's Hertz calls
    # alone), left by the settle in the states its overlaps imply, as models.dem does
    laws = chain_laws_state(chain_laws(scene))
    tube_laws = chain_laws_state(s.tube_laws)
    if laws is None and tube_laws is not None:  # Hertz rows: one law variant of the kernel
        laws = hertz_laws_state(s.model.pairs[:, LAW3_HERTZ], s.model.pairs[:, LAW3_TSUJI])
    elif tube_laws is None and laws is not None:
        tube_laws = hertz_laws_state(s.model.tube_pairs[:, LAW3_HERTZ],
                                     s.model.tube_pairs[:, LAW3_TSUJI])
    lam = s.tube_lambda  # per-bead radii: each bead's own (its range: meta holds scalars)
    diag: dict = ({"tube_lambda": lam} if not isinstance(lam, tuple)
                  else {"tube_lambda_min": min(lam), "tube_lambda_max": max(lam)})
    # settled under gravity (along the chain and, tilted, across it: a horizontal chain
    # under its lateral weights) and the held precompression, or the held force alone at
    # g = 0 (dem-fe's rule, models.dem.initial_state; docs/model.md sections 22, 23)
    if scene.solver.settle and (scene.gravity > 0.0 or scene.striker.precompression > 0.0):
        try:
            diag.update(settle(scene, s, x, laws, tube_laws))
        except ValueError as exc:
            raise SimulationError(str(exc)) from None
    bend = scene.beads.out_of_plane
    if bend.on:  # the imperfection, on the settled chain (the settle would straighten it)
        h = s.holder
        x.pos[:, 2] += out_of_plane_profile(h.bead_s, h.height, bend.amplitude, bend.mode)
    rows, weights = monitor(s)
    out = dem3d_histories(p.samples["t"], p.samples["t_guide"], scene.beads.count, rows,
                          weights)
    states = None
    if "t_state" in p.strides:  # state sampling (solver.state_sample_rate): every k-th t
        frames = (None if scene.guides.rigid
                  else np.concatenate([tube.node_frames for tube in s.tubes]))
        states = dem3d_states(p.strides["t_state"] // every, p.samples["t_state"],
                              scene.beads.count, frames)
    e_in = impact_energy(scene)
    run = Dem3dRun(dt, n_steps, every, slow_every, e_in, scene.solver.energy_tolerance,
                   p.switch_step, p.slow_multiple)
    args = (s.model, x, run, out, laws, tube_laws, states)
    kernel_load = load_kernel(integrate_dem3d, *args)
    start = time.perf_counter()
    status, steps, kf, ks = integrate_dem3d(*args)
    wall = time.perf_counter() - start
    if status == STATUS_LEFT_HOLDER:
        raise SimulationError(left_holder_message(s, x, p.time_at(steps)))
    if status != STATUS_OK:
        slow = dt * p.slow_multiple if p.slow_multiple > 1 and steps > p.switch_step else None
        raise SimulationError(failure_message(status, p.time_at(steps), dt, p.dt_max, scene,
                                              slow))
    if p.slow_multiple > 1:
        diag["slow_dt_s"] = dt * p.slow_multiple
    diag["kernel_load_time_s"] = kernel_load
    return _pack(scene, s, p, steps, wall, out, kf, ks, e_in, diag, states)


def left_holder_message(s: Dem3dSetup, x, t_fail: float) -> str:
    """The one line of a run stopped because a bead passed between the two tubes of a side
    (core.status.STATUS_LEFT_HOLDER): which bead, which side, by how much, when."""
    m, bead, side = holder_crossing(x.pos, x.tube_element, x.tube_xi, s.model.tube_sides,
                                    x.tube_dof, s.model.elem_nodes, s.model.elem,
                                    np.zeros(12))
    where = "right" if s.holder.tubes[int(s.model.tube_sides[side, 0])].side > 0 else "left"
    return (f"bead {bead + 1} left the holder at t = {t_fail * 1e3:.4g} ms: its centre passed "
            f"{m * 1e3:.3g} mm beyond the line between the two {where} tubes, which spread "
            f"out of the bending plane; {_ties_held(s)} (docs/validity.md, \"The 3-D "
            "holder\")")


def _ties_held(s: Dem3dSetup) -> str:
    """What held a side's tubes together, for left_holder_message."""
    ties = s.model.ties
    if not ties.size:
        return "the tubes of a side are not tied together (guides.ties)"
    n = int(ties.shape[0]) // s.model.tube_sides.shape[0]
    return (f"{n} tie{'s' if n != 1 else ''} per side of {ties[0, TIE3_STIFFNESS]:g} N/m "
            "did not hold them (guides.ties)")


def _pack(scene: Scene, s: Dem3dSetup, p: RunPlan, steps: int, wall: float,
          out: Dem3dHistories, kf: int, ks: int, e_in: float, diag: dict,
          states: Dem3dStates | None = None) -> RunResult:
    """RunResult: the kernel's rows as one field per history (granchain.histories, DEM3D)."""
    e, strain = out.energy[:ks], out.tube_strain[:ks]
    every, slow_every = p.strides["t"], p.strides["t_guide"]
    interval = p.dt * every
    gravity = e[:, ENERGY3_GRAVITY]
    kinetic = e[:, [ENERGY3_BEAD_TRANSLATION, ENERGY3_BEAD_ROTATION, ENERGY3_STRIKER,
                    ENERGY3_TUBE_KINETIC]].sum(axis=1)
    contact = e[:, ENERGY3_HERTZ] + e[:, ENERGY3_SPRING]
    if scene.sensor_spring:  # the cap's kinetic energy and its spring's, as dem-fe books them
        kinetic += e[:, ENERGY3_CAP_KINETIC]
        contact += e[:, ENERGY3_CAP_SPRING]
    output = {
        "contact_force": out.contact_force[:kf],
        "guide_deflection": out.deflection[:ks, MONITOR3_IN_PLANE].copy(),
        "guide_deflection_out_of_plane": out.deflection[:ks, MONITOR3_OUT_OF_PLANE].copy(),
        "bead_out_of_plane": out.bead_out_of_plane[:ks],
        "energy_kinetic": kinetic,
        "energy_contact": contact,
        "energy_guide_strain": e[:, ENERGY3_TUBE_STRAIN].copy(),
        "energy_gravity": gravity - gravity[0],
        "energy_dissipated_normal": e[:, ENERGY3_DISSIPATED_NORMAL].copy(),
        "energy_dissipated_tangential": e[:, ENERGY3_DISSIPATED_TANGENTIAL].copy(),
        "energy_dissipated_sliding": e[:, ENERGY3_DISSIPATED_SLIDING].copy(),
        "energy_dissipated_structural": e[:, ENERGY3_DISSIPATED_RAYLEIGH].copy(),
        "energy_dissipated_plastic": out.dissipated_plastic[:ks],
        "energy_dissipated_viscoelastic": e[:, ENERGY3_DISSIPATED_VISCOELASTIC].copy(),
        "energy_guide_axial": strain[:, STRAIN3_AXIAL].copy(),
        "energy_guide_torsion": strain[:, STRAIN3_TORSION].copy(),
        "energy_guide_bending_in_plane": strain[:, STRAIN3_BENDING_IN_PLANE].copy(),
        "energy_guide_bending_out_of_plane": strain[:, STRAIN3_BENDING_OUT_OF_PLANE].copy(),
        "extrema": out.extrema,
        "max_overlap": out.max_overlap,
        "sensor_signal": out.sensor_signal[:kf],
    }
    probes.add_probe_history(scene, output, output["contact_force"])
    if s.model.top_slider.size:  # the top sliders' Coulomb work
        output["energy_dissipated_top_slider"] = e[:, ENERGY3_DISSIPATED_TOP_SLIDER].copy()
    times = {"t": np.arange(kf) * interval,
             "t_guide": np.arange(ks) * interval * (slow_every // every)}
    if states is not None:  # the rows at every states.every-th of the kf fast rows
        rows = state_rows(states.every, kf)
        output.update({"bead_position": states.bead_position[:rows],
                       "bead_velocity": states.bead_velocity[:rows],
                       "bead_spin": states.bead_spin[:rows],
                       "contact_normal_force": states.contact_normal_force[:rows],
                       "tube_displacement": states.tube_displacement[:rows].reshape(
                           rows, len(s.tubes), -1, 3)})
        times["t_state"] = times["t"][::states.every].copy()
    histories, units, bases = pack(scene, LEVELS[LEVEL], output, times)
    meta = {"impact_energy_J": e_in, "sample_every": every, "slow_sample_every": slow_every,
            "guide_first_bending_frequency_Hz": 1.0 / p.guide_period if p.guide_period else 0.0,
            "guide_elements": scene.guides.elements, "chain_height_m": s.holder.height,
            "t_end": p.time_at(steps), "integrator": scene.solver.integrator,
            "beam_integrated": int(not scene.guides.rigid),
            "mass_matrix": scene.guides.mass_matrix, "tubes": len(s.tubes),
            "out_of_plane": scene.guides.out_of_plane,
            "holder_crossing_max_m": float(out.holder_crossing[0]),
            **by_contact_meta(out.dissipated_by_contact), **diag}
    return RunResult(run_id=scene.run_id, model=LEVEL, status="ok", dt=p.dt, n_steps=steps,
                     wall_time=wall, histories=histories, units=units, time_bases=bases,
                     meta=meta)


__all__ = ["simulate", "setup", "run_plan", "monitor", "frequencies", "coupled_modes"]
