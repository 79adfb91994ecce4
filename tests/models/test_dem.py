"""dem2d and dem-fe levels (models/dem.py): the extremes of their inputs, their stable step,
and how long a run lasts (t_end from solver.guide_periods, the step budget).

At the extremes a run gives a sane result or a clean failure.

Sane: finite, no tension at the sensor, the energy balance closes, and the elastic energy
stored in contacts never exceeds what the impact and gravity brought in (so no bead can
pass through a neighbour, a guide or the sensor: that would need an unbounded overlap).
Runs are cut to a few milliseconds (the force window) to keep the suite fast; the
guide-period runs of the paper matrix are covered by `make demo` and docs/results.md.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from granchain.models import dem
from granchain.models.base import max_contact_frequency
from granchain.scene import force_window_end
from granchain.sweep import execute
from tests.scenes import make_scene, reduced_scene

SHORT = {"solver.t_end": "3 ms"}
CASES = {
    "offset 80 mm": ({**SHORT}, 80e-3, 28.2e-3),
    "guides 2x softer": ({**SHORT, "materials.ptfe.youngs_modulus": "230 MPa"}, 40.5e-3,
                         28.2e-3),
    "guides 100x stiffer": ({**SHORT, "materials.ptfe.youngs_modulus": "46 GPa"}, 40.5e-3,
                            28.2e-3),
    "friction 0": ({**SHORT, "contact.friction.steel_steel": 0.0,
                    "contact.friction.steel_guide": 0.0}, 40.5e-3, 678e-3),
    "friction 1": ({**SHORT, "contact.friction.steel_steel": 1.0,
                    "contact.friction.steel_guide": 1.0}, 40.5e-3, 678e-3),
    "striker 10 kg": ({**SHORT}, 40.5e-3, 10.0),
    "striker 0.1 g": ({**SHORT}, 40.5e-3, 1e-4),
    "drop 1 mm": ({**SHORT, "striker.drop_height": "1 mm"}, 40.5e-3, 28.2e-3),
    # past the default solver.max_overlap_ratio on the PTFE guides (next test): the limit
    # raised, to check the dynamics stay sane that far
    "drop 1 m": ({**SHORT, "striker.drop_height": "1 m", "solver.max_overlap_ratio": 0.2},
                 40.5e-3, 678e-3),
    "alpha_n 0": ({**SHORT, "contact.alpha_n": 0.0}, 40.5e-3, 113e-3),
    "alpha_n 0.5": ({**SHORT, "contact.alpha_n": 0.5}, 40.5e-3, 113e-3),
    "rigid guides, 80 mm": ({**SHORT, "guides.rigid": True}, 80e-3, 678e-3),
    "2 beads, straight FE guides": ({**SHORT, "beads.count": 2, "solver.model": "dem-fe"},
                                    0.0, 28.2e-3),
    # both beads wedged between a flat face and the tilted guides: the energy balance at the
    # default dt is 1.3e-3 of the impact energy, 7.6e-4 at half of it (first order), which
    # this case uses
    "2 beads, rigid curved guides": ({**SHORT, "beads.count": 2, "guides.rigid": True,
                                      "solver.dt_safety": 0.5}, 2e-3, 28.2e-3),
    "2 beads, curved FE guides": ({**SHORT, "beads.count": 2}, 1e-3, 28.2e-3),
    "3 beads, curved FE guides": ({**SHORT, "beads.count": 3}, 5e-3, 678e-3),
}


def test_guides_too_soft_to_hold_the_chain_fail_cleanly_at_settle():
    # 100x softer than PTFE, the guides cannot hold the curved chain's weight: it buckles
    # sideways (below about 148 MPa at 40.5 mm, docs/model.md), and the settle says so.
    scene = make_scene({**SHORT, "materials.ptfe.youngs_modulus": "4.6 MPa"}, mass=28.2e-3,
                       offset=40.5e-3)
    result = execute(scene)
    assert result.status == "failed"
    assert result.error.startswith("settle: no static equilibrium")
    assert "buckles sideways" in result.error and "\n" not in result.error


def test_a_1_m_drop_presses_the_beads_too_far_into_the_ptfe_guides():
    """issue 13 item 3: 678 g from 1 m at 40.5 mm sinks the beads 0.09 of the contact's
    effective radius into the PTFE, past solver.max_overlap_ratio = 0.05: failed, naming it."""
    scene = make_scene({**SHORT, "striker.drop_height": "1 m"}, mass=678e-3, offset=40.5e-3)
    result = execute(scene)
    assert result.status == "failed"
    assert result.error.startswith("bead_guide overlap"), result.error
    assert "solver.max_overlap_ratio = 0.05" in result.error


@pytest.mark.parametrize("name", list(CASES))
def test_dem_extremes_are_sane(name):
    overrides, offset, mass = CASES[name]
    _assert_sane(execute(make_scene(overrides, mass=mass, offset=offset)))


def test_2000_beads_in_rigid_curved_guides_settle_and_run():
    # 38 m of chain: the settle's Newton continuation at 2,000 beads, then 3 ms of the run
    scene = make_scene({**SHORT, "beads.count": 2000, "guides.rigid": True}, mass=28.2e-3,
                       offset=40.5e-3)
    result = execute(scene)
    _assert_sane(result)
    # frictionless settle, near-vertical guides: the sensor carries the chain's weight
    weight = scene.beads.count * scene.beads.mass * scene.gravity
    assert result.histories["sensor_force"][0] == pytest.approx(weight, rel=1e-4)


def _assert_sane(result) -> None:
    assert result.status == "ok", result.error
    h = result.histories
    assert all(np.all(np.isfinite(v)) for v in h.values())
    assert h["sensor_force"].min() >= 0.0
    e_in = result.meta["impact_energy_J"]
    assert result.derived["energy_error_rel"] < 1e-3
    gravity_work = max(0.0, -float(h["energy_gravity"].min()))
    headroom = h["energy_contact"][0] + h["energy_guide_strain"][0] + e_in + gravity_work
    assert (h["energy_contact"] + h["energy_guide_strain"]).max() <= headroom * (1 + 1e-3)


@pytest.mark.parametrize("factor", [1.5, 4.0])
def test_dem_fe_past_its_stable_step_fails_cleanly(factor):
    base = make_scene(SHORT, mass=678e-3, offset=40.5e-3)
    limit = 2.0 / max_contact_frequency(base)
    dt = factor * limit  # omega dt = 2 x factor: past Verlet's limit
    scene = make_scene({**SHORT, "solver.dt": dt, "solver.sample_rate": 1.0 / dt},
                       mass=678e-3, offset=40.5e-3)
    result = execute(scene)
    assert result.status == "failed" and result.error.startswith("unstable run: ")
    advice = f"with dt = {dt:.3g} s; a stable dt for this scene is at most "
    assert advice in result.error and result.error.endswith(" s (dt: auto)")
    advised = float(result.error.split(advice)[1].split()[0])
    assert advised == pytest.approx(dem.stable_dt(scene, dem.setup(scene, "dem-fe")), rel=5e-3)
    assert advised < limit


# --- how long a run lasts ----------------------------------------------------------------------


@pytest.mark.parametrize("periods", [0.0, 0.5, 1.0, 2.0])
def test_dem_fe_auto_t_end_covers_the_requested_guide_periods(periods):
    scene = make_scene({"solver.guide_periods": periods}, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, "dem-fe")
    period = dem.guide_bending_period(s)
    assert 0.05 < period < 0.1  # the PTFE guides' first bending mode: ~14 Hz
    expected = max(force_window_end(scene), periods * period)
    assert dem.run_end(scene, s) == pytest.approx(expected, rel=1e-12)


def test_rigid_guides_stop_at_the_force_window():
    scene = make_scene({"solver.guide_periods": 3.0}, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, "dem2d")
    assert dem.run_end(scene, s) == pytest.approx(force_window_end(scene), rel=1e-12)


def test_a_run_over_the_step_budget_fails_before_it_settles(monkeypatch):
    def settle(*args, **kwargs):
        raise AssertionError("settled a run the budget refuses")

    monkeypatch.setattr(dem, "settle", settle)
    scene = make_scene({"solver.max_steps": 100}, mass=28.2e-3, offset=40.5e-3)
    result = execute(scene)
    assert result.status == "failed" and result.n_steps == 0
    assert result.error.startswith("the run needs ")
    assert "more than solver.max_steps = 100;" in result.error
    assert "solver.guide_periods" in result.error
    assert "\n" not in result.error


def test_the_step_budget_does_not_change_run_ids():
    a = make_scene({}, mass=28.2e-3, offset=40.5e-3)
    assert make_scene({"solver.max_steps": 10}, mass=28.2e-3, offset=40.5e-3).run_id == a.run_id
    assert make_scene({"solver.guide_periods": 2}, mass=28.2e-3, offset=40.5e-3).run_id != a.run_id


@pytest.mark.parametrize("integrator", ["verlet", "dopri5"])
def test_dem_wall_time_leaves_the_kernel_load_out(integrator):
    """issue 13 item 11: the 2-D levels load their kernel for the call's argument types
    before the clock starts and store that load as meta kernel_load_time_s; wall_time is
    the kernel's run alone (with the settle and setup outside it too)."""
    scene = reduced_scene("dem2d", integrator)
    start = time.perf_counter()
    result = dem.simulate(scene, "dem2d")
    elapsed = time.perf_counter() - start
    load = result.meta["kernel_load_time_s"]
    assert load >= 0.0 and result.wall_time > 0.0
    assert result.wall_time + load <= elapsed
