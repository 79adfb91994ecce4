"""The free far end (far_end: free) and the spherical striker (striker.shape: sphere):
issue 24 item 5 (docs/model.md, "The free far end" and "The spherical striker")."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest

from granchain import analysis
from granchain.assembly import LAW_HERTZ_A, assemble, effective_radius, hertz_contact_time
from granchain.config import ConfigError, build_config, check_runs
from granchain.core.chain1d import integrate_chain1d
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.structs import (
    Chain1dFixedSteps,
    Dem2dVerletRun,
    chain1d_samples,
    dem2d_histories,
)
from granchain.models import base, dem, registry
from granchain.models import chain1d as chain1d_model
from granchain.quantities import AnalysisInputs, RunSignals
from tests.scenes import CONSERVATIVE, make_scene

BEAD_MASS = 28.2e-3  # kg: the paper's bead (9.525 mm 440C), and its lightest striker
V = 0.443  # m/s: CONSERVATIVE's impact speed


def _free(count: int, level: str = "chain1d", **extra) -> object:
    return make_scene({**CONSERVATIVE, "far_end": "free", "beads.count": count,
                       "solver.model": level, **extra}, mass=BEAD_MASS)


def _chain1d_momenta(scene, chunks: int = 50, steps: int = 50):
    """(striker and beads' total momentum after each chunk of steps, final velocities) from
    the chain1d kernel run chunk by chunk on one state."""
    chain = chain1d_model.build_chain(scene)
    state = chain1d_model.initial_state(scene, chain)
    dt = registry.LEVELS["chain1d"].plan(scene).dt
    run = Chain1dFixedSteps(dt=dt, n_steps=steps, sample_every=steps, energy_scale=1.0,
                            energy_tolerance=0.05)
    samples = chain1d_samples(2, scene.beads.count + 1)
    momenta = [float(chain.mass @ state.velocity)]
    for _ in range(chunks):
        integrate_chain1d(chain, state, run, samples, None, None)
        momenta.append(float(chain.mass @ state.velocity))
    return np.array(momenta), state.velocity.copy()


def _dem2d_momenta(scene, chunks: int = 50, steps: int = 50):
    """The same on dem2d (rigid guides, straight chain): the momentum along the chain."""
    s = dem.setup(scene, "dem2d")
    dt = dem.run_plan(scene, s).dt
    x = dem.initial_state(s)
    dem.at_impact(scene, s, x)
    m_s, m = s.model.bodies.striker_mass, assemble(scene).mass[1:]
    run = Dem2dVerletRun(dt=dt, n_steps=steps, fast_every=steps, slow_every=steps,
                         energy_scale=1.0, energy_tolerance=0.05)

    def momentum() -> float:
        return float(m_s * x.striker[1] + m @ x.vel[:, 1])

    momenta = [momentum()]
    for _ in range(chunks):
        integrate_dem2d(s.model, x, run, dem2d_histories(2, 2, s.monitor), None, None, None,
                        mechanisms_of(s.model))
        momenta.append(momentum())
    return np.array(momenta), np.array([x.striker[1], *x.vel[:, 1]])


@pytest.mark.parametrize("level", ["chain1d", "dem2d"])
def test_a_free_end_conserves_momentum_and_a_cradle_exchanges_velocities(level):
    """issue 24 item 5: with g = 0 and damping off a free far end takes no force, so the
    striker's and the beads' total momentum stays m_s v through the run (to 1e-12 of it);
    a striker of the bead's mass on one bead stops and the bead leaves at v (the elastic
    two-body collision, 2 m_s / (m_s + m) v), to 1e-6 of v: the Hertz contact is closed."""
    scene = _free(1, level, **({"guides.rigid": True} if level == "dem2d" else {}))
    momenta, velocity = (_chain1d_momenta if level == "chain1d" else _dem2d_momenta)(scene)
    p0 = -BEAD_MASS * V
    assert np.abs(momenta - p0).max() < 1e-12 * abs(p0)
    x = assemble(scene)  # the contact is over before the 2500 steps end
    t_c = hertz_contact_time(x.m_eff[0], x.r_eff[0], x.e_eff[0], V)
    assert 50 * 50 * registry.LEVELS["chain1d"].plan(scene).dt > 2 * t_c
    assert velocity[0] == pytest.approx(0.0, abs=1e-6 * V)
    assert velocity[1] == pytest.approx(-V, rel=1e-6)


def test_a_two_bead_cradle_keeps_momentum_and_energy_but_does_not_exchange_exactly():
    """issue 24 item 5: striker and two beads of equal mass, Hertz contacts, a free end: the
    momentum and the kinetic energy after the collisions are the striker's (1e-12, 1e-6),
    and the last bead leaves slower than v (a Hertz chain disperses: Newton's cradle's exact
    exchange needs hard spheres): the model gives 0.9976 v, bead 1 following at 0.050 v and
    the striker rebounding at 0.048 v."""
    momenta, v = _chain1d_momenta(_free(2), chunks=100)
    p0 = -BEAD_MASS * V
    assert np.abs(momenta - p0).max() < 1e-12 * abs(p0)
    assert float(v @ v) == pytest.approx(V * V, rel=1e-6)
    assert v / V == pytest.approx([0.0479, -0.0503, -0.9976], abs=2e-4)


@pytest.mark.parametrize(("level", "integrator", "extra"), [
    ("chain1d", "dopri5", {}),
    ("dem2d", "dopri5", {"guides.rigid": True}),
    ("dem-fe", "verlet", {"guides.rigid": False, "guides.elements": 8}),
])
def test_a_free_end_on_every_level_takes_no_force_and_keeps_the_energy(level, integrator,
                                                                        extra):
    """issue 24 item 5: chain1d and dem2d on DOPRI5, dem-fe on Verlet: a straight two-bead
    chain with a free end, g = 0, no damping: no sensor force at any sample, and after the
    collisions the impact energy is all kinetic again (1e-5: nothing stores it, nothing
    below takes it)."""
    scene = _free(2, level, **{"solver.integrator": integrator, "solver.t_end": "0.3 ms",
                               **extra})
    h = base.simulate(scene).histories
    assert not h["sensor_force"].any()
    e_in = 0.5 * BEAD_MASS * V * V
    assert h["energy_kinetic"][-1] == pytest.approx(e_in, rel=1e-5)


def test_a_free_end_records_no_sensor_force_and_refuses_the_wall_values():
    """issue 24 item 5: no sensor face, so sensor_force is zero throughout and every value
    read from it (F_peak, arrival, impulse, Ψ̄, F(0), the peak time) is NaN."""
    scene = _free(2, **{"solver.t_end": "0.1 ms"})
    result = base.simulate(scene)
    assert not result.histories["sensor_force"].any()
    s = RunSignals(result.histories, AnalysisInputs.of_scene(scene))
    assert all(math.isnan(v) for v in (s.peak, s.arrival, s.preload, s.peak_time, *s.window))


def test_far_end_wall_is_the_default_and_out_of_the_run_id():
    """issue 24 item 5: far_end: wall and striker.shape: flat given share the default's id."""
    ids = {make_scene(o, mass=BEAD_MASS).run_id
           for o in ({}, {"far_end": "wall"}, {"striker.shape": "flat"})}
    assert len(ids) == 1


def _refusal(overrides: dict) -> str:
    raw: dict = {"name": "t", "offsets": [0.0]}
    for key, value in overrides.items():
        node = raw
        *parts, last = key.split(".")
        for part in parts:
            node = node.setdefault(part, {})
        node[last] = value
    with pytest.raises(ConfigError) as err:
        build_config(raw)
    return str(err.value)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"far_end": "free"},
     "far_end: expected wall while solver.settle is on under gravity (a free end holds "
     "nothing up: the chain has no static state; set gravity: 0 or solver.settle: false), "
     "got 'free'"),
    ({"far_end": "free", "gravity": 0, "striker.impact_velocity": V,
      "striker.precompression": "5 N"},
     "far_end: expected wall while solver.settle is on with striker.precompression (a free "
     "end holds nothing against the held force: the chain has no static state; set "
     "solver.settle: false for a step load), got 'free'"),
    ({"far_end": "free", "gravity": 0, "striker.impact_velocity": V,
      "sensor.stiffness": "10 kN/um",
      "sensor.cap_mass": "50 g"},
     "sensor.stiffness: expected null with far_end: free (a free end has no sensor face to "
     "carry a cap), got '10 kN/um'"),
    ({"striker.shape": "sphere"},
     "striker.radius: expected a length for striker.shape: sphere (the ball's radius), "
     "got null"),
    ({"striker.radius": "9.5 mm"},
     "striker.radius: expected null for striker.shape: flat (a flat face has no radius; set "
     "striker.shape: sphere for a ball), got '9.5 mm'"),
])
def test_the_refusals_in_one_line(overrides, message):
    """issue 24 item 5: each refusal names the key, what was expected and what was given."""
    text = _refusal(overrides)
    assert "\n" not in text
    assert text.endswith(message)


def test_a_free_end_runs_with_settle_off_under_gravity():
    """issue 24 item 5: settle off, the chain is placed touching at rest (preload zero)."""
    scene = make_scene({"far_end": "free", "solver.settle": False, "beads.count": 2},
                       mass=BEAD_MASS)
    assert scene.free_end and scene.gravity > 0


def test_an_implausible_sphere_density_warns():
    """issue 24 item 5: 28.2 g as a 2 mm ball is 841 500 kg/m^3: a warning naming it; the
    same mass as a 9.4 mm ball (8130 kg/m^3, steel) none."""
    dense = make_scene({"striker.shape": "sphere", "striker.radius": "2 mm"}, mass=BEAD_MASS)
    assert any(w == "striker.masses = 28.2 g on a sphere of striker.radius = 2 mm is a "
               "density of 8.415e+05 kg/m^3, outside the 1000-20000 kg/m^3 of solid balls "
               "(polymers to tungsten)"
               for w in dense.warnings)
    steel = make_scene({"striker.shape": "sphere", "striker.radius": "9.4 mm"}, mass=BEAD_MASS)
    assert not any("density" in w for w in steel.warnings)


def _sphere_on_one_bead(radius: str | None):
    """A striker on one bead with a free end: a two-body impact, as the closed form's."""
    extra = {"striker.shape": "sphere", "striker.radius": radius} if radius else {}
    return _free(1, **{"solver.t_end": "0.25 ms", **extra})


def test_a_sphere_striker_is_a_two_sphere_hertz_contact():
    """issue 24 item 5: the striker row's R* is R_s R_1 / (R_s + R_1); a 9.4 mm ball on one
    free bead (a two-body impact): the striker force's peak is the two-sphere Hertz impact's
    A (5 m* v^2 / 4 A)^(3/5) within 1e-3 (the samples' 1 us near the top) and its duration
    the closed form's 2.87 (m*^2 / (R* E*^2 v))^(1/5) within the 1 us sample that brackets it
    (1.5 %)."""
    scene = _sphere_on_one_bead("9.4 mm")
    x = assemble(scene)
    r1 = x.radius[1]
    assert x.r_eff[0] == pytest.approx(effective_radius(9.4e-3, r1), rel=1e-15)
    a, m = float(x.params[0, LAW_HERTZ_A]), float(x.m_eff[0])
    f_hertz = a * (1.25 * m * V * V / a) ** 0.6
    t_c = hertz_contact_time(m, float(x.r_eff[0]), float(x.e_eff[0]), V)
    result = base.simulate(scene)
    t, f = result.histories["t"], result.histories["striker_force"]
    last = int(np.flatnonzero(f > 0)[-1])  # the contact opens after t = 0 (touching)
    assert f.max() == pytest.approx(f_hertz, rel=1e-3)
    # 69.0 us: between the samples at 68 and 69 us (2.87 rounds the exact 2.868 up by 7e-4)
    assert t[last] < t_c < t[last + 1] * (1 + 1e-3)


def test_a_huge_sphere_tends_to_the_flat_striker():
    """issue 24 item 5: R_s = 1000 R_1: R* within 1e-3 of the flat face's R_1, and the peak
    striker force within 1e-3 of the flat striker's."""
    flat, huge = _sphere_on_one_bead(None), _sphere_on_one_bead("9.525 m")
    assert assemble(huge).r_eff[0] == pytest.approx(assemble(flat).r_eff[0], rel=1.1e-3)
    peaks = [base.simulate(s).histories["striker_force"].max() for s in (flat, huge)]
    assert peaks[1] == pytest.approx(peaks[0], rel=1e-3)
    assert peaks[1] < peaks[0]


def test_a_free_end_takes_a_t_end_shorter_than_the_analysis_window():
    """issue 24 item 5: a free end has no sensor force to analyse, so an explicit t_end
    before the window's end (0.1 ms here) is accepted; with the wall it is refused."""
    raw = {"name": "t", "offsets": [0.0], "gravity": 0, "beads": {"count": 2},
           "striker": {"masses": [BEAD_MASS], "impact_velocity": V},
           "solver": {"t_end": "0.1 ms", "model": "chain1d"}}
    check_runs(build_config({**raw, "far_end": "free"}))
    with pytest.raises(ConfigError, match="solver.t_end: expected at least"):
        check_runs(build_config(raw))


def test_a_free_ends_energy_ratio_is_nan_without_the_missing_run_warning():
    """issue 24 item 5: the straight twin is there (its Ψ̄ NaN): the ratio is NaN and no
    "no straight run" warning is raised; a truly missing twin still warns."""
    rows = pd.DataFrame({"status": ["ok", "ok"], "offset_m": [0.0, 0.01],
                         "energy_J": [math.nan, math.nan], "match_key": ["a", "a"]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ratio = analysis.energy_ratios(rows, ["match_key"])
    assert np.isnan(ratio).all()
    with pytest.warns(UserWarning, match="no straight run"):
        analysis.energy_ratios(rows.iloc[1:], ["match_key"])


def test_the_ball_is_the_same_contact_on_chain1d_and_dem2d():
    """issue 24 item 5: a 9.4 mm ball on two beads of a straight chain with a free end: the
    dem2d run (rigid guides, the ball guided along the axis) gives chain1d's striker force
    history within 1e-4 of its peak (the same assembly row; measured 1.6e-5, the levels'
    own Verlet steps)."""
    runs = [base.simulate(_free(2, level, **{"striker.shape": "sphere",
                                             "striker.radius": "9.4 mm",
                                             "solver.t_end": "0.2 ms", **extra}))
            for level, extra in (("chain1d", {}), ("dem2d", {"guides.rigid": True}))]
    f1, f2 = (r.histories["striker_force"] for r in runs)
    assert f1.shape == f2.shape
    assert np.abs(f1 - f2).max() < 1e-4 * f1.max()
