"""dem2d and dem-fe levels: 2-D discrete elements in rigid (dem2d) or FE beam (dem-fe) guides.

scene -> geometry (granchain.geometry) -> FE frame (core.beam) -> kernel structures
(core.structs, built once per run) -> settle (models.settle) -> run (core.dem2d,
core.dem2d_dopri5) -> RunResult. Choices (see docs/model.md, which is the full account):

* settle (models.settle): the frictionless static state under gravity with the striker
  away: Newton on the potential energy (sparse Hessian by coloured finite differences),
  gravity ramped in load steps on FE guides; cached per process (not striker-dependent);
  the run starts from it with zero velocities and zero tangential histories, and the
  guide deflection is measured from it;
* dt = min(models.base.auto_dt at PERIOD_FRACTION, half the beam's explicit limit
  2 / omega_max, with omega_max bounded above by the largest element eigenvalue); guides
  are soft, so the contact limit usually rules;
* t_end (auto) = max(force_record_end, solver.guide_periods (default 1) periods of the
  guides' first bending mode) for dem-fe, force_record_end for dem2d (rigid guides have no
  slow response); force_record_end is the later of the force window's end and a heavy
  striker's loading term (models.base.auto_t_end); a run needing more than
  solver.max_steps steps fails before it starts;
* solver.integrator: verlet (dt above) or dopri5 (adaptive, rtol / atol; the same sample
  times; RunResult.dt = the mean accepted step);
* forces are sampled at solver.sample_rate up to force_record_end only ("t"), guide
  deflection and energies at solver.slow_sample_rate over the whole run ("t_guide").
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from granchain import viscoelastic
from granchain.assembly import LAW_FRICTION, LAW_HERTZ_A, assemble
from granchain.core import load_kernel, top_plate
from granchain.core.beam import E_L, Frame, build_frame
from granchain.core.dem2d import integrate_dem2d
from granchain.core.dem2d_dopri5 import integrate_dem2d_dopri5
from granchain.core.prony import arm_table, visco_state
from granchain.core.status import STATUS_ENERGY_GROWTH, STATUS_OK, status_text
from granchain.core.structs import (
    BEAD_RADIUS,
    CAP_ENTRIES,
    EXTREMA_MAX_DEFLECTION,
    EXTREMA_PEAK_FORCE,
    EXTREMA_PEAK_TIME,
    FAST_SENSOR,
    FAST_SIGNAL,
    FAST_STRIKER,
    FLAG_BEAM,
    FLAG_VISCOELASTIC,
    PAIR_COLUMNS,
    PAIR_FRICTION,
    PAIR_HERTZ,
    SEARCH_XI,
    SLOW_COLUMNS,
    TANGENTIAL_COLUMNS,
    Dem2dContacts,
    Dem2dDopri5Run,
    Dem2dGuides,
    Dem2dModel,
    Dem2dState,
    Dem2dVerletRun,
    dem2d_bodies,
    dem2d_flags,
    dem2d_histories,
    dem2d_monitor,
    guide_contact_law,
    guide_damping,
)
from granchain.core.top_plate import NO_PLATE, PlateModel
from granchain.energy import by_contact_meta
from granchain.geometry import ChainGeometry, scene_geometry
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_dt,
    auto_t_end,
    auto_t_end_cause,
    check_step_budget,
    force_record_end,
    step_and_stride,
    step_key,
    weak_impact_hint,
)
from granchain.models.settle import settle, settle_sensor_cap
from granchain.scene import Scene, auto_slide_stiffness, impact_energy

DOF_INDEX = {"axial": 0, "lateral": 1, "rotation": 2}
BEAM_DT_FRACTION = 0.5  # of the FE model's explicit stability limit 2 / omega_max
# dt: auto = this fraction of the stiffest contact's period (x solver.dt_safety): peak force,
# Psi and momentum within 1e-4 of the DOPRI5 reference on the paper scenes, ten times
# inside the 0.1 % target (docs/accuracy.md); half the cost of 1/400.
PERIOD_FRACTION = 1.0 / 200.0
# the extrema over every step (structs.EXTREMA_COLUMNS; max_overlap: one per contact type,
# in the order of structs.OVERLAP_CONTACT_TYPES): one value each, on no time base
STEP_EXTREMA_UNITS = {"step_peak_force": "N", "step_peak_time": "s", "max_overlap": "m",
                      "step_max_deflection": "m"}


@dataclass
class DemSetup:
    """Everything the kernels need for one scene (built once per run), plus what the result
    reports."""

    geometry: ChainGeometry
    frame: Frame
    model: Dem2dModel
    start_elements: np.ndarray  # (n, n_guides): each bead's nearest element on each guide
    first_bending_frequency: float  # Hz
    max_frequency: float  # rad/s: an upper bound on the FE model's highest frequency
    monitor: np.ndarray  # (MONITOR_ENTRIES,): the node whose x displacement is the deflection


def guide_frame(scene: Scene, geometry: ChainGeometry) -> Frame:
    """The guides' FE model; with a top plate, the plate's node attached (``plate_frame``)."""
    return plate_frame(scene, geometry)[0]


def plate_frame(scene: Scene, geometry: ChainGeometry) -> tuple[Frame, PlateModel | None]:
    """The guides' FE model, and the top plate clamping their top ends (None: no plate,
    the top ends held by guides.top_fixed; with a plate, an axial top fixity holds the
    plate's vertical DOF; docs/model.md section 16)."""
    g = scene.guides
    plate = g.top_plate
    n_per = g.elements + 1
    fixed = []
    for gi in range(len(geometry.guides)):
        fixed += [(gi * n_per, DOF_INDEX[d]) for d in g.bottom_fixed]
        if not plate.on:
            fixed += [(gi * n_per + g.elements, DOF_INDEX[d]) for d in g.top_fixed]
    # a side's tubes bend together in the plane: n times the section (stiffness and mass)
    n = g.tubes_per_side
    # a viscoelastic material's relaxed modulus E_inf: its arms are the kernel's (core/prony.py)
    modulus = viscoelastic.relaxed_and_arms(g.material)[0]
    frame = build_frame(geometry.guides, modulus, n * g.area,
                        n * g.second_moment, g.material.density,
                        lumped=g.mass_matrix == "lumped", fixed=fixed)
    tops = [gi * n_per + g.elements for gi in range(len(geometry.guides))]
    model = None
    if plate.on:
        frame, model = top_plate.attach(frame, tops, plate.mass, plate.inertia,
                                        plate.lateral_stiffness, plate.rotational_stiffness,
                                        axial_fixed="axial" in g.top_fixed)
    return frame, model


def slider_frame(scene: Scene, frame: Frame, plate: PlateModel | None
                 ) -> tuple[Frame, np.ndarray]:
    """The frame with the top sliders attached (guides.top_slide_force; docs/model.md
    section 16): at the plate's vertical DOF, else at each guide's top axial DOF."""
    g = scene.guides
    if g.top_slide_force is None:
        return frame, NO_PLATE
    n_per = g.elements + 1
    held = ([plate.base + top_plate.PLATE_Y] if plate is not None
            else [3 * (gi * n_per + g.elements) for gi in range(frame.guide_elems.shape[0])])
    stiffness = g.top_slide_stiffness
    if stiffness is None:  # auto
        stiffness = auto_slide_stiffness(scene)
    return top_plate.attach_slider(frame, held, g.top_slide_force, stiffness)


def contact_table(scene: Scene, longest_element: float = 0.0) -> Dem2dContacts:
    """The contact laws' constants, the assembly's rows: one row per striker / bead, bead /
    bead and bead / sensor contact, one per bead for its pairs with the guides (with the
    guide's radius and its longest element, which bounds how fast a guide point moves)."""
    x = assemble(scene)
    pairs = np.zeros((x.count + 1, PAIR_COLUMNS))
    pairs[:, PAIR_HERTZ:PAIR_FRICTION + 1] = x.params[x.chain, LAW_HERTZ_A:LAW_FRICTION + 1]
    guide = np.array([guide_contact_law(*row, radius=scene.guides.radius,
                                        longest_element=longest_element,
                                        tube_cos=scene.guides.tube_cos)
                      for row in x.params[x.guide].tolist()])
    return Dem2dContacts(pairs=pairs, guide=guide)


@dataclass(frozen=True)
class _GuideKey:
    """The part of a scene the guides depend on."""

    offset: float
    beads: object
    guides: object


@functools.lru_cache(maxsize=16)
def _guides(offset: float, beads, guides) -> tuple:
    """Geometry, frame, its frequencies and mass factor: the same for every striker of a sweep.

    Nothing of size n_dof^2: sparse eigsh for the first mode (dense below a few hundred
    DOF), the consistent mass as a banded Cholesky factor.
    """
    scene_like = _GuideKey(offset=offset, beads=beads, guides=guides)
    geometry = scene_geometry(scene_like)
    frame, plate = plate_frame(scene_like, geometry)
    sliding, slider = slider_frame(scene_like, frame, plate)
    if plate is not None or slider.size:  # one structure: plate, guides, stick springs
        # t_end: the first mode with the sliders sliding (the longer period of the two)
        w = float(top_plate.coupled_modes(frame, plate)[0][0])
        frame = sliding
        bound = max(frame.max_frequency_bound(), top_plate.structure_bound(
            frame, plate, guides.top_plate, slider))
        table = NO_PLATE if plate is None else plate.table
        lumped = frame.lumped or plate is not None  # a plate needs lumped mass (config)
        mchol = np.zeros((1, 1)) if lumped else frame.mass_cholesky_banded()
        w, bound = _viscoelastic_frequencies(guides.material, w, bound)
        return geometry, frame, w, bound, mchol, table, slider
    # the guides do not couple through the frame: the lowest mode of either (the inner,
    # shorter guide of a curved chain is a little stiffer than the outer one)
    w = min(frame.eigen(1, guide=g)[0][0] for g in range(len(geometry.guides)))
    mchol = np.zeros((1, 1)) if frame.lumped else frame.mass_cholesky_banded()
    w, w_bound = _viscoelastic_frequencies(guides.material, w, frame.max_frequency_bound())
    return geometry, frame, float(w), w_bound, mchol, NO_PLATE, NO_PLATE


def _viscoelastic_frequencies(material, w: float, w_bound: float) -> tuple[float, float]:
    """A viscoelastic guide's first mode at the storage modulus of its own frequency, and the
    highest at the instantaneous modulus (omega ~ sqrt(E) for the frame built with E_inf;
    docs/model.md section 14); an elastic guide's as they are."""
    if not material.viscoelastic:
        return w, w_bound
    w = 2 * math.pi * viscoelastic.mode_frequency(material, w / (2 * math.pi))
    relaxed = viscoelastic.relaxed_and_arms(material)[0]
    return w, w_bound * math.sqrt(viscoelastic.instantaneous_modulus(material) / relaxed)


def setup(scene: Scene, level: str) -> DemSetup:
    geometry, frame, w1, w_bound, mchol, plate, slider = _guides(scene.offset, scene.beads,
                                                                 scene.guides)
    g = scene.guides
    beam = level == "dem-fe" and not g.rigid
    contact = scene.contact
    flags = dem2d_flags(beam=beam, incremental=contact.tangential == "incremental",
                        friction=contact.mu_steel_steel > 0 or contact.mu_steel_guide > 0,
                        lumped=frame.lumped,
                        rayleigh=beam and (g.rayleigh_alpha > 0 or g.rayleigh_beta > 0),
                        viscoelastic=beam and g.material.viscoelastic)
    x = assemble(scene)
    bodies = dem2d_bodies(radius=x.radius[1:], mass=x.mass[1:], inertia=x.inertia[1:],
                          striker_mass=scene.striker.mass, gravity=scene.gravity)
    if scene.sensor_spring:  # the sensor cap on its spring (docs/model.md section 2.6)
        bodies = bodies._replace(sensor_stiffness=float(scene.sensor_stiffness),
                                 sensor_cap_mass=float(scene.sensor_cap_mass))
    # guide mass: O(n_dof) arrays only (docs/model.md, "Guides")
    guides = Dem2dGuides(elem_nodes=frame.elem_nodes, elem=frame.elem,
                         element_stiffness=frame.element_stiffness,
                         element_mass=frame.element_mass, guide_elems=frame.guide_elems,
                         mass_diagonal=frame.mass_diagonal(),
                         inverse_mass_diagonal=frame.inverse_mass_diagonal(),
                         mass_cholesky=mchol,
                         damping=guide_damping(g.rayleigh_alpha, g.rayleigh_beta),
                         # a side's tubes bend together: n times the section (plate_frame)
                         arms=arm_table(viscoelastic.relaxed_and_arms(g.material)[1] if beam
                                        else (), g.tubes_per_side * g.area,
                                        g.tubes_per_side * g.second_moment),
                         top_plate=plate if beam else NO_PLATE,
                         top_slider=slider if beam else NO_PLATE)
    model = Dem2dModel(bodies=bodies,
                       contacts=contact_table(scene, float(frame.elem[:, E_L].max())),
                       guides=guides, flags=flags)
    n_per = g.elements + 1
    node = n_per + geometry.monitor  # right guide
    monitor = dem2d_monitor(3 * node if beam else -1, frame.node_angle[node])
    return DemSetup(geometry=geometry, frame=frame, model=model,
                    start_elements=_start_elements(geometry, frame, scene.beads.count),
                    first_bending_frequency=w1 / (2 * math.pi),
                    max_frequency=w_bound if beam else 0.0, monitor=monitor)


def _start_elements(geometry: ChainGeometry, frame: Frame, n: int) -> np.ndarray:
    """Each bead's nearest element on each guide (the local search starts there)."""
    out = np.zeros((n, len(geometry.guides)), dtype=np.int64)
    for g, (first, last) in enumerate(frame.guide_elems):
        mids = 0.5 * (frame.nodes[frame.elem_nodes[first:last, 0]]
                      + frame.nodes[frame.elem_nodes[first:last, 1]])
        for i, p in enumerate(geometry.beads):
            out[i, g] = first + int(np.argmin(np.hypot(*(mids - p).T)))
    return out


def guide_bending_period(s: DemSetup) -> float:
    return 1.0 / s.first_bending_frequency


def run_end(scene: Scene, s: DemSetup) -> float:
    """solver.t_end, or t_end: auto (models.base.auto_t_end, with the guides' first bending
    period where they bend)."""
    if scene.solver.t_end is not None:
        return scene.solver.t_end
    return auto_t_end(scene, guide_bending_period(s) if s.model.flags[FLAG_BEAM] else 0.0)


def _budget_hint(scene: Scene, s: DemSetup) -> str:
    if scene.solver.t_end is None:  # what makes the run long: the physics, not the step
        return auto_t_end_cause(scene, guide_bending_period(s) if s.model.flags[FLAG_BEAM]
                                else 0.0)
    return f"set a shorter solver.t_end or a larger {step_key(scene)}"


def stable_dt(scene: Scene, s: DemSetup) -> float:
    dt = auto_dt(scene, PERIOD_FRACTION)
    if s.model.flags[FLAG_BEAM] and s.max_frequency > 0:
        dt = min(dt, BEAM_DT_FRACTION * 2.0 / s.max_frequency)
    return dt


def initial_state(s: DemSetup) -> Dem2dState:
    """The placed chain at rest, the guides undeformed, no tangential history, every bead's
    search starting at its nearest element (mid-element)."""
    n = s.geometry.beads.shape[0]
    pairs = n * len(s.geometry.guides)
    search = np.zeros((pairs + 1, 2))
    search[:-1, SEARCH_XI] = 0.5
    return Dem2dState(pos=s.geometry.beads.copy(), vel=np.zeros((n, 2)), spin=np.zeros(n),
                      striker=np.zeros(2), guide_dof=np.zeros(s.frame.n_dof),
                      guide_vel=np.zeros(s.frame.n_dof),
                      tan_pairs=np.zeros((n + 1, TANGENTIAL_COLUMNS)),
                      tan_guides=np.zeros((pairs, TANGENTIAL_COLUMNS)),
                      guide_element=s.start_elements.copy(), guide_search=search,
                      sensor_cap=np.zeros(CAP_ENTRIES),
                      visco=visco_state(s.frame.elem_nodes.shape[0], s.model.guides.arms))


def simulate(scene: Scene, level: str) -> RunResult:
    """Run ``scene`` at ``level``; registry.Level.simulate, the entry point, has checked
    that the level runs the scene's integrator."""
    if level not in ("dem2d", "dem-fe"):
        raise SimulationError(f"models.dem runs dem2d or dem-fe, not {level!r}")
    if scene.sensor_spring and scene.solver.integrator not in ("verlet", "dopri5"):
        raise SimulationError(f"the sensor cap (sensor.stiffness, sensor.cap_mass) runs on "
                              f"verlet and dopri5 only, not {scene.solver.integrator}")
    s = setup(scene, level)
    t_end = run_end(scene, s)
    t_force = min(t_end, force_record_end(scene))
    dt_max = stable_dt(scene, s)
    dt, every = step_and_stride(scene, dt_max)
    slow_every = every * max(1, round(scene.solver.sample_rate / scene.solver.slow_sample_rate))
    n_steps = int(math.ceil(t_end / dt - 1e-9))
    check_step_budget(scene, n_steps, dt, t_end, _budget_hint(scene, s))  # before the settle
    x = initial_state(s)
    diag = {}
    if scene.solver.settle and scene.gravity > 0:
        diag = settle(scene, s, x)
        if scene.sensor_spring:
            diag.update(settle_sensor_cap(scene, s, x))
    x.striker[:] = (x.pos[0, 1] + s.model.bodies.beads[0, BEAD_RADIUS],
                    -scene.striker.impact_velocity)
    x.tan_pairs[:] = 0.0
    x.tan_guides[:] = 0.0
    n_fast = int(math.floor(t_force / (dt * every) + 1e-9)) + 1
    n_slow = n_steps // slow_every + 1
    out = dem2d_histories(n_fast, n_slow, s.monitor)
    e_in = impact_energy(scene)
    tolerance = scene.solver.energy_tolerance
    if scene.solver.integrator == "dopri5":
        # the same sample times as Verlet's; the run ends at the last slow sample
        run = Dem2dDopri5Run(sample_interval=dt * every, slow_ratio=slow_every // every,
                             rtol=float(scene.solver.rtol), atol=float(scene.solver.atol),
                             first_step=dt, energy_scale=e_in, energy_tolerance=tolerance)
        kernel_load = load_kernel(integrate_dem2d_dopri5, s.model, x, run, out)
        start = time.perf_counter()
        status, steps, kf, ks, t_reached = integrate_dem2d_dopri5(s.model, x, run, out)
        wall = time.perf_counter() - start
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        run = Dem2dVerletRun(dt=dt, n_steps=n_steps, fast_every=every, slow_every=slow_every,
                             energy_scale=e_in, energy_tolerance=tolerance)
        kernel_load = load_kernel(integrate_dem2d, s.model, x, run, out)
        start = time.perf_counter()
        status, steps, kf, ks = integrate_dem2d(s.model, x, run, out)
        wall = time.perf_counter() - start
        t_reached, dt_used = steps * dt, dt
    if status != STATUS_OK:
        raise SimulationError(_failure_message(status, t_reached, dt_used, dt_max, scene))
    return _pack(scene, level, s, dt_used, dt * every, every, slow_every, steps, t_reached,
                 wall, out, kf, ks, e_in, {**diag, "kernel_load_time_s": kernel_load})


def _step_extrema(s: DemSetup, out) -> dict[str, np.ndarray]:
    """The extrema over every step (structs.EXTREMA_*, OVERLAP_*), one value each (the
    overlaps: one per contact type); the deflection where the guides are elastic."""
    extrema = {"step_peak_force": out.extrema[EXTREMA_PEAK_FORCE:EXTREMA_PEAK_FORCE + 1],
               "step_peak_time": out.extrema[EXTREMA_PEAK_TIME:EXTREMA_PEAK_TIME + 1],
               "max_overlap": out.max_overlap}
    if s.model.flags[FLAG_BEAM]:
        extrema["step_max_deflection"] = out.extrema[EXTREMA_MAX_DEFLECTION:
                                                     EXTREMA_MAX_DEFLECTION + 1]
    return {k: v.copy() for k, v in extrema.items()}


def _pack(scene, level, s, dt, fast_interval, every, slow_every, steps, t_reached, wall, out,
          kf, ks, e_in, diag):
    """RunResult; ``dt`` is the step (DOPRI5: the mean accepted step), ``steps`` accepted;
    ``out`` the kernel's Dem2dHistories, of which ``kf`` fast and ``ks`` slow rows hold."""
    fast, slow = out.fast[:kf], out.slow[:ks]
    e = {name: slow[:, k].copy() for k, name in enumerate(SLOW_COLUMNS)}
    gravity = e["gravity"] - e["gravity"][0]
    total = (e["kinetic"] + e["contact"] + e["guide_strain"] + gravity + e["dissipated_normal"]
             + e["dissipated_tangential"] + e["dissipated_sliding"]
             + e["dissipated_structural"] + e["dissipated_viscoelastic"])
    slider = s.model.guides.top_slider.size > 0
    if slider:  # only where there is one: the paper's histories stay as they were
        total = total + e["dissipated_top_slider"]
    histories = {
        "t": np.arange(fast.shape[0]) * fast_interval,
        "sensor_force": fast[:, FAST_SENSOR].copy(),
        "striker_force": fast[:, FAST_STRIKER].copy(),
        "t_guide": np.arange(slow.shape[0]) * fast_interval * (slow_every // every),
        "guide_deflection": e["guide_deflection"],
        "energy_kinetic": e["kinetic"],
        "energy_contact": e["contact"],
        "energy_guide_strain": e["guide_strain"],
        "energy_gravity": gravity,
        "energy_dissipated_normal": e["dissipated_normal"],
        "energy_dissipated_tangential": e["dissipated_tangential"],
        "energy_dissipated_sliding": e["dissipated_sliding"],
        "energy_dissipated_structural": e["dissipated_structural"],
        "energy_error": total - total[0],
    }
    if scene.sensor_spring:  # what the transducer reads, on the contact force's time base
        histories["sensor_signal"] = fast[:, FAST_SIGNAL].copy()
    if s.model.flags[FLAG_VISCOELASTIC]:  # only then: an elastic run's histories as before
        histories["energy_dissipated_viscoelastic"] = e["dissipated_viscoelastic"]
    if slider:
        histories["energy_dissipated_top_slider"] = e["dissipated_top_slider"]
    units = {k: "J" for k in histories if k.startswith("energy_")}
    units.update(t="s", t_guide="s", sensor_force="N", striker_force="N", guide_deflection="m",
                 sensor_signal="N")
    units = {k: v for k, v in units.items() if k in histories}
    bases = {k: ("t" if k in ("sensor_force", "striker_force", "sensor_signal") else "t_guide")
             for k in histories if k not in ("t", "t_guide")}
    extrema = _step_extrema(s, out)  # on no time base
    histories.update(extrema)
    units.update({k: STEP_EXTREMA_UNITS[k] for k in extrema})
    meta = {"impact_energy_J": e_in, "sample_every": every, "slow_sample_every": slow_every,
            "guide_first_bending_frequency_Hz": s.first_bending_frequency,
            "guide_elements": scene.guides.elements, "chain_height_m": s.geometry.height,
            "t_end": t_reached, "integrator": scene.solver.integrator,
            "beam_integrated": int(s.model.flags[FLAG_BEAM]),
            "mass_matrix": scene.guides.mass_matrix,
            **by_contact_meta(out.dissipated_by_contact), **diag}
    return RunResult(run_id=scene.run_id, model=level, status="ok", dt=dt, n_steps=steps,
                     wall_time=wall, histories=histories, units=units, time_bases=bases,
                     meta=meta)


def _failure_message(status: int, t_fail: float, dt: float, dt_max: float, scene: Scene) -> str:
    what = status_text(status, scene.solver.energy_tolerance)
    weak = weak_impact_hint(scene) if status == STATUS_ENERGY_GROWTH else None
    if weak:
        return f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms; {weak}"
    if scene.solver.integrator == "dopri5":
        return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms (DOPRI5, mean accepted step "
                f"{dt:.3g} s); try solver.rtol below {scene.solver.rtol:g}")
    return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; a stable "
            f"dt for this scene is at most {dt_max:.3g} s (dt: auto)")


__all__ = ["simulate", "setup", "initial_state", "settle", "run_end", "stable_dt",
           "guide_frame", "contact_table", "DemSetup"]
