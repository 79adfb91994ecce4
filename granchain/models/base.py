"""What every model level shares: the run result, time scales derived from the scene, and the
check of a run's contacts against the Hertz model's validity (docs/validity.md)."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import math
from dataclasses import dataclass, field

import numpy as np

from granchain import analysis
from granchain.assembly import (
    BEAD_BEAD,
    BEAD_GUIDE,
    CONTACT_TYPES,
    GUIDE,
    LAW_HERTZ_A,
    LAW_TSUJI,
    NORMAL_LAW,
    SENSOR,
    STRIKER_BEAD,
    Assembly,
    assemble,
    chain_path,
    effective_modulus,
    effective_radius,
    guide_contact_material,
    yield_onset,
)
from granchain.contact_laws import BY_ID, HERTZ_LAW, LAWS
from granchain.core import elliptic_hertz
from granchain.models.plan import RunPlan
from granchain.models.registry import LEVELS, Level, either, has, sensor_cap_refusal
from granchain.roles import of_role
from granchain.scene import (
    LOADING_MARGIN,
    Scene,
    Solver,
    force_window_end,
    free_fall_speed,
    impact_energy,
    leaves_plane,
    level_for,
    loading_end,
    transit_time_estimate,
)


@dataclass
class RunResult:
    """What a worker hands back to the driver: arrays and numbers, nothing else."""

    run_id: str
    model: str
    status: str  # ok | failed
    error: str = ""
    dt: float = math.nan
    n_steps: int = 0
    wall_time: float = 0.0
    histories: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    time_bases: dict[str, str] = field(default_factory=dict)  # history -> its time dataset
    derived: dict[str, float] = field(default_factory=dict)
    meta: dict[str, float | int | str] = field(default_factory=dict)
    # physics the run found questionable but not wrong (stored with the run, shown by show
    # and report); the scene's own config warnings are added by the sweep driver
    warnings: list[str] = field(default_factory=list)
    # the force probes' table (quantities.probe_table; config sensors:), None without probes
    probe_table: np.ndarray | None = None


# Contact types in the order of the ``max_overlap`` history (m, shape (4,)): each entry is the
# largest overlap of that type over the run, NaN for a type the level does not have.


class SimulationError(RuntimeError):
    """A run that cannot produce a trustworthy result (blow-up, energy growth, bad setup)."""


def static_load(scene: Scene, x) -> float:
    """N: a bound on the static load a contact carries: the whole chain's and the striker's
    weight (at full g, whatever the chain's inclination) and the precompression."""
    return ((bead_mass_total(x) + scene.striker.mass) * scene.gravity
            + scene.striker.precompression)


def peak_force_bound(scene: Scene) -> float:
    """An upper bound on any bead contact force during the run.

    No contact can hold more elastic energy than the impact brought in, so the overlap of a
    contact with Hertz coefficient A is at most (5 E / (2 A))^(2/5), on top of the static
    preload of the whole chain's weight.
    """
    x = assemble(scene)
    a_max = _stiffest(x)
    energy = impact_energy(scene) + scene.striker.mass * scene.gravity * float(x.radius[1])
    weight = static_load(scene, x)
    row = HERTZ_LAW.coefficient_row(a_max)  # Hertz's loading curve (contact_laws)
    delta = HERTZ_LAW.overlap_at_work(row, energy) + HERTZ_LAW.overlap_at_force(row, weight)
    return HERTZ_LAW.force_at_overlap(row, delta)


def max_contact_frequency(scene: Scene) -> float:
    """omega_max of the stiffest bead oscillator: a bead between two contacts at the bound."""
    x = assemble(scene)
    a_max = _stiffest(x)
    f = peak_force_bound(scene)
    k = HERTZ_LAW.stiffness_at_force(HERTZ_LAW.coefficient_row(a_max), f)  # at that force
    laws = chain_laws(scene)
    if laws is not None:  # a law's own bound (Thornton unloads stiffer than it loads)
        energy = impact_energy(scene) + scene.striker.mass * scene.gravity * float(x.radius[1])
        weight = static_load(scene, x)
        ids, rows = laws
        k = max(BY_ID[int(i)].stiffness_bound(row, energy, weight) for i, row in zip(
            ids, rows, strict=True))
    m_min = min(float(x.mass[1:].min()), scene.striker.mass)
    omega = 2.0 * math.sqrt(k / m_min)
    if scene.sensor_spring:  # the cap between the bead's contact and its spring
        omega = max(omega, math.sqrt((k + scene.sensor_stiffness) / scene.sensor_cap_mass))
    return omega


def _stiffest(x: Assembly) -> float:
    """The largest Hertz coefficient of the chain's contacts (striker, beads, sensor)."""
    return float(x.params[x.chain, LAW_HERTZ_A].max())


def bead_mass_total(x: Assembly) -> float:
    """kg of every bead (N m for a uniform chain, as it always was computed)."""
    return x.count * float(x.mass[1]) if x.uniform else math.fsum(x.mass[1:].tolist())


def normal_contacts(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Hertz A and Tsuji gamma / delta^(1/4) of contacts 0..N along the chain: striker-bead
    (0), bead-bead, bead-sensor (N; a fixed sensor: the effective mass is the bead's, a cap
    on a spring: the reduced mass), the assembly's rows. Every level's contact table starts
    from these."""
    x = assemble(scene)
    return (x.params[x.chain, LAW_HERTZ_A].copy(), x.params[x.chain, LAW_TSUJI].copy())


def _law_rows(x: Assembly, rows: slice) -> tuple[np.ndarray, np.ndarray] | None:
    """The law ids and parameter rows (contact_laws.PARAM_*) of the assembly's ``rows``, as
    fresh writable arrays for the kernels, or None where every one is Hertz (the kernels'
    Hertz loop, bit for bit as before the law interface)."""
    ids = x.law[rows]
    if (ids == HERTZ_LAW.law_id).all():
        return None
    return ids.copy(), x.params[rows, NORMAL_LAW].copy()  # C order, writable


def chain_laws(scene: Scene) -> tuple[np.ndarray, np.ndarray] | None:
    """The normal law ids and parameter rows of contacts 0..N along the chain (the
    assembly's, as ``normal_contacts`` orders them), or None when they are Hertz."""
    x = assemble(scene)
    return _law_rows(x, x.chain)


def guide_laws(scene: Scene, lines: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The bead-guide contacts' law ids and parameter rows (the assembly's, a tube holder's
    projected), one per pair k = bead x ``lines`` + guide line as the 2-D kernels number
    them, or None for Hertz."""
    x = assemble(scene)
    rows = _law_rows(x, x.guide)
    if rows is None:
        return None
    return np.repeat(rows[0], lines), np.repeat(rows[1], lines, axis=0)


def auto_dt(scene: Scene, fraction: float) -> float:
    """dt: auto = ``fraction`` (each level's own) x solver.dt_safety x the period 2 pi /
    omega_max of the stiffest oscillator (Verlet is stable for fractions below 1 / pi)."""
    period = 2 * math.pi / max_contact_frequency(scene)
    return scene.solver.dt_safety * fraction * period


def force_record_end(scene: Scene) -> float:
    """t the force record runs to under t_end: auto (and, on the 2-D levels, at most under
    any t_end): the later of the force window's end and the striker's loading term, so that
    a heavy striker's slow push is held to its peak."""
    return max(force_window_end(scene), loading_end(scene))


def auto_t_end(scene: Scene, guide_period: float = 0.0) -> float:
    """t_end: auto, the one rule of every level and of the dry run's estimate:
    ``force_record_end``, and on bending guides (dem-fe) at least solver.guide_periods x
    their first bending period ``guide_period`` (s; 0 where the guides do not bend)."""
    return max(force_record_end(scene), scene.solver.guide_periods * guide_period)


def step_and_stride(scene: Scene, dt_max: float) -> tuple[float, int]:
    """(dt, steps between samples): the user's dt, or the largest step up to ``dt_max`` that
    divides the sample interval, so that samples fall exactly on steps."""
    interval = 1.0 / scene.solver.sample_rate
    if scene.solver.dt is not None:
        return scene.solver.dt, max(1, round(interval / scene.solver.dt))
    every = max(1, math.ceil(interval / dt_max))
    return interval / every, every


def sampling(scene: Scene, t_end: float, dt_max: float) -> tuple[float, int, int, int]:
    """(dt, steps between samples, n_steps, n_samples) with samples falling on steps."""
    dt, every = step_and_stride(scene, dt_max)
    n_samples = int(math.floor(t_end / (dt * every) + 1e-9)) + 1
    return dt, every, (n_samples - 1) * every, n_samples



def state_every(scene: Scene) -> int | None:
    """Force samples (solver.sample_rate) between two state samples
    (solver.state_sample_rate, at most the sample rate: config); None: state sampling off."""
    rate = scene.solver.state_sample_rate
    if rate is None:
        return None
    return max(1, round(scene.solver.sample_rate / rate))


def state_rows(every: int, samples: int) -> int:
    """State rows of a run whose time base ``t`` has ``samples`` rows: every ``every``-th."""
    return (samples - 1) // every + 1


def _duration(t: float) -> str:
    return f"{t:.4g} s" if t >= 1.0 else f"{t * 1e3:.4g} ms"


def speed_key(scene: Scene) -> str:
    """The key that set the impact speed: striker.drop_height where the speed is its
    free fall sqrt(2 g h) (impact_velocity: auto), else striker.impact_velocity."""
    if scene.gravity_along > 0 and scene.striker.impact_velocity == free_fall_speed(scene):
        return "striker.drop_height"
    return "striker.impact_velocity"


def auto_t_end_cause(scene: Scene, guide_period: float = 0.0) -> str:
    """What makes t_end: auto as long as it is, in words with the keys that shorten it (a
    refusal's hint: the physics, not the step): the guides' bending periods, a heavy
    striker's loading time, or the wave's transit of the chain, whose Nesterenko speed
    falls with the impact speed (as v^(1/5): a wave from 1e-9 m/s crawls)."""
    t = auto_t_end(scene, guide_period)
    window, loading = force_window_end(scene), loading_end(scene)
    if scene.solver.guide_periods * guide_period > max(window, loading):
        return (f"t_end: auto covers {scene.solver.guide_periods:g} period(s) of the guides' "
                f"first bending mode ({guide_period * 1e3:.4g} ms); set solver.guide_periods "
                "(0: the force window only) or solver.t_end")
    if loading > window:
        return (f"t_end: auto = {_duration(t)} holds the {scene.striker.mass * 1e3:g} g "
                f"striker's push on the chain ({LOADING_MARGIN:g} x its loading time, "
                "docs/model.md section 5.3): a lighter striker (striker.masses) or an "
                "explicit solver.t_end shortens it")
    transit = transit_time_estimate(scene)
    speed = chain_path(assemble(scene)) / transit
    return (f"t_end: auto = {_duration(t)} because the wave crosses the "
            f"{scene.beads.count}-bead chain at its Nesterenko speed {speed:.3g} m/s (a "
            f"transit of {_duration(transit)}) for an impact at "
            f"{scene.striker.impact_velocity:.3g} m/s ({speed_key(scene)}; the wave speed "
            "grows as v^(1/5)): a faster impact, a shorter chain or an explicit solver.t_end "
            "shortens it")


# The stability guard allows solver.energy_tolerance x the impact energy of drift; the
# balance it checks sums the chain's potential energy in gravity, whose round-off in double
# precision is 1e-15 - 3e-14 of it over a paper run (measured on chain1d, dem2d, dem-fe at
# impact speeds 1e-5 - 1e-4 m/s). Below ENERGY_RESOLUTION of it (a factor 30 above the
# worst) the guard measures round-off, not the integration: a failure then names the weak
# impact, not the step.
ENERGY_RESOLUTION = 1e-12


def potential_energy_scale(scene: Scene) -> float:
    """J: the chain's and the striker's potential energy in gravity above the sensor face
    (beads at mid-height on average, the striker at the top), the largest term of a run's
    energy balance."""
    x = assemble(scene)
    n = scene.beads.count
    if x.uniform:
        height, mass = 2 * float(x.radius[1]) * n, 0.5 * n * float(x.mass[1])
    else:
        height, mass = 2 * float(x.radius[1:].sum()), 0.5 * bead_mass_total(x)
    return (scene.gravity * height * (mass + scene.striker.mass)
            + scene.striker.precompression * height)


# solver.energy_tolerance as declared (scene.Solver): the guard a plausible run has
DEFAULT_ENERGY_TOLERANCE = Solver.__dataclass_fields__["energy_tolerance"].metadata[
    "setting"].default


def weak_impact_hint(scene: Scene) -> str | None:
    """The physical cause of an energy-guard failure whose allowance (solver.energy_tolerance
    x the impact energy) is lost in round-off (ENERGY_RESOLUTION), with the key to change: a
    weak impact (even the default tolerance would not see it: the speed's key) or a
    tolerance set too fine (solver.energy_tolerance); None where the guard can see the
    drift (the step, or the integration, is then the suspect)."""
    e_in, tolerance = impact_energy(scene), scene.solver.energy_tolerance
    scale = potential_energy_scale(scene)
    floor = ENERGY_RESOLUTION * scale
    if tolerance * e_in >= floor:
        return None
    lost = (f"is lost in the round-off of the chain's {scale:.3g} J of potential energy in "
            f"gravity (below {ENERGY_RESOLUTION:g} of it)")
    if max(tolerance, DEFAULT_ENERGY_TOLERANCE) * e_in < floor:
        return (f"not a step-size problem: the impact at {scene.striker.impact_velocity:.3g} "
                f"m/s brings {e_in:.3g} J, and the guard's {tolerance:g} of it, "
                f"{tolerance * e_in:.3g} J, {lost}; give a faster impact ({speed_key(scene)})")
    return (f"not a step-size problem: solver.energy_tolerance = {tolerance:g} of the impact "
            f"energy, {tolerance * e_in:.3g} J, {lost}; raise solver.energy_tolerance")


def step_key(scene: Scene) -> str:
    """The key that lengthens the step: solver.dt where the user set it, else dt_safety."""
    return "solver.dt" if scene.solver.dt is not None else "solver.dt_safety"


def check_step_budget(scene: Scene, n_steps: int, dt: float, t_end: float, hint: str) -> None:
    """Refuse a run that needs more than ``solver.max_steps`` steps (the config refuses it
    first, from an estimate; this is the exact count, before the run is built further)."""
    if n_steps > scene.solver.max_steps:
        raise SimulationError(
            f"the run needs {n_steps:,} steps (t_end = {t_end * 1e3:.4g} ms at dt = {dt:.3g} s)"
            f", more than solver.max_steps = {scene.solver.max_steps:,}; {hint}")


@dataclass(frozen=True)
class ContactKind:
    """One contact type of the chain as its Hertz law sees it: f = (4/3) sqrt(R_eff) E* d^1.5."""

    name: str  # in CONTACT_TYPES
    radius: float  # R_eff, m
    modulus: float  # E*, Pa
    materials: tuple  # the two bodies' materials (Materials, or a stored scene's namespaces)
    # one contact's approach per unit of the overlap the kernel tracks: cos(theta) for a tube
    # of a +-theta holder (the in-plane overlap, projected on the tube's normal), else 1
    approach: float = 1.0
    # R_p of p0 = (2 E*/pi) sqrt(approach / R_p): R_eff for a circle; the ellipse's for a
    # sphere on a cylinder (core.elliptic_hertz.pressure_radius); 0: the same as radius
    pressure_radius: float = 0.0

    def overlap_ratio(self, overlap):
        """One contact's approach over its R_eff (small-strain validity)."""
        return analysis.overlap_ratio(np.asarray(overlap, dtype=float) * self.approach,
                                      self.radius)

    def peak_pressure(self, overlap):
        """One contact's Hertz peak pressure at the tracked overlap (Pa)."""
        return analysis.hertz_peak_pressure(np.asarray(overlap, dtype=float) * self.approach,
                                            self.pressure_radius or self.radius, self.modulus)

    def weaker_material(self):
        """The body that yields first (lowest ``yield_onset``); None when neither has a yield
        strength."""
        known = [m for m in self.materials if getattr(m, "yield_strength", None) is not None]
        return min(known, key=yield_onset, default=None)


def contact_kinds(scene: Scene) -> tuple[ContactKind, ...]:
    """The chain's contact types in CONTACT_TYPES order, each with the R_eff and E* of its
    assembly row whose Hertz pressure at a given overlap is highest (the smallest R_eff,
    then the largest E*; every row alike in a uniform chain): the striker's and the sensor's
    flat faces on a bead (R), two beads (R_i R_j / (R_i + R_j)), a bead on a guide (the
    sphere-on-cylinder lambda R, one tube's; a viscoelastic guide at its storage modulus, as
    contacted)."""
    x = assemble(scene)
    kinds = []
    for kind, name in enumerate(CONTACT_TYPES):
        rows = np.flatnonzero(x.kind == kind)
        if rows.size == 0:  # one bead: no bead-bead contact; its own pair stands in
            kinds.append(ContactKind(name, effective_radius(x.radius[1], x.radius[1]),
                                     float(effective_modulus(*(2 * [x.materials[x.material[1]]]))),
                                     (x.materials[x.material[1]],)))
            continue
        row = int(min(rows, key=lambda r: (x.r_eff[r], -x.e_eff[r])))
        a = x.materials[x.material[x.body_i[row]]]
        j = x.body_j[row]
        b = (scene.sensor if j == SENSOR else guide_contact_material(scene, int(x.body_i[row]))
             if j == GUIDE else x.materials[x.material[j]])
        if kind == STRIKER_BEAD:  # (striker, bead), as it always was
            a, b = x.materials[0], x.materials[x.material[1]]
        pair = (a,) if kind == BEAD_BEAD and a == b else (a, b)
        approach, r_p, r_eff = 1.0, 0.0, float(x.r_eff[row])
        if kind == BEAD_GUIDE and tracks_each_tube(scene):
            r_eff, r_p = _tube_contact_radii(scene, float(x.radius[x.body_i[row]]))
        elif kind == BEAD_GUIDE:
            approach, r_p = _tube_pressure_geometry(scene, float(x.radius[x.body_i[row]]),
                                                    r_eff)
        kinds.append(ContactKind(name, r_eff, float(x.e_eff[row]), pair, approach, r_p))
    return tuple(kinds)


def tracks_each_tube(scene: Scene) -> bool:
    """Whether the scene's level tracks each tube's own contact (dem3d-fe: its bead-guide
    overlap is one tube's approach, its law the exact elliptical R_eq) rather than the
    bending plane's projection."""
    model = getattr(scene.solver, "model", "auto")
    return has(model, "out_of_plane") if model != "auto" else leaves_plane(scene)


def _tube_contact_radii(scene: Scene, radius: float) -> tuple[float, float]:
    """(R_eq, R_p) of a bead of ``radius`` on one straight tube: the exact equivalent
    radius of the elliptical contact dem3d-fe's law has, and its pressure radius
    (core.elliptic_hertz; docs/validity.md)."""
    a_curv, b_curv = elliptic_hertz.sphere_on_tube_curvatures(radius, scene.guides.radius)
    return (elliptic_hertz.equivalent_radius(a_curv, b_curv),
            elliptic_hertz.pressure_radius(a_curv, b_curv))


def _tube_pressure_geometry(scene: Scene, radius: float, r_eff: float) -> tuple[float, float]:
    """(approach, R_p) of a bead of ``radius`` on one straight tube (docs/validity.md): each
    tube's approach is cos(theta) of the in-plane overlap, and its peak pressure the ellipse's
    (Johnson 4.2) for the force the law gives there (with r_eff = lambda R, not the exact
    R_eq: the model transmits that force), so R_p = R_p,ellipse (R_eq / r_eff)^(1/3)."""
    a_curv, b_curv = elliptic_hertz.sphere_on_tube_curvatures(radius, scene.guides.radius)
    ratio = elliptic_hertz.equivalent_radius(a_curv, b_curv) / r_eff
    return (scene.guides.tube_cos,
            elliptic_hertz.pressure_radius(a_curv, b_curv) * ratio ** (1.0 / 3.0))


def _mm(length: float) -> str:
    return f"{length * 1e3:.3g} mm"


def _each_tube(kind: ContactKind, overlap: float) -> str:
    return "" if kind.approach == 1.0 else f" (each tube's approach {_mm(overlap * kind.approach)})"


def _pressure(p: float) -> str:
    return f"{p * 1e-9:.3g} GPa" if p >= 1e9 else f"{p * 1e-6:.3g} MPa"


def check_contacts(scene: Scene, result: RunResult) -> None:
    """The run's largest overlap of each contact type (history ``max_overlap``) against the
    model's validity: past ``solver.max_overlap_ratio`` of the effective radius the run
    fails (SimulationError naming the contact and by how much); a Hertz peak pressure past
    the onset of yield adds one warning per contact type to ``result.warnings``. A run
    without the history (a level that does not track it) is left as it is."""
    overlaps = result.histories.get("max_overlap")
    if overlaps is None:
        return
    kinds = contact_kinds(scene)
    overlaps = np.asarray(overlaps, dtype=float)
    ratios = np.array([k.overlap_ratio(o) for k, o in zip(kinds, overlaps, strict=True)])
    pressures = np.array([k.peak_pressure(o) for k, o in zip(kinds, overlaps, strict=True)])
    limit = scene.solver.max_overlap_ratio
    past = sorted((i for i in range(len(kinds)) if ratios[i] > limit), key=lambda i: -ratios[i])
    if past:
        i, others = past[0], past[1:]
        also = "; also past it: " + ", ".join(
            f"{kinds[j].name} {ratios[j]:.2g}" for j in others) if others else ""
        raise SimulationError(
            f"{kinds[i].name} overlap {_mm(overlaps[i])}{_each_tube(kinds[i], overlaps[i])} = "
            f"{ratios[i]:.2g} of the effective "
            f"radius {_mm(kinds[i].radius)}, past solver.max_overlap_ratio = {limit:g}: outside "
            f"Hertz's small-strain validity{also}")
    for kind, p0 in zip(kinds, pressures, strict=True):
        weaker = kind.weaker_material()
        role = "steel_guide" if kind.name == "bead_guide" else "steel_steel"
        if LAWS[scene.contact.law(role)].needs_yield_pressure:
            continue  # a yielding law models what the warning says Hertz leaves out
        if weaker is not None and p0 > yield_onset(weaker):
            factor = analysis.yield_onset_factor(weaker.poisson_ratio)
            result.warnings.append(
                f"{kind.name} contact: Hertz peak pressure p0 = {_pressure(p0)} passes the "
                f"onset of yield of {weaker.name}, {_pressure(yield_onset(weaker))} = "
                f"{factor:.3g} x its yield strength {_pressure(weaker.yield_strength)}: "
                "plastic, outside the elastic Hertz law")


# --- does the record hold its maximum? (check_record; docs/validity.md) ----------------------

# A record may not hold its maximum when the maximum lies within its last RECORD_TAIL_SAMPLES
# samples, or when it ends still rising at a fraction of the maximum or more: its last value
# at least that fraction, and the mean over its last RISING_SPAN above the mean over the
# span before by more than RISE_MIN of the maximum (a trend: an oscillation riding on a
# plateau or a falling tail is not read as a rise). The fraction is FORCE_RISING_FRACTION
# for the force record, which by design ends long after the wave's peak (past the analysis
# window), so that a force still rising at half its maximum there is a push the record cut,
# not a wave's tail; DEFLECTION_RISING_FRACTION for the guide deflection, whose record ends
# after solver.guide_periods bending periods and so may end on the next swing. Chosen
# against the paper's 52 runs (at e2f98d4; tests/test_record_end.py): their force records
# peak at 34-39 % of the record and end (as F - F(0)) at most at 0.39 of the peak (339 g at
# 40.5 mm, a rising trend of 0.02 of it; the largest trend, 0.12, ends at 0.04); their
# deflection records peak at 33-65 % of theirs and end at most at 0.95 of the maximum
# (falling), none with a rising trend. Over heavy strikers
# (benchmarks/bench_record_end.py; docs/validity.md, "Does the record hold the peak?") the
# force rule flags 135 of the 191 records cut at e2f98d4's t_end, and 3 of the 585 that the
# loading term now holds (short, strongly curved chains in rigid guides on a plateau).
RECORD_TAIL_SAMPLES = 3
# fewer samples say nothing of a record's shape (the config asks 20 across the shortest
# contact and per bending period; a record built past it, e.g. at 1 kHz, is not judged)
MIN_RECORD_SAMPLES = 20
FORCE_RISING_FRACTION = 0.5
DEFLECTION_RISING_FRACTION = 0.95
RISING_SPAN = 0.2  # of the record
RISE_MIN = 0.1  # of the maximum


def record_cut(t: np.ndarray, signal: np.ndarray, rising_fraction: float,
               step_max: float = math.nan, step_time: float = math.nan) -> str | None:
    """Why the record ``signal`` (on times ``t``) may not hold its maximum, or None when its
    maximum lies inside it: the maximum within the last RECORD_TAIL_SAMPLES samples, or the
    record still rising at its end at ``rising_fraction`` of the maximum or more (see
    RISING_SPAN). ``step_max`` (``step_time``): the maximum over every integration step,
    where the level tracks it; None for a record of fewer than MIN_RECORD_SAMPLES."""
    n = signal.size
    if n < MIN_RECORD_SAMPLES:
        return None
    i = int(np.argmax(signal))
    peak, at = float(signal[i]), float(t[i])
    if step_max > peak:  # between samples: its own time where known
        peak = step_max
        at = step_time if math.isfinite(step_time) else at
    if not peak > 0:
        return None
    if at >= t[max(n - RECORD_TAIL_SAMPLES, 0)]:
        return f"peaks within the record's last {RECORD_TAIL_SAMPLES} samples"
    span = max(1, round(RISING_SPAN * n))
    last = float(signal[-1])
    if last < rising_fraction * peak or 2 * span > n:
        return None
    rise = float(np.mean(signal[-span:])) - float(np.mean(signal[-2 * span:-span]))
    if rise > RISE_MIN * peak:
        return (f"is still rising at its end, at {last / peak:.2f} of its maximum (its last "
                f"{RISING_SPAN:.0%} {rise / peak:.2f} of the maximum above the "
                f"{RISING_SPAN:.0%} before)")
    return None


def _scalar(histories: dict[str, np.ndarray], name: str) -> float:
    value = histories.get(name)
    return float(np.asarray(value).ravel()[0]) if value is not None and np.size(value) else math.nan


def _force_cut(scene: Scene, level: str, t: np.ndarray, why: str) -> str:
    """The warning for a force record that may not hold peak_force_N, with the t_end that
    would hold it."""
    end = float(t[-1])
    rule = force_record_end(scene)
    if rule >= end + float(t[1] - t[0]):  # an explicit t_end shorter than the rule's record
        hold = (f"solver.t_end = {rule * 1e3:.4g} ms (what t_end: auto gives this scene, "
                "with the striker's loading time) would hold it")
    else:
        hold = f"try a record twice as long, solver.t_end = {2 * end * 1e3:.4g} ms"
        if not has(level, "force_record_to_t_end"):
            hold += (" (the 2-D levels record forces to the later of the force window's end "
                     "and the loading term: a longer analysis.window lengthens the record)")
    return (f"peak_force_N may be cut off by the end of the record: the sensor force {why} "
            f"(t = {end * 1e3:.4g} ms); {hold}")


def _deflection_cut(scene: Scene, result: RunResult, t: np.ndarray, why: str) -> str:
    end = float(t[-1])
    frequency = float(result.meta.get("guide_first_bending_frequency_Hz", math.nan))
    period = 1.0 / frequency if frequency > 0 else math.nan
    if scene.solver.t_end is None:
        hold = (f"solver.guide_periods = {scene.solver.guide_periods + 1:g} (one more first "
                f"bending period, {period * 1e3:.4g} ms) would hold it")
    else:
        hold = (f"solver.t_end = {(end + period) * 1e3:.4g} ms (one more first bending "
                "period) would hold it")
    return (f"max_deflection_m may be cut off by the end of the record: the guide deflection "
            f"{why} (t = {end * 1e3:.4g} ms); {hold}")


def check_record(scene: Scene, result: RunResult) -> None:
    """Whether the run's records hold the maxima its derived values report: the force record
    (``t``: the signal peak_force_N reads, with the step extremum) and the guide deflection
    (``t_guide``: max_deflection_m) against ``record_cut``. A force record that may not hold
    its maximum fails the run (SimulationError) under t_end: auto, whose loading rule should
    have held it; with an explicit solver.t_end it adds a warning to ``result.warnings``
    naming the quantity and the t_end that would hold it. A deflection record always warns,
    naming the solver.guide_periods (or t_end) that would hold it: its length is those
    periods, the config's choice (one need not hold a beating, many-mode swing), and the
    run's force results stand."""
    h = result.histories
    auto = scene.solver.t_end is None
    failures: list[str] = []
    transducer = scene.analysis.signal == "transducer" and "sensor_signal" in h
    signal = h.get("sensor_signal" if transducer else "sensor_force")
    if signal is not None and "t" in h and np.size(signal) > 1:
        f = np.asarray(signal, dtype=float)
        start = float(f[0])  # the static preload: the dynamic force F - F(0)
        step = math.nan if transducer else _scalar(h, "step_peak_force") - start
        step_time = math.nan if transducer else _scalar(h, "step_peak_time")
        why = record_cut(h["t"], f - start, FORCE_RISING_FRACTION, step, step_time)
        if why:
            message = _force_cut(scene, result.model, h["t"], why)
            (failures if auto else result.warnings).append(message)
    deflection = h.get("guide_deflection")
    if deflection is not None and "t_guide" in h and np.size(deflection) > 1:
        d = np.abs(np.asarray(deflection, dtype=float))
        why = record_cut(h["t_guide"], d, DEFLECTION_RISING_FRACTION,
                         _scalar(h, "step_max_deflection"))
        if why:
            result.warnings.append(_deflection_cut(scene, result, h["t_guide"], why))
    if failures:
        raise SimulationError("t_end: auto did not hold the record's maximum: "
                              + "; ".join(failures))


def simulate(scene: Scene, level: Level | None = None) -> RunResult:
    """Run one scene at ``level`` (default: the level it asks for, scene.level_for); raises
    SimulationError when it cannot, or when the run's contacts left the model's validity
    (check_contacts: every level's result passes here, and gets its yield warnings here),
    or when under t_end: auto its force record may not hold the peak it reports
    (check_record, which otherwise warns)."""
    level = level_for(scene) if level is None else level
    if "curved" not in level.capabilities and not scene.is_straight:
        raise SimulationError(f"solver.model: {level.name} needs a straight chain (offset 0)")
    if scene.solver.integrator not in level.integrators:
        raise SimulationError(
            f"{level.name}: solver.integrator must be {either(level.integrators)}")
    cap_refusal = sensor_cap_refusal(scene.solver.integrator) if scene.sensor_spring else None
    if cap_refusal is not None:
        raise SimulationError(f"solver.integrator must be {cap_refusal}")
    module = importlib.import_module(level.module)
    if sum(other.module == level.module for other in LEVELS.values()) > 1:
        result = module.simulate(scene, level.name)
    else:
        result = module.simulate(scene)
    check_contacts(scene, result)
    check_record(scene, result)
    return result


def run_plan(scene: Scene) -> RunPlan:
    """How ``scene``'s level would step, sample and store it (``Level.plan``). Not kept
    with the scene (``Scene.derived``): it reads the level table and the histories'
    declaration too, which an extender may change."""
    return level_for(scene).plan(scene)


def select_level(scene: Scene) -> str:
    """The name of the cheapest level that holds all the physics of the scene
    (solver.model: auto), or the level the scene names."""
    return level_for(scene).name


# --- the kernels a run compiles ----------------------------------------------------------


@dataclass(frozen=True)
class KernelVariant:
    """What sets the argument types a run's kernels are compiled for (numba compiles one
    machine code per tuple of types): its level and integrator, and the arguments the
    kernels take as None when off: the contacts' normal laws (None: all Hertz, the Hertz
    loop alone), the bead-guide laws of the 2-D levels, the state record. Runs of one
    variant load the same kernels (tests/test_cold_start.py checks it)."""

    level: str
    integrator: str
    laws: bool
    guide_laws: bool
    states: bool
    # chain1d's Verlet kernel of an undamped chain (core.chain1d.runs_undamped)
    undamped: bool = False
    # the 2-D kernels with the guides' mechanisms (core.dem2d: ``mechanisms`` True; False:
    # the plain chain's kernels, compiled without their code)
    mechanisms: bool = False

    @property
    def label(self) -> str:
        """As the sweep names it: "dem-fe/verlet", "chain1d/dopri5 (normal laws, states)"."""
        parts = [name for name, on in (("normal laws", self.laws),
                                       ("bead-guide laws", self.guide_laws),
                                       ("states", self.states),
                                       ("undamped", self.undamped),
                                       ("mechanisms", self.mechanisms)) if on]
        extra = f" ({', '.join(parts)})" if parts else ""
        return f"{self.level}/{self.integrator}{extra}"


def kernel_variant(scene: Scene) -> KernelVariant:
    """The kernel variant ``scene`` runs (``KernelVariant``), from the scene and its
    assembly alone (nothing compiled; the level's module, if it says which runs take the
    guides' mechanisms, ``kernel_mechanisms``, is imported)."""
    level = level_for(scene)
    laws = guide_laws = False
    if scene.contact.laws_used != {HERTZ_LAW.name}:  # which rows: the assembly's (1-2 ms)
        x = assemble(scene)
        laws = _law_rows(x, x.chain) is not None
        guide_laws = has(level.name, "curved") and _law_rows(x, x.guide) is not None
    # core.chain1d.runs_undamped from the scene: the chain's Tsuji coefficients are
    # alpha sqrt(m A), 0 exactly where the chain role's alpha_n is
    undamped = (level.name == "chain1d" and scene.solver.integrator == "verlet" and not laws
                and not scene.sensor_spring
                and of_role(scene.contact.alpha_n, "steel_steel") == 0.0)
    hook = getattr(importlib.import_module(level.module), "kernel_mechanisms", None)
    return KernelVariant(level=level.name, integrator=scene.solver.integrator, laws=laws,
                         guide_laws=guide_laws, states=state_every(scene) is not None,
                         undamped=undamped,
                         mechanisms=hook is not None and hook(scene, level.name))


@dataclass(frozen=True)
class KernelsPrepared:
    """What ``prepare_kernels`` did: the signatures it compiled (empty: all loaded from the
    cache) and the seconds it took (the run's set-up and settle included)."""

    label: str
    compiled: tuple[tuple[str, str], ...]
    seconds: float
    error: str | None = None


def prepare_parts(scene: Scene) -> tuple[str, ...]:
    """The parts ``prepare_kernels`` can take ``scene``'s kernels in, on as many workers:
    ("all",), or for a run that settles on a level whose module compiles kernels ``first``
    ("integrator", "first"): on one worker the integrator's kernels, the force kernel's
    first, then the settle's; on another the level's ``compile_first`` (those kernels of
    the settle and the integrator that call no force kernel: the energy kernel, the
    integrator's own callees), which the first worker meets after the force kernel's seconds
    and loads (sweep.prepare_sweep_kernels)."""
    level = level_for(scene)
    module = importlib.import_module(level.module)
    if not hasattr(module, "compile_first") or not module.settles(scene):
        return ("all",)
    return ("integrator", "first")


def prepare_kernels(scene: Scene, part: str = "all") -> KernelsPrepared:
    """Load, or compile into the cache, every kernel a run of ``scene`` calls: the run as
    ``simulate`` makes it (its set-up and settle call their kernels), stopped at its
    integrator's load (core.only_load_kernels; a level that loads no kernel runs to its
    end). A scene that fails before that reports its error; its runs will say it again.
    ``part`` (``prepare_parts``): "all"; "integrator", the integrator's kernels first (the
    run without its settle: the same argument types), then the settle's (the run stopped
    before the integrator's load); "first", the level's ``compile_first``."""
    import time

    from granchain.core import KernelsLoaded, compiled_signatures, only_load_kernels

    start = time.perf_counter()
    before = compiled_signatures()
    error = None
    try:
        if part == "first":
            level = level_for(scene)
            importlib.import_module(level.module).compile_first(scene, level.name)
        elif part == "integrator":
            unsettled = scene.replace(solver=dataclasses.replace(scene.solver, settle=False))
            for run, settle_only in ((unsettled, False), (scene, True)):
                with contextlib.suppress(KernelsLoaded), only_load_kernels(before=settle_only):
                    simulate(run)
        else:
            with only_load_kernels():
                simulate(scene)
    except KernelsLoaded:
        pass
    except Exception as exc:  # noqa: BLE001 - reported; the sweep's own runs say why
        error = f"{type(exc).__name__}: {exc}"
    return KernelsPrepared(label=kernel_variant(scene).label,
                           compiled=tuple(sorted(compiled_signatures() - before)),
                           seconds=time.perf_counter() - start, error=error)
