"""The slow phase's longer step (solver.slow_dt_factor, models.dem_plan.slow_multiple): after
the force record, Verlet on the dem levels steps m x dt, m the largest divisor of the slow
stride inside the contacts' and the guides' limits.

What it must keep: the force window bit for bit (its steps do not change), every slow sample
on its time, Verlet's second order in the energy balance over the longer steps, and the
limits at their extremes (a coarse dt, a fine mesh, DOPRI5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.models import dem, dem_plan
from granchain.models.base import auto_dt
from granchain.scene import level_for
from granchain.sweep import execute
from tests.scenes import CONSERVATIVE, make_scene, reduced_scene

# the reduced scenes with a short force record and a slow phase after it
SLOW_PHASE = {"solver__t_end": "3 ms", "analysis__window": "0.2 ms",
              "analysis__arrival_at": "0.05 ms"}


def _slow_scene(level: str = "dem-fe", factor: int = 1, **overrides):
    return reduced_scene(level, **{**SLOW_PHASE, "solver__slow_dt_factor": factor,
                                   **overrides})


def _plan(scene):
    return level_for(scene).plan(scene)


@pytest.mark.parametrize("factor, safety, expected", [
    (10, 1.0, 5),    # the paper's guides: 2 us held by their explicit bound to 1 us
    (4, 1.0, 2),     # the largest divisor of the 250-step stride up to 4
    (1, 1.0, 1),     # off: one step throughout
    (10, 4.0, 2),    # dt = 1/50 of the period: 1/20 allows 2.5 x
])
def test_slow_multiple_is_the_largest_divisor_of_the_stride_inside_both_limits(
        factor, safety, expected):
    scene = make_scene({"solver.slow_dt_factor": factor, "solver.dt_safety": safety},
                       mass=14.1e-3, offset=40.5e-3)
    built = dem.setup(scene, "dem-fe")  # the run's plan: the built frame's highest frequency
    p = dem.run_plan(scene, built)
    assert p.slow_multiple == expected
    slow = p.strides["t_guide"]
    assert slow % p.slow_multiple == 0
    coarse = p.slow_multiple * p.dt
    assert coarse <= auto_dt(scene, dem_plan.SLOW_PERIOD_FRACTION) * (1 + 1e-12)
    assert coarse <= dem_plan.BEAM_DT_FRACTION * 2 / built.max_frequency
    # the config's estimate (no frame built) never counts more steps than the run takes
    assert _plan(scene).steps <= p.steps
    if expected > 1:
        # the switch: the first slow sample past the last fast one, and the run still ends
        # at t_end, within one of its longer steps
        assert p.switch_step % slow == 0
        assert p.switch_step > (p.samples["t"] - 1) * p.strides["t"]
        assert p.t_end <= p.time_at(p.steps) < p.t_end + coarse
        # every slow sample on the 50 us grid: the samples fill t_end as one stride did
        assert p.samples["t_guide"] == math.floor(p.time_at(p.steps) / (p.dt * slow) + 1e-9) + 1


def test_no_slow_phase_off_verlet_or_inside_the_force_record():
    curved = {"solver.slow_dt_factor": 10}
    dopri5 = make_scene({**curved, "solver.integrator": "dopri5"}, mass=14.1e-3,
                        offset=40.5e-3)
    assert _plan(dopri5).slow_multiple == 1  # the adaptive scheme picks its own steps
    rigid = make_scene({**curved, "guides.rigid": True}, mass=14.1e-3, offset=40.5e-3)
    assert _plan(rigid).slow_multiple == 1  # t_end: auto ends with the force record
    fine_mesh = make_scene({**curved, "guides.elements": 240}, mass=14.1e-3, offset=40.5e-3)
    assert _plan(fine_mesh).slow_multiple == 1  # dt already at the guides' bound


@pytest.mark.parametrize("level", ["dem-fe", "dem2d"])
def test_longer_slow_steps_keep_the_force_window_bit_for_bit(level):
    one, ten = execute(_slow_scene(level, 1)), execute(_slow_scene(level, 10))
    assert one.status == ten.status == "ok"
    for name in ("sensor_force", "striker_force", "contact_forces"):
        np.testing.assert_array_equal(one.histories[name], ten.histories[name])
    assert one.derived["peak_force_N"] == ten.derived["peak_force_N"]
    p = _plan(_slow_scene(level, 10))
    assert ten.n_steps == p.steps < one.n_steps
    # the slow samples on the same times, identical up to the switch
    t_one, t_ten = one.histories["t_guide"], ten.histories["t_guide"]
    np.testing.assert_array_equal(t_one, t_ten)
    before = p.switch_step // p.strides["t_guide"] + 1
    for name in ("energy_kinetic", "energy_error"):
        np.testing.assert_array_equal(one.histories[name][:before],
                                      ten.histories[name][:before])
    assert ten.meta["slow_dt_s"] == pytest.approx(10 * one.dt)


def test_the_slow_phase_energy_balance_stays_second_order_in_its_step():
    # damping, friction and gravity off: the balance error is the integrator's alone
    errors = []
    for safety in (1.0, 0.5):
        scene = _slow_scene("dem-fe", 10, solver__dt_safety=safety,
                            contact__friction={"steel_steel": 0.0, "steel_guide": 0.0},
                            **{k.replace(".", "__"): v for k, v in CONSERVATIVE.items()})
        p = _plan(scene)
        assert p.slow_multiple == 10
        res = execute(scene)
        assert res.status == "ok"
        after = p.switch_step // p.strides["t_guide"]
        errors.append(np.abs(res.histories["energy_error"][after:]).max())
    assert 3.0 < errors[0] / errors[1] < 5.5  # halving the step quarters it


def test_a_hard_impact_stays_stable_at_the_longest_slow_step():
    # ten times the paper's drop speed: dt: auto follows the peak force, and so does the
    # slow step, which stays inside Verlet's limit; the guard sees no growth
    scene = _slow_scene("dem-fe", 10, striker__impact_velocity=4.43)
    p = _plan(scene)
    assert p.slow_multiple == 10
    res = execute(scene)
    assert res.status == "ok", res.error
    assert np.abs(res.histories["energy_error"]).max() < 1e-3


def test_stiffness_proportional_damping_shrinks_the_guides_explicit_bound():
    # beta = 1e-4 s damps the guides' highest mode (omega ~ 5e5 rad/s) at xi ~ 26: the
    # explicit bound falls 50-fold, below the contacts' dt; the undamped bound's 0.2 us
    # step runs away, the damped bound's holds
    damped = {"guides.rayleigh_beta": 1e-4, "solver.t_end": "1 ms"}
    scene = make_scene(damped, mass=113e-3, offset=40.5e-3)
    built = dem.setup(scene, "dem-fe")
    p = dem.run_plan(scene, built)
    w = built.max_frequency
    xi = 0.5 * 1e-4 * w
    assert xi > 20
    assert p.dt_rule == "guides.elements"
    assert p.dt <= dem_plan.BEAM_DT_FRACTION * 2 / w * (math.sqrt(1 + xi * xi) - xi)
    assert execute(scene).status == "ok"
    undamped_step = make_scene({**damped, "solver.dt": "0.2 us"}, mass=113e-3, offset=40.5e-3)
    run = execute(undamped_step)
    assert run.status == "failed" and run.error.startswith("unstable run: ")


def test_a_run_damped_past_the_undamped_bound_says_so_not_that_its_dt_was_too_long():
    """contact.alpha_n 100 (a warning at load: past 1) makes dem-fe's Verlet step unstable
    inside the undamped contacts' bound that dt: auto keeps: the failure says the damping,
    and what to change, instead of a bound its dt already met; the default's is as before."""
    from granchain.core.status import STATUS_ENERGY_GROWTH

    hard = make_scene({"contact.alpha_n": 100.0}, mass=678e-3, offset=40.5e-3)
    run = execute(hard)
    assert run.status == "failed", run.status
    assert "inside the undamped contacts' stable step" in run.error
    assert "contact.alpha_n 100 damps them" in run.error
    assert "try solver.dt_safety below 1" in run.error and "\n" not in run.error
    plain = dem.failure_message(STATUS_ENERGY_GROWTH, 1e-3, 2e-7, 2.16e-7,
                                make_scene({}, mass=113e-3, offset=40.5e-3))
    assert plain.endswith("a stable dt for this scene is at most 2.16e-07 s (dt: auto)")


def test_a_failure_in_the_slow_phase_names_its_step_and_the_key_that_sets_it():
    from granchain.core.status import STATUS_ENERGY_GROWTH

    scene = make_scene({}, mass=113e-3, offset=40.5e-3)
    message = dem.failure_message(STATUS_ENERGY_GROWTH, 30e-3, 2e-7, 2.16e-7, scene,
                                   slow=1e-6)
    assert message.startswith("unstable run: ")
    assert "at t = 30 ms with the slow phase's step 1e-06 s (solver.slow_dt_factor 5)" in message
    assert "try solver.slow_dt_factor: 1" in message and "\n" not in message
    # inside the force window the step that failed is dt, as before
    assert "with dt = 2e-07 s" in dem.failure_message(STATUS_ENERGY_GROWTH, 1e-3, 2e-7,
                                                       2.16e-7, scene)
