"""dem2d and dem-fe levels: 2-D discrete elements in rigid (dem2d) or FE beam (dem-fe) guides.

scene -> geometry (granchain.geometry) -> FE frame (core.beam) -> kernel arrays -> settle ->
run (core.dem2d) -> RunResult. Choices (see docs/model.md, which is the full account):

* settle: the frictionless static state under gravity with the striker away: damped
  dynamic relaxation (FE guides), then Newton on the potential energy (finite-difference
  Hessian); the run starts from it with zero velocities and zero tangential histories,
  and the guide deflection is measured from it;
* dt = min(models.base.auto_dt at PERIOD_FRACTION, half the beam's explicit limit
  2 / omega_max, with omega_max bounded above by the largest element eigenvalue); guides
  are soft, so the contact limit usually rules;
* t_end (auto) = max(force_window_end, solver.guide_periods (default 1) periods of the
  guides' first bending mode) for dem-fe, force_window_end for dem2d (rigid guides have no
  slow response); a run needing more than solver.max_steps steps fails before it starts;
* solver.integrator: verlet (dt above) or dopri5 (adaptive, rtol / atol; the same sample
  times; RunResult.dt = the mean accepted step);
* forces are sampled at solver.sample_rate up to force_window_end only ("t"), guide
  deflection and energies at solver.slow_sample_rate over the whole run ("t_guide").
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from granchain.core.beam import Frame, build_frame
from granchain.core.dem2d import (
    FLAG_BEAM,
    FLAG_FRICTION,
    FLAG_INCREMENTAL,
    FLAG_LUMPED,
    FLAG_RAYLEIGH,
    SLOW_COLUMNS,
    STATUS_OK,
    TANGENTIAL_COLUMNS,
    dem2d_energy,
    dem2d_forces,
    integrate_dem2d,
    integrate_dem2d_dopri5,
)
from granchain.geometry import ChainGeometry, scene_geometry
from granchain.models.base import (
    RunResult,
    SimulationError,
    auto_dt,
    check_step_budget,
    force_window_end,
    step_and_stride,
)
from granchain.scene import (
    Scene,
    bead_bead_hertz,
    bead_bead_mindlin,
    bead_flat_mindlin,
    bead_guide_hertz,
    bead_guide_mindlin,
    bead_sensor_hertz,
    bead_striker_hertz,
    impact_energy,
    reduced_mass,
    tsuji_coefficient,
)

DOF_INDEX = {"axial": 0, "lateral": 1, "rotation": 2}
BEAM_DT_FRACTION = 0.5  # of the FE model's explicit stability limit 2 / omega_max
# dt: auto = this fraction of the stiffest contact's period (x solver.dt_safety): peak force,
# Psi and momentum within 1e-4 of the DOPRI5 reference on the paper scenes, ten times
# inside the 0.1 % target (docs/accuracy.md); half the cost of 1/400.
PERIOD_FRACTION = 1.0 / 200.0
STATIC_TOLERANCE = 1e-6  # settle: target max residual force, in units of one bead's weight
# A residual force below this is accepted when Newton stalls: finite differences cannot
# resolve contacts that sit exactly at zero overlap (B h^1.5 ~ 1e-8 N for h = 1e-10 m).
STATIC_ACCEPT = 1e-4


@dataclass
class DemSetup:
    """Everything the kernel needs for one scene, plus what the result reports."""

    geometry: ChainGeometry
    frame: Frame
    arrays: dict
    flags: np.ndarray
    first_bending_frequency: float  # Hz
    max_frequency: float  # rad/s: an upper bound on the FE model's highest frequency
    monitor: np.ndarray


def guide_frame(scene: Scene, geometry: ChainGeometry) -> Frame:
    g = scene.guides
    n_per = g.elements + 1
    fixed = []
    for gi in range(len(geometry.guides)):
        fixed += [(gi * n_per, DOF_INDEX[d]) for d in g.bottom_fixed]
        fixed += [(gi * n_per + g.elements, DOF_INDEX[d]) for d in g.top_fixed]
    return build_frame(geometry.guides, g.material.youngs_modulus, g.area, g.second_moment,
                       g.material.density, lumped=g.mass_matrix == "lumped", fixed=fixed)


def contact_table(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """cc (N+1, 5) for striker/bead, bead/bead, bead/sensor and gp (6,) for bead/guide."""
    n, m = scene.beads.count, scene.beads.mass
    c = scene.contact
    cc = np.zeros((n + 1, 5))
    a = np.full(n + 1, bead_bead_hertz(scene))
    a[0], a[n] = bead_striker_hertz(scene), bead_sensor_hertz(scene)
    kt = np.full(n + 1, bead_bead_mindlin(scene))
    kt[0] = bead_flat_mindlin(scene, scene.striker.material)
    kt[n] = bead_flat_mindlin(scene, scene.sensor)
    m_eff = np.full(n + 1, reduced_mass(m, m))
    m_eff[0], m_eff[n] = reduced_mass(scene.striker.mass, m), m  # the sensor is fixed
    cc[:, 0] = a
    cc[:, 1] = [tsuji_coefficient(c.alpha_n, me, ac) for me, ac in zip(m_eff, a, strict=True)]
    cc[:, 2] = kt
    cc[:, 3] = c.alpha_t_ratio * cc[:, 1]
    cc[:, 4] = c.mu_steel_steel
    b = bead_guide_hertz(scene)
    gn = tsuji_coefficient(c.alpha_n, m, b)  # effective mass: the bead's (our choice)
    gp = np.array([b, gn, bead_guide_mindlin(scene), c.alpha_t_ratio * gn, c.mu_steel_guide,
                   scene.guides.radius, 0.0])  # [6]: longest element, set by setup
    return cc, gp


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
    frame = guide_frame(scene_like, geometry)
    # the guides do not couple through the frame: the lowest mode of either (the inner,
    # shorter guide of a curved chain is a little stiffer than the outer one)
    w = min(frame.eigen(1, guide=g)[0][0] for g in range(len(geometry.guides)))
    mchol = np.zeros((1, 1)) if frame.lumped else frame.mass_cholesky_banded()
    return geometry, frame, float(w), frame.max_frequency_bound(), mchol


def setup(scene: Scene, level: str) -> DemSetup:
    geometry, frame, w1, w_bound, mchol = _guides(scene.offset, scene.beads, scene.guides)
    cc, gp = contact_table(scene)
    gp[6] = float(frame.elem[:, 4].max())
    g = scene.guides
    beam = level == "dem-fe" and not g.rigid
    rayleigh = beam and (g.rayleigh_alpha > 0 or g.rayleigh_beta > 0)
    friction = scene.contact.mu_steel_steel > 0 or scene.contact.mu_steel_guide > 0
    flags = np.array([beam, scene.contact.tangential == "incremental", friction,
                      frame.lumped, rayleigh], dtype=np.int64)
    w_max = w_bound if beam else 0.0
    n_per = g.elements + 1
    node = n_per + geometry.monitor  # right guide
    phi = frame.node_angle[node]
    monitor = np.array([3 * node if beam else -1, math.cos(phi), math.sin(phi)])
    n = scene.beads.count
    arrays = {
        "radius": scene.beads.radius, "mass": scene.beads.mass,
        "inertia": scene.beads.moment_of_inertia, "striker_mass": scene.striker.mass,
        "gravity": scene.gravity, "cc": cc, "gp": gp, "elem_nodes": frame.elem_nodes,
        "elem": frame.elem, "ke": frame.ke, "guide_elems": frame.guide_elems,
        "ray": np.array([g.rayleigh_alpha, g.rayleigh_beta, 0.0]),
        # guide mass: O(n_dof) arrays only (docs/model.md, "Guides")
        "mdiag": frame.mass_diagonal(), "me": frame.me,
        "minv_diag": frame.inverse_mass_diagonal(), "mchol": mchol,
        "bg_elem": _start_elements(geometry, frame, n),
    }
    return DemSetup(geometry=geometry, frame=frame, arrays=arrays, flags=flags,
                    first_bending_frequency=w1 / (2 * math.pi), max_frequency=w_max,
                    monitor=monitor)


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
    if scene.solver.t_end is not None:
        return scene.solver.t_end
    t = force_window_end(scene)
    if s.flags[FLAG_BEAM]:
        t = max(t, scene.solver.guide_periods * guide_bending_period(s))
    return t


def _budget_hint(scene: Scene, s: DemSetup) -> str:
    if scene.solver.t_end is None and s.flags[FLAG_BEAM]:
        return (f"t_end: auto covers {scene.solver.guide_periods:g} period(s) of the guides' "
                f"first bending mode ({guide_bending_period(s) * 1e3:.4g} ms); set "
                "solver.guide_periods (0: the force window only) or solver.t_end")
    return "set a shorter solver.t_end or a larger solver.dt_safety"


def stable_dt(scene: Scene, s: DemSetup) -> float:
    dt = auto_dt(scene, PERIOD_FRACTION)
    if s.flags[FLAG_BEAM] and s.max_frequency > 0:
        dt = min(dt, BEAM_DT_FRACTION * 2.0 / s.max_frequency)
    return dt


class _State:
    """Mutable kernel state (positions, velocities, histories)."""

    def __init__(self, s: DemSetup, n: int):
        self.pos = s.geometry.beads.copy()
        self.vel = np.zeros((n, 2))
        self.omg = np.zeros(n)
        self.st = np.zeros(2)
        self.u = np.zeros(s.frame.n_dof)
        self.gv = np.zeros(s.frame.n_dof)
        self.tan_bb = np.zeros((n + 1, TANGENTIAL_COLUMNS))
        self.tan_bg = np.zeros((n * len(s.geometry.guides), TANGENTIAL_COLUMNS))
        self.bg_elem = s.arrays["bg_elem"].copy()
        self.bg_state = np.zeros((n * len(s.geometry.guides) + 1, 2))
        self.bg_state[:-1, 0] = 0.5


def _forces(s: DemSetup, x: _State, flags: np.ndarray, dt: float = 0.0):
    a = s.arrays
    n = x.pos.shape[0]
    fb = np.zeros((n, 2))
    tb = np.zeros(n)
    fg = np.zeros(s.frame.n_dof)
    fn = np.zeros(n + 1)
    pw = np.zeros(5)
    fs = dem2d_forces(x.pos, x.vel, x.omg, x.st, x.u, x.gv, dt, a["radius"], a["mass"],
                      a["striker_mass"], a["gravity"], a["cc"], a["gp"], a["elem_nodes"],
                      a["elem"], a["ke"], a["guide_elems"], x.bg_elem, x.bg_state, x.tan_bb,
                      x.tan_bg, flags, a["ray"], a["mdiag"], a["me"], fb, tb, fg, fn, np.zeros(6),
                      np.zeros(6), pw)
    return fb, tb, fg, fn, fs


def _energy(s: DemSetup, x: _State, flags: np.ndarray) -> float:
    """Potential energy of a state (contacts, guide strain, gravity)."""
    a = s.arrays
    out = np.zeros(4)
    dem2d_energy(x.pos, x.vel, x.omg, x.st, x.u, x.gv, a["radius"], a["mass"], a["inertia"],
                 a["striker_mass"], a["gravity"], a["cc"], a["gp"], a["elem_nodes"], a["elem"],
                 a["ke"], a["guide_elems"], x.bg_elem, x.bg_state, x.tan_bb, x.tan_bg, flags,
                 a["mdiag"], a["me"], np.zeros(6), out)
    return out[1] + out[2] + out[3]


RAMP_STEPS = 8  # settle: gravity is raised in this many equal load steps, ...
RAMP_TOLERANCE = 5e-2  # ... each relaxed to this residual (bead weights) before the next
RAMP_HOLD = 8  # ... within at most this many chunks of 1 / omega_1 (10x for the last)
COLLAPSE_GAP = 0.02  # settle: a gap of this many radii between beads = the chain collapsed


def relax(scene: Scene, s: DemSetup, x: _State, flags: np.ndarray, weight: float) -> tuple:
    """Damped dynamic relaxation towards the static state (soft guides), in place.

    Real masses, friction off, the striker away; a viscous drag on the beads and
    mass-proportional damping on the guides, both at the rate of the guides' first bending
    mode (near-critical for it; every faster mode decays at least as fast). dt is set by
    the static contact stiffness and the beam, not by the impact.

    Gravity is *ramped*: raised in ``RAMP_STEPS`` equal load steps, each relaxed close to
    its equilibrium before the next (quasi-static loading), the last one fully. Soft guides
    make the chain's static state a geometrically nonlinear one (the upper beads rest on
    the inner guide, the lower ones on the outer guide, and the guides spread where the
    chain changes sides); switching full gravity on at once throws the chain over a small
    barrier to another, more collapsed state even where the gently loaded chain has an
    equilibrium. Following the load path also tells where an equilibrium stops existing
    (a fold): the chain collapses (consecutive beads come apart) at a fraction of
    gravity. Returns (steps taken, gravity fraction at collapse or None).
    """
    a = s.arrays
    n = scene.beads.count
    w1 = 2 * math.pi * s.first_bending_frequency
    load = 3.0 * n * weight  # the chain's weight, with a margin for its thrust
    a_max = float(a["cc"][:, 0].max())
    k = 1.5 * a_max ** (2 / 3) * load ** (1 / 3)
    w_max = max(2 * math.sqrt(k / scene.beads.mass), s.max_frequency)
    dt = 0.5 * 2.0 / w_max
    m = max(1, int(math.ceil(1.0 / (w1 * dt))))  # steps per chunk: 1 / omega_1
    ray = np.array([w1, 0.0, w1])
    rflags = flags.copy()
    rflags[FLAG_RAYLEIGH] = 1
    out_fast = np.zeros((1, 2))
    out_slow = np.zeros((2, len(SLOW_COLUMNS)))
    steps = 0
    collapse = None
    for c in range(RAMP_STEPS):
        frac = (c + 1) / RAMP_STEPS
        last = c == RAMP_STEPS - 1
        # quasi-static: each load step is relaxed before the next one (to RAMP_TOLERANCE;
        # the last one to STATIC_TOLERANCE)
        tol = (STATIC_TOLERANCE if last else RAMP_TOLERANCE) * weight
        for _ in range(RAMP_HOLD * (10 if last else 1)):
            integrate_dem2d(x.pos, x.vel, x.omg, x.st, x.u, x.gv, a["radius"], a["mass"],
                            a["inertia"], a["striker_mass"], frac * a["gravity"], a["cc"],
                            a["gp"], a["elem_nodes"], a["elem"], a["ke"], a["guide_elems"],
                            x.bg_elem, x.bg_state, x.tan_bb, x.tan_bg, rflags, ray,
                            a["mdiag"], a["me"], a["minv_diag"], a["mchol"], s.monitor, dt,
                            m, m, m,
                            1.0, 1e300, out_fast, out_slow)
            steps += m
            fb, _tb, fg, _fn, _fs = _forces(s, x, flags)
            fb[:, 1] += (1.0 - frac) * weight  # the residual at this fraction of gravity
            gap = np.hypot(*np.diff(x.pos, axis=0).T) - 2 * scene.beads.radius
            if gap.max() > COLLAPSE_GAP * scene.beads.radius:  # buckled in its guides
                collapse = frac
                break
            if max(np.abs(fb).max(), np.abs(fg[s.frame.free]).max()) < tol:
                break
        if collapse is not None:
            break
    x.vel[:] = 0.0
    x.omg[:] = 0.0
    x.gv[:] = 0.0
    return steps, collapse


def settle(scene: Scene, s: DemSetup, x: _State, max_iter: int = 60) -> dict:
    """Static equilibrium under gravity (frictionless), in place. Returns diagnostics.

    The frictionless forces are exactly minus the gradient of the potential energy (contacts,
    guide strain, gravity), so the equilibrium is its minimum: Newton steps on the
    finite-difference Hessian, Levenberg-regularised and accepted when the energy falls.
    With soft guides, a damped dynamic relaxation (``relax``) first brings the state close,
    and Newton polishes it.
    """
    n = scene.beads.count
    a = s.arrays
    weight = scene.beads.mass * scene.gravity
    # first guess: the 1-D preload (contact c from the top carries c + 1 bead weights)
    beam = bool(s.flags[FLAG_BEAM])
    first = 1.0 / RAMP_STEPS if beam else 1.0  # relax starts at this fraction of gravity
    below = np.array([((n - i) * first * weight / a["cc"][i + 1, 0]) ** (2 / 3)
                      for i in range(n)])
    x.pos[:, 1] -= np.cumsum(below[::-1])[::-1]
    free = np.flatnonzero(s.frame.free) if beam else np.zeros(0, dtype=np.int64)
    flags = s.flags.copy()
    flags[FLAG_FRICTION] = 0
    x.st[:] = (1e3 * s.geometry.top + 1.0, 0.0)  # striker out of reach
    relax_steps, collapse = relax(scene, s, x, flags, weight) if beam else (0, None)
    if collapse is not None:
        raise SimulationError(_buckling_message(scene, collapse))
    step = np.full(2 * n + free.size, 1e-10)  # finite-difference steps: m, and rad
    step[2 * n:][(free % 3) == 2] = 1e-8

    def put(z):
        x.pos[:] = z[:2 * n].reshape(n, 2)
        x.u[free] = z[2 * n:]

    def force(z):
        put(z)
        fb, _tb, fg, _fn, _fs = _forces(s, x, flags)
        return np.concatenate([fb.ravel(), fg[free]])

    def energy(z):
        put(z)
        return _energy(s, x, flags)

    z = np.concatenate([x.pos.ravel(), x.u[free]])
    lam = 1e-8
    max_step = 0.05 * scene.beads.radius
    r = force(z)
    pi = energy(z)
    evaluations = 2
    best_z, best_r = z.copy(), np.abs(r).max()
    for iteration in range(max_iter):  # noqa: B007
        if np.abs(r).max() < STATIC_TOLERANCE * weight:
            break
        hess = np.empty((z.size, z.size))
        for j in range(z.size):
            zj = z.copy()
            zj[j] += step[j]
            hess[:, j] = -(force(zj) - r) / step[j]
        evaluations += z.size
        hess = 0.5 * (hess + hess.T)
        d = np.maximum(np.abs(np.diag(hess)), 1e-12 * np.abs(np.diag(hess)).max())
        while True:
            try:
                dz = np.linalg.solve(hess + lam * np.diag(d), r)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            big = np.abs(dz).max() / max_step
            if big > 1.0:  # trust region: no bead may jump across a guide
                dz /= big
            z_new = z + dz
            pi_new = energy(z_new)
            r_new = force(z_new)
            evaluations += 2
            if (pi_new < pi or np.abs(r_new).max() < np.abs(r).max()) or lam > 1e12:
                break
            lam *= 10
        z, pi, r = z_new, pi_new, r_new
        if np.abs(r).max() < best_r:
            best_z, best_r = z.copy(), np.abs(r).max()
        lam = max(lam / 100, 1e-12)
        if lam > 1e3 and np.abs(r).max() < STATIC_ACCEPT * weight:
            break  # stalled at an acceptable residual
    put(best_z)
    res = float(best_r / weight)
    if not np.isfinite(res) or res > STATIC_ACCEPT:
        raise SimulationError(f"settle: no static equilibrium found (residual {res:.3g} bead "
                              f"weights after {iteration} Newton iterations)")
    return {"settle_residual": res, "settle_iterations": iteration,
            "settle_relaxation_steps": relax_steps,
            "settle_evaluations": evaluations}


def _buckling_message(scene: Scene, fraction: float) -> str:
    e = scene.guides.material.youngs_modulus
    # the guides' deflection and the chain's thrust both scale with weight / (E I): the
    # chain that buckles at a fraction f of gravity needs guides about 1 / f stiffer
    # (a lower bound: the collapse shows up after the load step that passed the fold)
    return (f"settle: no static equilibrium: the chain buckles sideways in its guides under "
            f"its own weight (it collapsed at {fraction:.0%} of gravity with guide E = "
            f"{e / 1e6:.3g} MPa; an equilibrium needs E above at least {e / fraction / 1e6:.3g}"
            f" MPa at this offset, docs/model.md); use stiffer guides, a smaller offset,"
            f" guides.clearance, or solver.settle: false")


def simulate(scene: Scene, level: str) -> RunResult:
    if level not in ("dem2d", "dem-fe"):
        raise SimulationError(f"models.dem runs dem2d or dem-fe, not {level!r}")
    if scene.solver.integrator not in ("verlet", "dopri5"):
        raise SimulationError(f"{level}: solver.integrator must be verlet or dopri5")
    s = setup(scene, level)
    n = scene.beads.count
    x = _State(s, n)
    diag = {}
    if scene.solver.settle and scene.gravity > 0:
        diag = settle(scene, s, x)
    x.st[:] = (x.pos[0, 1] + scene.beads.radius, -scene.striker.impact_velocity)
    x.tan_bb[:] = 0.0
    x.tan_bg[:] = 0.0
    t_end = run_end(scene, s)
    t_force = min(t_end, force_window_end(scene))
    dt_max = stable_dt(scene, s)
    dt, every = step_and_stride(scene, dt_max)
    slow_every = every * max(1, round(scene.solver.sample_rate / scene.solver.slow_sample_rate))
    n_steps = int(math.ceil(t_end / dt - 1e-9))
    check_step_budget(scene, n_steps, dt, t_end, _budget_hint(scene, s))
    n_fast = int(math.floor(t_force / (dt * every) + 1e-9)) + 1
    n_slow = n_steps // slow_every + 1
    out_fast = np.zeros((n_fast, 2))
    out_slow = np.zeros((n_slow, len(SLOW_COLUMNS)))
    e_in = impact_energy(scene)
    a = s.arrays
    start = time.perf_counter()
    if scene.solver.integrator == "dopri5":
        # the same sample times as Verlet's; the run ends at the last slow sample
        status, steps, kf, ks, t_reached = integrate_dem2d_dopri5(
            x.pos, x.vel, x.omg, x.st, x.u, x.gv, a["radius"], a["mass"], a["inertia"],
            a["striker_mass"], a["gravity"], a["cc"], a["gp"], a["elem_nodes"], a["elem"],
            a["ke"], a["guide_elems"], x.bg_elem, x.bg_state, x.tan_bb, x.tan_bg, s.flags,
            a["ray"], a["mdiag"], a["me"], a["minv_diag"], a["mchol"], s.monitor, dt * every,
            slow_every // every, scene.solver.rtol, scene.solver.atol, dt, e_in,
            scene.solver.energy_tolerance, out_fast, out_slow)
        dt_used = t_reached / max(steps, 1)  # the mean accepted step
    else:
        status, steps, kf, ks = integrate_dem2d(
            x.pos, x.vel, x.omg, x.st, x.u, x.gv, a["radius"], a["mass"], a["inertia"],
            a["striker_mass"], a["gravity"], a["cc"], a["gp"], a["elem_nodes"], a["elem"],
            a["ke"], a["guide_elems"], x.bg_elem, x.bg_state, x.tan_bb, x.tan_bg, s.flags,
            a["ray"], a["mdiag"], a["me"], a["minv_diag"], a["mchol"], s.monitor, dt, n_steps,
            every, slow_every, e_in, scene.solver.energy_tolerance, out_fast, out_slow)
        t_reached, dt_used = steps * dt, dt
    wall = time.perf_counter() - start
    if status != STATUS_OK:
        raise SimulationError(_failure_message(status, t_reached, dt_used, dt_max, scene))
    return _pack(scene, level, s, dt_used, dt * every, every, slow_every, steps, t_reached,
                 wall, out_fast[:kf], out_slow[:ks], e_in, diag)


def _pack(scene, level, s, dt, fast_interval, every, slow_every, steps, t_reached, wall, fast,
          slow, e_in, diag):
    """RunResult; ``dt`` is the step (DOPRI5: the mean accepted step), ``steps`` accepted."""
    e = {name: slow[:, k].copy() for k, name in enumerate(SLOW_COLUMNS)}
    gravity = e["gravity"] - e["gravity"][0]
    total = (e["kinetic"] + e["contact"] + e["guide_strain"] + gravity + e["dissipated_normal"]
             + e["dissipated_tangential"] + e["dissipated_sliding"]
             + e["dissipated_structural"])
    histories = {
        "t": np.arange(fast.shape[0]) * fast_interval,
        "sensor_force": fast[:, 0].copy(),
        "striker_force": fast[:, 1].copy(),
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
    units = {k: "J" for k in histories if k.startswith("energy_")}
    units.update(t="s", t_guide="s", sensor_force="N", striker_force="N", guide_deflection="m")
    bases = {k: ("t" if k in ("sensor_force", "striker_force") else "t_guide")
             for k in histories if k not in ("t", "t_guide")}
    meta = {"impact_energy_J": e_in, "sample_every": every, "slow_sample_every": slow_every,
            "guide_first_bending_frequency_Hz": s.first_bending_frequency,
            "guide_elements": scene.guides.elements, "chain_height_m": s.geometry.height,
            "t_end": t_reached, "integrator": scene.solver.integrator,
            "beam_integrated": int(s.flags[FLAG_BEAM]),
            "mass_matrix": scene.guides.mass_matrix, **diag}
    return RunResult(run_id=scene.run_id, model=level, status="ok", dt=dt, n_steps=steps,
                     wall_time=wall, histories=histories, units=units, time_bases=bases,
                     meta=meta)


def _failure_message(status: int, t_fail: float, dt: float, dt_max: float, scene: Scene) -> str:
    what = {1: "a non-finite value appeared", 2: "the energy balance drifted by more than "
            f"{scene.solver.energy_tolerance:g} of the impact energy"}.get(status, "it stopped")
    if scene.solver.integrator == "dopri5":
        return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms (DOPRI5, mean accepted step "
                f"{dt:.3g} s); try solver.rtol below {scene.solver.rtol:g}")
    return (f"unstable run: {what} at t = {t_fail * 1e3:.4g} ms with dt = {dt:.3g} s; a stable "
            f"dt for this scene is at most {dt_max:.3g} s (dt: auto)")


__all__ = ["simulate", "setup", "settle", "run_end", "stable_dt", "guide_frame",
           "contact_table", "DemSetup", "FLAG_INCREMENTAL", "FLAG_LUMPED", "FLAG_RAYLEIGH"]
