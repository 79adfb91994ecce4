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
  are soft, so the contact limit usually rules (the rule, t_end and the samples are the
  levels' numerics, models/dem_plan.py);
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

from granchain import probes, viscoelastic
from granchain.assembly import HERTZ_PAIR_COLUMNS, assemble
from granchain.core import compile_for, load_kernel, top_plate
from granchain.core.beam import E_L, Frame, build_frame, guide_acceleration, lumped_acceleration
from granchain.core.dem2d import dem2d_work, integrate_dem2d, mechanisms_of
from granchain.core.dem2d_dopri5 import integrate_dem2d_dopri5
from granchain.core.prony import arm_table, prony_forces, visco_state
from granchain.core.status import STATUS_ENERGY_GROWTH, STATUS_OK, status_text
from granchain.core.structs import (
    BEAD_RADIUS,
    CAP_DISPLACEMENT,
    CAP_ENTRIES,
    FLAG_BEAM,
    PAIR_COLUMNS,
    PAIR_FRICTION,
    PAIR_HERTZ,
    SEARCH_XI,
    TANGENTIAL_COLUMNS,
    Dem2dContacts,
    Dem2dDopri5Run,
    Dem2dGuides,
    Dem2dModel,
    Dem2dState,
    Dem2dVerletRun,
    chain_laws_state,
    dem2d_bodies,
    dem2d_flags,
    dem2d_histories,
    dem2d_monitor,
    dem2d_states,
    guide_contact_law,
    guide_damping,
)
from granchain.core.top_plate import NO_PLATE, PlateModel
from granchain.energy import by_contact_meta
from granchain.geometry import ChainGeometry, scene_geometry
from granchain.histories import pack
from granchain.models import registry
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_t_end_cause,
    chain_laws,
    check_step_budget,
    guide_laws,
    state_rows,
    step_key,
    weak_impact_hint,
)
from granchain.models.dem_plan import bends, guide_count, plan
from granchain.models.plan import RunPlan
from granchain.models.registry import LEVELS
from granchain.models.settle import compile_without_forces, settle, settle_sensor_cap
from granchain.roles import CONTACT_ROLES, of_role
from granchain.scene import Scene, auto_slide_stiffness, impact_energy

DOF_INDEX = {"axial": 0, "lateral": 1, "rotation": 2}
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
    level: str  # the registered level it runs as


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
    pairs[:, PAIR_HERTZ:PAIR_FRICTION + 1] = x.params[x.chain][:, HERTZ_PAIR_COLUMNS]
    guide = np.array([guide_contact_law(*row, radius=scene.guides.radius,
                                        longest_element=longest_element,
                                        tube_cos=scene.guides.tube_cos)
                      for row in x.params[x.guide][:, HERTZ_PAIR_COLUMNS].tolist()])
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
        table = NO_PLATE if plate is None else plate.table
        lumped = frame.lumped
        mchol = np.zeros((1, 1)) if lumped else frame.mass_cholesky_banded()
        bound = max(frame.max_frequency_bound(), top_plate.structure_bound(
            frame, plate, guides.top_plate, slider, np.zeros((0, 0)) if lumped else mchol))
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


def kernel_mechanisms(scene: Scene, level: str) -> bool:
    """Whether a run of ``scene`` at ``level`` calls the kernels with ``mechanisms`` (True:
    its guides are integrated with Rayleigh damping, Maxwell arms, a top plate or slider,
    or a consistent mass), from the scene alone: what ``core.dem2d.mechanisms_of`` finds
    in the model ``setup`` builds (models.base.kernel_variant's key for the pre-pass)."""
    if not bends(scene, registry.LEVELS[level]):
        return False
    g = scene.guides
    return bool(g.rayleigh_alpha > 0 or g.rayleigh_beta > 0 or g.material.viscoelastic
                or g.mass_matrix != "lumped" or g.top_plate.on
                or g.top_slide_force is not None)


def setup(scene: Scene, level: str) -> DemSetup:
    geometry, frame, w1, w_bound, mchol, plate, slider = _guides(scene.offset, scene.beads.shape,
                                                                 scene.guides)
    g = scene.guides
    beam = bends(scene, registry.LEVELS[level])
    contact = scene.contact
    flags = dem2d_flags(beam=beam, incremental=contact.tangential == "incremental",
                        friction=contact.mu_steel_steel > 0 or contact.mu_steel_guide > 0,
                        lumped=frame.lumped,
                        rayleigh=beam and (g.rayleigh_alpha > 0 or g.rayleigh_beta > 0),
                        viscoelastic=beam and g.material.viscoelastic)
    x = assemble(scene)
    bodies = dem2d_bodies(radius=x.radius[1:], mass=x.mass[1:], inertia=x.inertia[1:],
                          striker_mass=scene.striker.mass, gravity=scene.gravity_along,
                          gravity_lateral=scene.gravity_lateral,
                          precompression=scene.striker.precompression)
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
                    max_frequency=w_bound if beam else 0.0, monitor=monitor, level=level)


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


def run_plan(scene: Scene, s: DemSetup) -> RunPlan:
    """The level's plan (models.dem_plan.plan) with the built frame's highest frequency and
    first bending period (none where the guides bend but are held nowhere laterally: their
    first mode is a rigid-body one)."""
    bending = s.model.flags[FLAG_BEAM] and s.first_bending_frequency > 0
    return plan(scene, registry.LEVELS[s.level], s.max_frequency,
                guide_bending_period(s) if bending else 0.0)


def run_end(scene: Scene, s: DemSetup) -> float:
    """solver.t_end, or t_end: auto (models.base.auto_t_end, with the guides' first bending
    period where they bend)."""
    return run_plan(scene, s).t_end


def budget_hint(scene: Scene, p: RunPlan) -> str:
    if scene.solver.t_end is None:  # what makes the run long: the physics, not the step
        return auto_t_end_cause(scene, p.guide_period)
    return f"set a shorter solver.t_end or a larger {step_key(scene)}"


def stable_dt(scene: Scene, s: DemSetup) -> float:
    return run_plan(scene, s).dt_max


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


def at_impact(scene: Scene, s: DemSetup, x: Dem2dState) -> None:
    """The settled (or placed) chain ``x`` at t = 0, in place: the striker's face touching
    bead 1 at the impact speed, no tangential history, and a free end's face removed."""
    if scene.free_end:  # no sensor face: one infinitely far below never closes
        x.sensor_cap[CAP_DISPLACEMENT] = -math.inf
    x.striker[:] = (x.pos[0, 1] + s.model.bodies.beads[0, BEAD_RADIUS],
                    -scene.striker.impact_velocity)
    x.tan_pairs[:] = 0.0
    x.tan_guides[:] = 0.0


def settles(scene: Scene) -> bool:
    """Whether a run of ``scene`` settles its chain before the impact (under gravity or a
    held force)."""
    return scene.solver.settle and (scene.gravity > 0 or scene.striker.precompression > 0)


def compile_first(scene: Scene, level: str) -> None:
    """Load, or compile into the cache, the kernels a run of ``scene`` calls that call no
    force kernel, for the types its settle and its integrator call them with: the energy
    kernel and the settle's colouring (models.settle.compile_without_forces), then the
    Verlet kernel's own callees (the arms' forces, the plate's gather and solve, the guides'
    accelerations: its compile meets them right after the force kernel's). The pre-pass
    of a pool (models.base.prepare_kernels, part "first") does this on one worker while
    another compiles the force kernel, then the integrator, which meets these after the
    force kernel's few seconds and loads them."""
    s = setup(scene, level)
    laws = chain_laws_state(chain_laws(scene))
    guides = chain_laws_state(guide_laws(scene, s.model.guides.guide_elems.shape[0]))
    x = initial_state(s)
    mechanisms = mechanisms_of(s.model)
    compile_without_forces(s, x, laws, guides, mechanisms)
    if scene.solver.integrator == "verlet":  # the Verlet kernel's callees after the forces
        g = s.model.guides
        work = dem2d_work(scene.beads.count, s.frame.n_dof, g)
        fg, ga = work.guide_force, np.zeros(s.frame.n_dof)
        if mechanisms is None:  # the plain chain's kernel: its lumped mass alone
            callees = [(lumped_acceleration, (fg, g.inverse_mass_diagonal, ga))]
        else:
            callees = [(prony_forces, (0.0, x.guide_vel, g.elem_nodes, g.elem, g.arms,
                                       x.visco, fg, work.local_dof)),
                       (top_plate.plate_gather, (g.top_plate, fg)),
                       (guide_acceleration, (fg, g.inverse_mass_diagonal, g.mass_cholesky,
                                             True, ga)),
                       (top_plate.plate_accelerate, (g.top_plate, fg, ga))]
        for kernel, args in callees:
            compile_for(kernel, *args)


def simulate(scene: Scene, level: str) -> RunResult:
    """Run ``scene`` at ``level``; base.simulate, the entry point, has checked
    that the level runs the scene's integrator."""
    if level not in registry.LEVELS or registry.LEVELS[level].module != __name__:
        runs = [lv.name for lv in registry.LEVELS.values() if lv.module == __name__]
        raise SimulationError(f"models.dem runs {registry.either(runs)}, not {level!r}")
    s = setup(scene, level)
    p = run_plan(scene, s)
    t_end, dt_max, dt, n_steps = p.t_end, p.dt_max, p.dt, p.steps
    every, slow_every = p.strides["t"], p.strides["t_guide"]
    check_step_budget(scene, n_steps, dt, t_end, budget_hint(scene, p))  # before the settle
    x = initial_state(s)
    # the pair contacts' and the bead-guide contacts' laws (None: all Hertz, the kernel's
    # Hertz calls alone); the integrators that run them: contact_laws twins (config refuses
    # the rest). The
    # settle leaves in their states what the settled overlaps imply (past yield: the
    # unloading curve from there), so the impact starts on the right curve.
    laws = chain_laws_state(chain_laws(scene))
    guides = chain_laws_state(guide_laws(scene, s.model.guides.guide_elems.shape[0]))
    diag = {}
    if settles(scene):
        diag = settle(scene, s, x, laws=laws, guide_laws=guides)
        if scene.sensor_spring:
            diag.update(settle_sensor_cap(scene, s, x, laws, guides))
    at_impact(scene, s, x)
    out = dem2d_histories(p.samples["t"], p.samples["t_guide"], s.monitor,
                          scene.beads.count + 1)
    states = None
    if "t_state" in p.strides:  # state sampling (solver.state_sample_rate): every k-th t
        axes = None
        if bends(scene, LEVELS[level]):  # each guide's nodes, bottom to top (guide_frame)
            angle = s.frame.node_angle[:guide_count(scene) * (scene.guides.elements + 1)]
            axes = np.stack([np.cos(angle), np.sin(angle)], axis=-1).reshape(
                guide_count(scene), scene.guides.elements + 1, 2)
        states = dem2d_states(p.strides["t_state"] // every, p.samples["t_state"],
                              scene.beads.count, axes)
    e_in = impact_energy(scene)
    tolerance = scene.solver.energy_tolerance
    if scene.solver.integrator == "dopri5":
        # the same sample times as Verlet's; the run ends at the last slow sample
        run = Dem2dDopri5Run(sample_interval=dt * every, slow_ratio=slow_every // every,
                             rtol=float(scene.solver.rtol), atol=float(scene.solver.atol),
                             first_step=dt, energy_scale=e_in, energy_tolerance=tolerance)
        args = (s.model, x, run, out, laws, guides, states, mechanisms_of(s.model))
        kernel_load = load_kernel(integrate_dem2d_dopri5, *args)
        start = time.perf_counter()
        status, steps, kf, ks, t_reached = integrate_dem2d_dopri5(*args)
        wall = time.perf_counter() - start
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        run = Dem2dVerletRun(dt=dt, n_steps=n_steps, fast_every=every, slow_every=slow_every,
                             energy_scale=e_in, energy_tolerance=tolerance,
                             switch_step=p.switch_step, slow_multiple=p.slow_multiple)
        args = (s.model, x, run, out, laws, guides, states, mechanisms_of(s.model))
        kernel_load = load_kernel(integrate_dem2d, *args)
        start = time.perf_counter()
        status, steps, kf, ks = integrate_dem2d(*args)
        wall = time.perf_counter() - start
        t_reached, dt_used = p.time_at(steps), dt
    if status != STATUS_OK:
        slow = dt * p.slow_multiple if p.slow_multiple > 1 and steps > p.switch_step else None
        raise SimulationError(failure_message(status, t_reached, dt_used, dt_max, scene, slow))
    if p.slow_multiple > 1:
        diag["slow_dt_s"] = dt * p.slow_multiple
    return _pack(scene, level, s, dt_used, dt * every, every, slow_every, steps, t_reached,
                 wall, out, kf, ks, e_in, {**diag, "kernel_load_time_s": kernel_load}, states)


def _pack(scene, level, s, dt, fast_interval, every, slow_every, steps, t_reached, wall, out,
          kf, ks, e_in, diag, states=None):
    """RunResult; ``dt`` is the step (DOPRI5: the mean accepted step), ``steps`` accepted;
    ``out`` the kernel's Dem2dHistories, of which ``kf`` fast and ``ks`` slow rows hold."""
    fast, slow = out.fast[:kf], out.slow[:ks]
    times = {"t": np.arange(fast.shape[0]) * fast_interval,
             "t_guide": np.arange(slow.shape[0]) * fast_interval * (slow_every // every)}
    forces = out.contact_force[:kf]
    output = {"fast": fast, "contact_force": forces, "slow": slow, "extrema": out.extrema,
              "max_overlap": out.max_overlap, "dissipated_plastic": out.dissipated_plastic[:ks]}
    probes.add_probe_history(scene, output, forces)
    if states is not None:  # the rows at every states.every-th of the kf fast rows
        rows = state_rows(states.every, kf)
        output.update({name: value[:rows] for name, value in states._asdict().items()
                       if name not in ("every", "guide_axes")})
        times["t_state"] = times["t"][::states.every].copy()
    histories, units, bases = pack(scene, LEVELS[level], output, times)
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


# contact.alpha_n past this (its plausible range's top) can make the explicit step unstable
# below the undamped contacts' bound, which dt: auto and the failure's hint are
HARD_DAMPING = 1.0


def failure_message(status: int, t_fail: float, dt: float, dt_max: float, scene: Scene,
                     slow: float | None = None) -> str:
    """The one-line failure; ``slow``: the slow phase's step where the run failed in it."""
    what = status_text(status, scene.solver.energy_tolerance)
    weak = weak_impact_hint(scene) if status == STATUS_ENERGY_GROWTH else None
    if weak:
        return f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms; {weak}"
    if scene.solver.integrator == "dopri5":
        return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms (DOPRI5, mean accepted step "
                f"{dt:.3g} s); try solver.rtol below {scene.solver.rtol:g}")
    if slow is not None:  # after the switch: the slow phase's step failed
        return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with the slow phase's step "
                f"{slow:.3g} s (solver.slow_dt_factor {scene.solver.slow_dt_factor}); try "
                f"solver.slow_dt_factor: 1 (a stable dt for this scene is at most "
                f"{dt_max:.3g} s)")
    damping = max(of_role(scene.contact.alpha_n, role) for role in CONTACT_ROLES)
    if dt <= dt_max and damping > HARD_DAMPING:  # the bound is the undamped contacts'
        return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s, "
                f"inside the undamped contacts' stable step {dt_max:.3g} s: contact.alpha_n "
                f"{damping:g} damps them harder than an explicit step that long can follow "
                "(past 1); try solver.dt_safety below 1, or a smaller contact.alpha_n")
    return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; a stable "
            f"dt for this scene is at most {dt_max:.3g} s (dt: auto)")


__all__ = ["simulate", "setup", "initial_state", "settle", "run_plan", "run_end", "stable_dt",
           "guide_frame", "contact_table", "DemSetup"]
