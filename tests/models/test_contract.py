"""The contract every model level keeps with every integrator it offers, on its reduced scene
(tests.scenes.reduced_scene: five beads, 0.6 ms, a coarse guide mesh).

For each (level, integrator) pair:

* the result: its keys, units and time bases (every history has a unit; every history but a
  time dataset names a time base that exists, has its length, starts at 0, increases and
  reaches the end of the run);
* the energy balance: kinetic + elastic + gravity + dissipated, from the energy histories
  the level returns, stays at its t = 0 value (the impact energy plus the settled chain's
  elastic energy) within ENERGY_BOUND of the impact energy;
* static equilibrium before the impact: the settled chain is at rest until the wave can
  reach the sensor, and a straight chain's sensor carries the chain's weight within the
  level's own settle accuracy;
* the impulse balance on the 1-D chain (PER_CONTACT_LEVELS), from every contact's force:
  each body's momentum, from the impulses of the forces on it, gives the kinetic energy the
  level reports;
* the form of a failure: one line, "unstable run: ..." naming when and the setting to
  change; a run over solver.max_steps refused with a message naming it.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from granchain.config import KNOWN_KEYS
from granchain.contact_laws import LAWS
from granchain.histories import HISTORIES, declared, kernel_of
from granchain.models.base import RunResult, SimulationError, max_contact_frequency, simulate
from granchain.models.registry import INTEGRATORS, LEVELS, level_integrator_pairs
from granchain.scene import Scene, impact_energy, transit_time_estimate
from tests.scenes import REDUCED_LEVELS, reduced_scene, with_solver

PAIRS = level_integrator_pairs()
PAIR_IDS = [f"{level}-{integrator}" for level, integrator in PAIRS]
# issue 23 item 2: every normal law on every (level, integrator) its twin declares it runs on
# (contact_laws.LAWS; the others are refused at config load, tests/test_normal_laws.py)
LAW_RUNS = [(level, integrator, name) for level, integrator in PAIRS
            for name, law in LAWS.items() if kernel_of(LEVELS[level]) in law.kernels
            and integrator in law.integrators[kernel_of(LEVELS[level])]]
LAW_RUN_IDS = [f"{level}-{integrator}" + ("" if name == "hertz" else f"-{name}")
               for level, integrator, name in LAW_RUNS]
# integrators whose step follows the error estimate, not solver.dt
ADAPTIVE = {name for name, integrator in INTEGRATORS.items() if integrator.adaptive}

# Largest |energy account(t) - account(0)| / impact energy on the reduced scene, at dt: auto
# (DOPRI5: rtol 1e-8). chain1d: below 1e-6 by the choice of its dt: auto (docs/model.md;
# 1-4e-7 here); the 2-D levels with Verlet: at most 1.7e-5 over the paper's runs
# (docs/results.md; 8.6e-6 here); with DOPRI5 ~2e-8 (docs/model.md; 1-6e-8 here); dem3d-fe
# with Verlet as dem-fe (8.6e-6 here).
ENERGY_BOUND = {("chain1d", "verlet"): 1e-6, ("chain1d", "takahashi_imada"): 1e-6,
                ("chain1d", "dopri5"): 1e-6, ("dem2d", "verlet"): 2e-5, ("dem2d", "dopri5"): 1e-6,
                ("dem-fe", "verlet"): 2e-5, ("dem-fe", "dopri5"): 1e-6,
                ("dem3d-fe", "verlet"): 2e-5}

# Before this fraction of the wave's transit estimate the sensor cannot feel the impact: its
# precursor reaches 1e-9 bead weights at 0.13 of it on the reduced scenes. A settled chain
# then holds its force to QUIET_FORCE; an unsettled one (solver.settle: false) falls onto
# the sensor and moves it by ~1e-3 bead weights in that time.
QUIET_FRACTION = 0.1
QUIET_FORCE = 1e-6  # bead weights
# chain1d places the chain in its exact 1-D equilibrium: its sensor force is the weight to
# rounding. The 2-D levels settle to a residual they report (meta settle_residual, in bead
# weights, the largest over the unknowns): the sensor then carries the weight to N of them.
EXACT_SETTLE = 1e-10  # relative

# Levels whose bodies the impulse balance closes from every contact's force
# ("contact_forces", which every level stores): on the 2-D levels the guides' contacts and
# friction push the beads along the chain too.
PER_CONTACT_LEVELS = ("chain1d",)
# The impulse balance is sampled at every step (one sample per step: Verlet's kicks are the
# trapezoid of the sampled forces, exact to rounding). Takahashi-Imada's recorded forces and
# velocities are its processed ones, second order apart from the kicks; DOPRI5's momentum is
# exact at its own stages, so the sampled trapezoid closes it to its quadrature error.
IMPULSE_SAMPLE_RATE = 20e6  # Hz (the reduced chain's dt: auto is 5.3e-8 s)
IMPULSE_BOUND = {"verlet": 1e-10, "takahashi_imada": 2e-6, "dopri5": 5e-6}  # of E_in

# Where the step budget is not checked before a run: chain1d's DOPRI5 does not count its
# steps in advance (models/chain1d.py); the 2-D levels estimate them at the Verlet step.
BUDGET_UNCHECKED = {("chain1d", "dopri5")}

UNSTABLE = re.compile(r"^unstable run: .+ at t = (?P<t>\d+(\.\d+)?(e[+-]?\d+)?) ms\b")
SECONDS = re.compile(r"(\d+(?:\.\d+)?(?:e[+-]?\d+)?) s\b")


def run_level(level: str, scene: Scene) -> RunResult:
    """The registered level's own run of ``scene`` (reduced scenes name it: solver.model)."""
    assert scene.solver.model == level
    return simulate(scene, LEVELS[level])


def law_scene(level: str, integrator: str, law: str, **overrides) -> Scene:
    """The reduced scene with ``law`` on every contact role (Hertz: the scene as it was)."""
    if law != "hertz":
        overrides["contact__normal_law"] = law
    return reduced_scene(level, integrator, **overrides)


@pytest.fixture(scope="module", params=LAW_RUNS, ids=LAW_RUN_IDS)
def reduced(request) -> tuple[str, str, Scene, RunResult]:
    level, integrator, law = request.param
    scene = law_scene(level, integrator, law)
    return level, integrator, scene, run_level(level, scene)


# the extrema over every step: one value each (max_overlap: one per contact type), on no time
# base (tests/test_step_extrema.py checks them)
STEP_EXTREMA = {h.name for h in HISTORIES if all(h.time_base(k) is None for k in h.kernels)}


def time_datasets(result: RunResult) -> set[str]:
    return {"t", *result.time_bases.values()}


def energy_account(result: RunResult) -> np.ndarray:
    """kinetic + elastic + gravity + dissipated: the sum of the energy histories the
    declaration puts in the account (History.energy; not the parts of one, such as
    dem3d-fe's strain energy by mechanism)."""
    terms = [v for k, v in result.histories.items() if declared(k).energy]
    return np.sum(terms, axis=0)


# --- result keys, units and time bases -------------------------------------------------------


def test_result_says_what_ran_and_that_it_is_ok(reduced):
    level, integrator, scene, result = reduced
    assert (result.status, result.error) == ("ok", "")
    assert result.model == level and result.run_id == scene.run_id
    assert result.meta["integrator"] == integrator
    assert result.meta["impact_energy_J"] == impact_energy(scene)
    assert result.n_steps > 0 and 0 < result.dt < scene.solver.t_end


def test_every_history_has_a_unit_and_a_time_base_of_its_length(reduced):
    level, _, scene, result = reduced
    h = result.histories
    required = {"t", "sensor_force", "striker_force", "energy_kinetic", "energy_contact",
                "energy_gravity", "energy_error"}
    assert required <= h.keys()
    assert any(k.startswith("energy_dissipated") for k in h)
    # every level: every contact's force, c = 0..N (issue 24 item 2)
    assert h["contact_forces"].shape == (h["t"].size, scene.beads.count + 1)
    assert set(result.units) == set(h)
    times = time_datasets(result)
    assert set(result.time_bases) == set(h) - times - STEP_EXTREMA
    assert STEP_EXTREMA - {"step_max_deflection"} <= h.keys()
    for name, values in h.items():
        if name in STEP_EXTREMA:
            continue
        assert np.all(np.isfinite(values)), name
        if name in times:
            assert result.units[name] == "s"
            continue
        base = h[result.time_bases[name]]
        assert values.shape[0] == base.shape[0], name
        kind = "J" if name.startswith("energy_") else "N" if "force" in name else "m"
        assert result.units[name] == kind, name
    for name in times:
        t = h[name]
        spacing = np.diff(t)
        assert t[0] == 0.0 and spacing.min() > 0, name
        # uniform samples that reach the end of the run
        assert np.allclose(spacing, spacing[0], rtol=1e-9), name
        assert scene.solver.t_end - spacing[0] < t[-1] <= scene.solver.t_end * (1 + 1e-12)


def test_no_contact_pulls(reduced):
    _, _, _, result = reduced
    h = result.histories
    assert h["sensor_force"].min() >= 0.0 and h["striker_force"].min() >= 0.0
    assert h["sensor_force"].max() > 10 * h["sensor_force"][0]  # the wave reached it


# --- energy balance --------------------------------------------------------------------------


def test_energy_balance_closes(reduced):
    level, integrator, scene, result = reduced
    h = result.histories
    e_in = impact_energy(scene)
    assert h["energy_kinetic"][0] == pytest.approx(e_in, rel=1e-12)  # only the striker moves
    account = energy_account(result)
    drift = account - account[0]
    assert np.abs(drift).max() <= ENERGY_BOUND[level, integrator] * e_in
    # the level's own energy_error is this account
    np.testing.assert_allclose(h["energy_error"], drift, rtol=0, atol=1e-12 * e_in)
    # ... and the wave moved energy about: the bound is not met by standing still
    assert h["energy_kinetic"].min() < 0.9 * e_in
    # a yielding law books its plastic work in its own channel, which the account holds
    # (the reduced striker passes the steel's yield: 7 % of the impact energy)
    if LAWS[scene.contact.law("steel_steel")].needs_yield_pressure:
        assert result.units["energy_dissipated_plastic"] == "J"
        assert h["energy_dissipated_plastic"][-1] > 0.01 * e_in
    else:
        assert "energy_dissipated_plastic" not in h


# --- static equilibrium before the impact ----------------------------------------------------


def test_settled_chain_is_at_rest_until_the_wave_can_arrive(reduced):
    _, _, scene, result = reduced
    h = result.histories
    quiet = h["t"] <= QUIET_FRACTION * transit_time_estimate(scene)
    assert quiet.sum() >= 10
    drift = np.abs(h["sensor_force"][quiet] - h["sensor_force"][0])
    assert drift.max() <= QUIET_FORCE * scene.beads.mass * scene.gravity


@pytest.mark.parametrize("level, integrator, law", LAW_RUNS, ids=LAW_RUN_IDS)
def test_straight_chain_sensor_carries_the_chain_weight(level, integrator, law):
    scene = law_scene(level, integrator, law, offset=0.0)
    result = run_level(level, scene)
    bead_weight = scene.beads.mass * scene.gravity
    weight = scene.beads.count * bead_weight
    settle = result.meta.get("settle_residual")
    tolerance = (EXACT_SETTLE * weight if settle is None
                 else scene.beads.count * settle * bead_weight)
    assert abs(result.histories["sensor_force"][0] - weight) <= tolerance


def test_an_unsettled_chain_is_not_at_rest():
    # what the quiet-window check catches: the chain placed at zero overlap falls
    scene = reduced_scene("chain1d", solver__settle=False)
    h = run_level("chain1d", scene).histories
    quiet = h["t"] <= QUIET_FRACTION * transit_time_estimate(scene)
    drift = np.abs(h["sensor_force"][quiet] - h["sensor_force"][0]).max()
    assert drift > 100 * QUIET_FORCE * scene.beads.mass * scene.gravity


# --- impulse balance -------------------------------------------------------------------------


@pytest.mark.parametrize("level, integrator",
                         [p for p in PAIRS if p[0] in PER_CONTACT_LEVELS],
                         ids=[i for p, i in zip(PAIRS, PAIR_IDS, strict=True)
                              if p[0] in PER_CONTACT_LEVELS])
def test_each_body_moves_with_the_impulse_of_its_contacts(level, integrator):
    """Body i (0: the striker, then the beads from the top) is pushed up by contact i below
    it and down by contact i - 1 above it: p_i(t) = p_i(0) + int (F_i - F_{i-1} - m_i g) dt,
    and sum p_i^2 / 2 m_i must be the kinetic energy the level reports."""
    rate = IMPULSE_SAMPLE_RATE
    scene = reduced_scene(level, integrator, solver__sample_rate=rate)
    if integrator not in ADAPTIVE:
        scene = with_solver(scene, dt=1.0 / rate)  # one sample per step
    result = run_level(level, scene)
    assert result.meta["sample_every"] == 1
    h = result.histories
    forces = h["contact_forces"]
    mass = np.full(forces.shape[1], scene.beads.mass)
    mass[0] = scene.striker.mass
    net = forces - mass * scene.gravity
    net[:, 1:] -= forces[:, :-1]
    momentum = cumulative_trapezoid(net, h["t"], axis=0, initial=0.0)
    momentum[:, 0] -= scene.striker.mass * scene.striker.impact_velocity
    kinetic = (momentum**2 / (2 * mass)).sum(axis=1)
    e_in = impact_energy(scene)
    assert np.abs(kinetic - h["energy_kinetic"]).max() <= IMPULSE_BOUND[integrator] * e_in


# --- the form of failures --------------------------------------------------------------------


def assert_unstable_message(message: str, scene: Scene) -> str:
    """One line, "unstable run: <what> at t = <time in the run> ms ...", naming a setting."""
    assert "\n" not in message
    match = UNSTABLE.match(message)
    assert match, message
    assert 0.0 <= float(match["t"]) * 1e-3 <= scene.solver.t_end
    keys = set(re.findall(r"\bsolver\.[a-z_]+", message))
    assert keys <= set(KNOWN_KEYS), message
    assert keys or "dt: auto" in message, message
    return message


@pytest.mark.parametrize("level, integrator", PAIRS, ids=PAIR_IDS)
def test_energy_growth_past_the_tolerance_is_one_line(level, integrator):
    scene = with_solver(reduced_scene(level, integrator), energy_tolerance=1e-12)
    with pytest.raises(SimulationError) as err:
        run_level(level, scene)
    message = assert_unstable_message(str(err.value), scene)
    assert "more than 1e-12 of the impact energy" in message


@pytest.mark.parametrize("level, integrator",
                         [p for p in PAIRS if p[1] not in ADAPTIVE],
                         ids=[i for p, i in zip(PAIRS, PAIR_IDS, strict=True)
                              if p[1] not in ADAPTIVE])
def test_a_step_past_the_stability_limit_is_one_line_with_a_stable_step(level, integrator):
    base = reduced_scene(level, integrator)
    limit = 2.0 / max_contact_frequency(base)  # omega dt = 2 for the stiffest bead oscillator
    dt = 4 * limit
    scene = with_solver(base, dt=dt, sample_rate=1.0 / dt)
    with pytest.raises(SimulationError) as err:
        run_level(level, scene)
    message = assert_unstable_message(str(err.value), scene)
    used, *advised = (float(x) for x in SECONDS.findall(message))
    assert used == pytest.approx(dt, rel=5e-3)  # "with dt = ... s", as printed (3 digits)
    assert advised and max(advised) < limit  # the step it advises is stable
    assert "dt: auto" in message


@pytest.mark.parametrize("level, integrator", PAIRS, ids=PAIR_IDS)
def test_a_run_over_the_step_budget_is_refused_naming_solver_max_steps(level, integrator):
    scene = with_solver(reduced_scene(level, integrator), max_steps=10)
    if (level, integrator) in BUDGET_UNCHECKED:
        result = run_level(level, scene)
        assert result.status == "ok" and result.n_steps > 10
        return
    with pytest.raises(SimulationError) as err:
        run_level(level, scene)
    message = str(err.value)
    assert "\n" not in message
    assert re.match(r"^the run needs \d", message), message
    assert "more than solver.max_steps = 10;" in message
    hints = set(re.findall(r"\bsolver\.[a-z_]+", message.split(";", 1)[1]))
    assert hints and hints <= set(KNOWN_KEYS), message


def test_every_registered_pair_has_a_reduced_scene_and_its_bounds():
    # a level or an integrator registered later joins this suite by declaring these
    assert PAIRS and set(REDUCED_LEVELS) == set(LEVELS)
    assert set(ENERGY_BOUND) == set(PAIRS)
    assert {integrator for _, integrator in PAIRS} <= set(IMPULSE_BOUND)
    assert all(math.isfinite(b) and b > 0 for b in ENERGY_BOUND.values())


@pytest.mark.parametrize(("level", "integrator"), [("chain1d", "verlet"), ("dem2d", "verlet")])
def test_the_step_budget_hint_names_the_key_that_set_dt(level, integrator):
    """issue 13 item 9: past solver.max_steps, the hint names solver.dt when the user set dt
    and solver.dt_safety when dt is auto."""
    auto = with_solver(reduced_scene(level, integrator), max_steps=10)
    explicit = with_solver(auto, dt=1e-8)
    for scene, key, other in ((auto, "solver.dt_safety", "solver.dt"),
                              (explicit, "solver.dt", "solver.dt_safety")):
        if level == "dem2d":  # without elastic guides t_end: auto is the force window only
            assert scene.guides.rigid
        with pytest.raises(SimulationError) as err:
            run_level(level, scene)
        hint = str(err.value).split(";", 1)[1]
        assert f"a larger {key}" in hint and other not in hint.replace(key, ""), hint
