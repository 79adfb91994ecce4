"""Extrema over every step, not only at the samples (issue 13 items 1 and 3, kernel half).

The histories step_peak_force, step_peak_time (every level), step_max_deflection (dem-fe)
and max_overlap (by contact type, in the order of assembly.CONTACT_TYPES) come from the
kernels' state at every step (Takahashi-Imada: the processed state; DOPRI5: every accepted
step and sample, the peak refined on the continuous extension).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.assembly import bead_striker_hertz, reduced_mass
from granchain.core.chain1d import (
    integrate_chain1d,
    integrate_chain1d_dopri5,
    integrate_chain1d_ti,
)
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.dem2d_dopri5 import integrate_dem2d_dopri5
from granchain.core.structs import (
    OVERLAP_BEAD_GUIDE,
    OVERLAP_STRIKER_BEAD,
    Chain1dAdaptiveSteps,
    Chain1dFixedSteps,
    Dem2dDopri5Run,
    Dem2dVerletRun,
    chain1d_samples,
    dem2d_histories,
)
from granchain.models import chain1d as chain1d_level
from granchain.models import chain1d_plan, dem
from granchain.models.base import simulate
from granchain.models.registry import level_integrator_pairs
from tests.scenes import CONSERVATIVE, make_scene, reduced_scene, with_solver

PAPER_LIGHT = 14.1e-3  # kg: the paper's lightest striker


def run(scene):
    return simulate(scene)


def one(result, name: str) -> float:
    value = result.histories[name]
    assert value.shape == (1,), name
    return float(value[0])


# --- the peak does not depend on the output rate ------------------------------------------


@pytest.fixture(scope="module")
def straight_light():
    """The paper's 14.1 g striker on the straight chain (chain1d, Verlet, dt: auto) at the
    paper's 1 MHz and at 20 kHz and 1 kHz."""
    scene = make_scene(mass=PAPER_LIGHT)
    return {rate: run(with_solver(scene, sample_rate=rate)) for rate in (1e6, 20e3, 1e3)}


def test_step_peak_is_the_same_at_every_output_rate(straight_light):
    """issue 13 item 1: at 20 kHz the samples peak at 231 N and at 1 kHz at the preload
    (5.9 N, arrival 0); the step peak is the 1 MHz run's, about 304 N, at every rate.

    dt: auto divides each sample interval, so the three runs step by dt within 4 % of
    each other: Verlet's peak then moves by O(dt^2), ~1e-7 here (tolerance 1e-6), and its
    time by less than a step (tolerance: one step)."""
    fine = straight_light[1e6]
    peak, when = one(fine, "step_peak_force"), one(fine, "step_peak_time")
    assert peak == pytest.approx(303.72, abs=0.01)
    assert when == pytest.approx(0.7805e-3, abs=1e-7)
    for rate in (20e3, 1e3):
        coarse = straight_light[rate]
        assert coarse.histories["sensor_force"].max() < 0.8 * peak  # the samples miss it
        assert one(coarse, "step_peak_force") == pytest.approx(peak, rel=1e-6)
        assert abs(one(coarse, "step_peak_time") - when) < max(fine.dt, coarse.dt)


def test_step_peak_bounds_and_matches_the_finest_samples(straight_light):
    """issue 13 item 1: the step peak is at least every sampled force, and at 1 MHz the
    sampled peak is below it by at most F'' (0.5 us)^2 / 2: 1.7e-4 of it here, a peak of
    curvature F / F'' ~ (27 us)^2 (tolerance 5e-4)."""
    for result in straight_light.values():
        assert one(result, "step_peak_force") >= result.histories["sensor_force"].max()
    fine = straight_light[1e6]
    assert fine.histories["sensor_force"].max() == pytest.approx(
        one(fine, "step_peak_force"), rel=5e-4)


EVERY_STEP_DT = 5e-8  # s: below every reduced scene's dt: auto (chain1d 5.3e-8 s)


@pytest.mark.parametrize(("level", "integrator"), level_integrator_pairs(),
                         ids=[f"{lv}-{it}" for lv, it in level_integrator_pairs()])
def test_step_extrema_of_every_integrator_path(level, integrator):
    """issue 13 item 1: on every (level, integrator), at 20 kHz, the step extrema bound the
    sampled ones and equal the largest of a run sampled at every step of dt = 50 ns.

    Fixed-step integrators at a given dt take the same steps at every output rate: the step
    peak and its time equal the every-step run's exactly, and are the vertex of the parabola
    through its three largest samples (core.extrema), above the largest sample by less than
    F'' dt^2 / 8. DOPRI5 (adaptive) takes other steps at another output rate; its peak,
    refined on the continuous extension, agrees with the every-50-ns samples to 1e-6: they
    miss the peak by F'' (25 ns)^2 / 2 ~ 1e-7 of it, and the two runs' solutions differ by
    their tolerances (rtol 1e-8)."""
    base = reduced_scene(level, integrator)
    coarse = run(with_solver(base, dt=EVERY_STEP_DT, sample_rate=20e3, slow_sample_rate=20e3))
    fine = run(with_solver(base, dt=EVERY_STEP_DT, sample_rate=1 / EVERY_STEP_DT,
                           slow_sample_rate=1 / EVERY_STEP_DT))
    assert coarse.histories["sensor_force"].size < 20
    for result in (coarse, fine):
        h = result.histories
        assert one(result, "step_peak_force") >= h["sensor_force"].max()
        if "step_max_deflection" in h:
            assert one(result, "step_max_deflection") >= np.abs(h["guide_deflection"]).max()
    h = fine.histories
    f, t = h["sensor_force"], h["t"]
    k = int(np.argmax(f))
    peak, peak_time = one(coarse, "step_peak_force"), one(coarse, "step_peak_time")
    if integrator == "dopri5":
        assert peak == pytest.approx(f[k], rel=1e-6)
        assert peak_time == pytest.approx(t[k], abs=EVERY_STEP_DT)
    else:
        assert (peak, peak_time) == (one(fine, "step_peak_force"), one(fine, "step_peak_time"))
        before, after = f[k - 1], f[k + 1]
        shift = 0.5 * (before - after) / (before - 2 * f[k] + after)
        assert peak == pytest.approx(f[k] - 0.25 * (before - after) * shift, rel=1e-14)
        assert peak_time == pytest.approx(t[k] + shift * EVERY_STEP_DT, rel=1e-12)
        assert 0 <= peak - f[k] < 1e-5 * f[k] and abs(shift) <= 0.5
    adaptive = integrator == "dopri5"
    bends = level in ("dem-fe", "dem3d-fe")  # the levels whose guides are FE beams here
    assert ("step_max_deflection" in h) == bends
    if bends:
        fine_max = np.abs(h["guide_deflection"]).max()
        assert one(coarse, "step_max_deflection") == pytest.approx(fine_max,
                                                                   rel=1e-6 if adaptive else 0)


def test_step_max_deflection_does_not_depend_on_the_slow_rate():
    """issue 13 item 1: the dem-fe guide deflection, sampled at solver.slow_sample_rate
    only, has its largest |value| over every step: the same at a slow rate of 1 kHz as at
    the fast rate (Verlet takes the same steps: equal exactly), and above the 1 kHz
    samples' on a curved chain."""
    base = reduced_scene("dem-fe")
    slow = run(with_solver(base, slow_sample_rate=1e3))
    fast = run(with_solver(base, slow_sample_rate=base.solver.sample_rate))
    assert one(slow, "step_max_deflection") == one(fast, "step_max_deflection")
    assert one(fast, "step_max_deflection") == np.abs(fast.histories["guide_deflection"]).max()
    assert one(slow, "step_max_deflection") > 1.01 * np.abs(
        slow.histories["guide_deflection"]).max()


# --- max_overlap: a lone Hertz impact ------------------------------------------------------

IMPACT_SPEED = 0.443  # m/s
LIFT = 1e-3  # m: the struck bead's gap to the rest of the chain; it crosses it in > 2 ms
IMPACT_T_END = 0.4e-3  # s: the contact lasts ~0.1 ms
DENSE_SAMPLES = 4000  # DOPRI5's samples over IMPACT_T_END: 0.1 us apart


def lone_impact_scene():
    """Two beads and a bead-mass striker, no damping, no gravity (CONSERVATIVE)."""
    return make_scene({**CONSERVATIVE, "beads.count": 2, "solver.settle": False,
                       "guides.rigid": True}, mass=28.2e-3)


def analytic_overlap(scene) -> float:
    """(5 m* v^2 / (4 A))^(2/5): the impact energy all in the Hertz spring."""
    m_eff = reduced_mass(scene.striker.mass, scene.beads.mass)
    return (5 * m_eff * IMPACT_SPEED**2 / (4 * bead_striker_hertz(scene))) ** 0.4


@pytest.mark.parametrize("kernel", [integrate_chain1d, integrate_chain1d_ti,
                                    integrate_chain1d_dopri5],
                         ids=["verlet", "takahashi_imada", "dopri5"])
def test_lone_hertz_impact_overlap_chain1d(kernel):
    """issue 13 item 3: a striker hitting a free bead (the bead lifted LIFT off the chain)
    reaches the analytic overlap: Verlet at dt = 1/4000 of the contact period (dt_safety
    0.25) to O(dt^2) ~ 1e-6, the others closer. DOPRI5 takes its overlaps at accepted
    steps and samples (~1 us apart at rtol 1e-10, 3e-5 low): sampled every 0.1 us, they
    miss the peak by (pi 0.05 us / 100 us)^2 / 2 ~ 1e-6. The types the contact does not
    reach stay at their preload (none: 0) and chain1d has no bead_guide (NaN)."""
    scene = with_solver(lone_impact_scene(), dt_safety=0.25)
    chain = chain1d_level.build_chain(scene)
    state = chain1d_level.initial_state(scene, chain)
    state.height[:2] += LIFT
    state.velocity[0] = -IMPACT_SPEED
    dt = chain1d_plan.dt_max(scene)
    n_steps = int(IMPACT_T_END / dt)
    samples = chain1d_samples(2, 3)
    if kernel is integrate_chain1d_dopri5:
        samples = chain1d_samples(DENSE_SAMPLES + 1, 3)
        steps = Chain1dAdaptiveSteps(sample_interval=IMPACT_T_END / DENSE_SAMPLES,
                                     n_samples=DENSE_SAMPLES + 1, rtol=1e-10, atol=1e-14,
                                     first_step=dt, energy_scale=1.0, energy_tolerance=1e300)
    else:
        steps = Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=n_steps,
                                  energy_scale=1.0, energy_tolerance=1e300)
    status, *_ = kernel(chain, state, steps, samples)
    assert status == 0
    overlap = samples.max_overlap
    assert overlap[OVERLAP_STRIKER_BEAD] == pytest.approx(analytic_overlap(scene), rel=3e-6)
    assert overlap[1] == 0.0 and overlap[2] == 0.0  # bead_bead, bead_sensor: never closed
    assert math.isnan(overlap[OVERLAP_BEAD_GUIDE])


@pytest.mark.parametrize("dopri5", [False, True], ids=["verlet", "dopri5"])
def test_lone_hertz_impact_overlap_dem2d(dopri5):
    """issue 13 item 3: the same lone impact in dem2d's rigid straight guides (the bead
    moves straight down and never presses a guide); Verlet at dt = 1/800 of the contact
    period (dt_safety 0.25) to O(dt^2) ~ 2e-5, DOPRI5 sampled every 0.1 us (as chain1d)."""
    scene = with_solver(lone_impact_scene(), dt_safety=0.25)
    s = dem.setup(scene, "dem2d")
    x = dem.initial_state(s)
    x.pos[0, 1] += LIFT
    x.striker[:] = (x.pos[0, 1] + scene.beads.radius, -IMPACT_SPEED)
    dt = dem.stable_dt(scene, s)
    n_steps = int(IMPACT_T_END / dt)
    out = dem2d_histories(2, 2, s.monitor)
    if dopri5:
        out = dem2d_histories(DENSE_SAMPLES + 1, 2, s.monitor)
        steps = Dem2dDopri5Run(sample_interval=IMPACT_T_END / DENSE_SAMPLES,
                               slow_ratio=DENSE_SAMPLES, rtol=1e-10,
                               atol=1e-14, first_step=dt, energy_scale=1.0,
                               energy_tolerance=1e300)
        status, *_ = integrate_dem2d_dopri5(s.model, x, steps, out, None, None, None,
                                            mechanisms_of(s.model))
    else:
        steps = Dem2dVerletRun(dt=dt, n_steps=n_steps, fast_every=n_steps, slow_every=n_steps,
                               energy_scale=1.0, energy_tolerance=1e300)
        status, *_ = integrate_dem2d(s.model, x, steps, out, None, None, None,
                                     mechanisms_of(s.model))
    assert status == 0
    assert out.max_overlap[OVERLAP_STRIKER_BEAD] == pytest.approx(analytic_overlap(scene),
                                                                  rel=2e-5 if not dopri5
                                                                  else 3e-6)
    assert out.max_overlap[1] == 0.0 and out.max_overlap[2] == 0.0
    assert out.max_overlap[OVERLAP_BEAD_GUIDE] < 1e-3 * out.max_overlap[OVERLAP_STRIKER_BEAD]


def test_max_overlap_history_by_contact_type():
    """issue 13 item 3: every level stores max_overlap (m, shape (4,), in the order of
    assembly.CONTACT_TYPES), NaN for bead_guide on chain1d only, and each entry at
    least the overlap of the sampled sensor force (bead_sensor: F = A d^(3/2))."""
    from granchain import assembly
    from granchain.core import structs
    from granchain.models import base

    # the names once (assembly), the kernels' ints the same order
    assert assembly.CONTACT_TYPES == ("striker_bead", "bead_bead", "bead_sensor", "bead_guide")
    assert ((assembly.STRIKER_BEAD, assembly.BEAD_BEAD, assembly.BEAD_SENSOR,
             assembly.BEAD_GUIDE) == (structs.OVERLAP_STRIKER_BEAD,
                                      structs.OVERLAP_BEAD_BEAD,
                                      structs.OVERLAP_BEAD_SENSOR,
                                      structs.OVERLAP_BEAD_GUIDE) == (0, 1, 2, 3))
    for level in ("chain1d", "dem2d", "dem-fe"):
        result = run(reduced_scene(level))
        overlap = result.histories["max_overlap"]
        assert overlap.shape == (4,) and result.units["max_overlap"] == "m"
        assert math.isnan(overlap[OVERLAP_BEAD_GUIDE]) == (level == "chain1d")
        assert np.all(overlap[:3] > 0)
        sensor_hertz = base.normal_contacts(reduced_scene(level))[0][-1]
        sampled = (result.histories["sensor_force"].max() / sensor_hertz) ** (2 / 3)
        assert overlap[2] >= sampled * (1 - 1e-3)  # the sampled force has its damping part


def test_step_peak_force_spans_the_force_history_only():
    """issue 13 item 1: dem-fe runs on past the force window (guide periods) with no force
    samples there; the step peak is that of the span the force history covers, the same
    quantity, while the deflection and the overlaps are over the whole run."""
    base = reduced_scene("dem-fe", solver__t_end="3 ms")
    for integrator in ("verlet", "dopri5"):
        result = run(with_solver(base, integrator=integrator))
        h = result.histories
        assert h["t"][-1] < 0.5 * base.solver.t_end  # the force window closed early
        assert one(result, "step_peak_time") <= h["t"][-1]
        assert one(result, "step_peak_force") == pytest.approx(h["sensor_force"].max(),
                                                               rel=1e-3)
        assert one(result, "step_max_deflection") >= np.abs(h["guide_deflection"]).max()
