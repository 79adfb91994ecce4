"""The top slider on dem3d-fe (guides.top_slide_force; docs/model.md sections 15.11 and 16.2;
issue 26 item 1): core.top_plate's stick spring in series with a Coulomb element at each
tube's top axial DOF, its slip a massless DOF after the tubes', on the reduced four-tube
scene (tests/scenes.py)."""

from __future__ import annotations

import functools

import numpy as np

from granchain.core.dem3d import integrate_dem3d
from granchain.core.status import STATUS_OK
from granchain.core.structs3d import (
    ENERGY3_DISSIPATED_TOP_SLIDER,
    ENERGY3_ERROR,
    ENERGY3_TUBE_STRAIN,
    Dem3dRun,
    dem3d_histories,
)
from granchain.core.top_plate import TS_COUNT, TS_FORCE, TS_SLIDER0
from granchain.histories import declared
from granchain.models import dem3d
from granchain.models.base import simulate
from granchain.models.dem3d_setup import holder_setup, placed_state
from granchain.scene import auto_slide_stiffness
from tests.models.test_dem3d import _in_plane_pair
from tests.scenes import CONSERVATIVE, FRICTIONLESS, reduced_scene

HEAVY = 0.2  # kg
STUCK = "1e4 N"  # far above any axial load of the reduced scene (its peak force ~1.2 kN)


def _stuck(factor: float):
    """The reduced scene's run with a slider that never slips, at ``factor`` x the auto
    stick stiffness."""
    keys = {"mass": HEAVY, "guides__top_slide_force": STUCK}
    stiffness = factor * auto_slide_stiffness(reduced_scene("dem3d-fe", **keys))
    return simulate(reduced_scene("dem3d-fe", **keys,
                                  guides__top_slide_stiffness=f"{stiffness} N/m"))


def test_a_stuck_slider_is_the_axially_fixed_top_end_to_its_springs_compliance():
    """issue 26 item 1: a slider whose threshold no load reaches is its stick spring alone,
    so the run tends to the axially fixed top end (top_fixed [lateral, axial]) as 1 / k_s:
    the curved chain in four free tubes, friction and damping on, settled. Its distance to
    the fixed end, over the fixed end's to the axially free one (no slider), is at the auto
    stiffness (100 x the tube's axial stiffness n E A / 2 R N) within 10 % for the in-plane
    deflection (measured 4.8 %) and 1 % for the sensor force (measured 0.62 %), and it falls
    with 10 x k_s by 10 (asserted 0.08-0.12; measured 0.104 and 0.100); nothing slips (loss
    exactly 0), and the stick spring costs no step (the same dt)."""
    fixed = simulate(reduced_scene("dem3d-fe", mass=HEAVY,
                                   guides__top_fixed=["lateral", "axial"]))
    free = simulate(reduced_scene("dem3d-fe", mass=HEAVY))
    auto, stiff = _stuck(1.0), _stuck(10.0)
    assert fixed.dt == free.dt == auto.dt == stiff.dt
    for run in (auto, stiff):
        assert run.histories["energy_dissipated_top_slider"].max() == 0.0
    for name, bound in (("guide_deflection", 0.1), ("sensor_force", 0.01)):
        a = fixed.histories[name]
        reach = np.abs(free.histories[name] - a).max()
        assert reach > 0.0
        ratio = [np.abs(r.histories[name] - a).max() / reach for r in (auto, stiff)]
        assert ratio[0] <= bound
        assert 0.08 <= ratio[1] / ratio[0] <= 0.12


@functools.cache
def _released(dt_fraction: float) -> tuple:
    """The reduced holder's four free tubes (no gravity, no damping, no friction, the beads
    clear of them and of the striker), each compressed along its arc by a uniform strain
    whose end force is 1.3 x its slider's threshold and released from rest, the stick
    springs unstretched: each top end slides while the rod pushes it past F_c. The kernel
    run of 2 ms at ``dt_fraction`` of the plan's dt: (histories, slip at the start, slip at
    the end, thresholds)."""
    cons = {k.replace(".", "__"): v for k, v in CONSERVATIVE.items()}
    scene = reduced_scene("dem3d-fe", guides__top_slide_force="1 N", **FRICTIONLESS, **cons)
    s = holder_setup(scene, clearance=1e-3)
    table = s.model.top_slider
    count = int(table[TS_COUNT])
    held = [int(table[TS_SLIDER0 + 2 * j]) for j in range(count)]
    slips = [int(table[TS_SLIDER0 + 2 * j + 1]) for j in range(count)]
    x = placed_state(scene, s)
    x.striker[:] = (x.pos[0, 1] + s.model.beads[0, 2] + 1e-3, 0.0)
    g = scene.guides
    axial = g.material.youngs_modulus * g.area
    for t, tube in enumerate(s.tubes):
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tube.nodes, axis=0),
                                                               axis=1))])
        delta = 1.3 * table[TS_FORCE] * arc[-1] / axial
        first = int(s.assembled.dof_start[t])
        x.tube_dof[first + 6 * np.arange(arc.size)] = -delta * arc / arc[-1]
        x.tube_dof[slips[t]] = x.tube_dof[held[t]]
    start = x.tube_dof[slips].copy()
    dt = dem3d.run_plan(scene, s).dt * dt_fraction
    n, every = int(round(2e-3 / dt)), 100
    out = dem3d_histories(n // every + 1, n // every + 1, scene.beads.count)
    status = integrate_dem3d(s.model, x, Dem3dRun(dt, n, every, every, 1.0, 1e9, 0, 1), out)
    assert status[0] == STATUS_OK
    return out, start, x.tube_dof[slips].copy(), table[TS_FORCE]


def test_the_energy_account_with_the_slider_closes_to_second_order():
    """issue 26 item 1: damping, friction and gravity off, the released tubes' energy
    (kinetic + strain with the stick springs' + the sliders' loss F_c sum |ds|) closes to
    Verlet's order: the error falls by 4 when dt halves (asserted 3.5-4.5; measured 4.03),
    below 2e-5 of the initial strain energy at the plan's dt (measured 1.3e-5), while the
    sliders dissipate a large part of it (asserted > 30 %; measured 44 %)."""
    (coarse, *_), (fine, *_) = _released(1.0), _released(0.5)
    e0 = coarse.energy[0, ENERGY3_TUBE_STRAIN]
    errors = [np.abs(o.energy[:, ENERGY3_ERROR]).max() / e0 for o in (coarse, fine)]
    assert errors[0] <= 2e-5
    assert 3.5 <= errors[0] / errors[1] <= 4.5
    assert coarse.energy[-1, ENERGY3_DISSIPATED_TOP_SLIDER] >= 0.3 * e0


def test_the_slip_at_the_end_is_the_loss_over_the_threshold():
    """issue 26 item 1: the released tubes' top ends slide one way only (the rod pushes each
    past F_c once), so the loss the sliders booked, F_c sum |ds|, is F_c times the slip each
    holds at the end, summed over the four tubes, to round-off (asserted 1e-12; measured
    0); every top end slid (each slip above 1 % of the mean)."""
    out, start, end, force = _released(1.0)
    slid = np.abs(end - start)
    assert slid.min() > 1e-2 * slid.mean()
    loss = out.energy[-1, ENERGY3_DISSIPATED_TOP_SLIDER]
    assert abs(force * slid.sum() - loss) <= 1e-12 * loss


def test_in_the_plane_the_slider_is_dem_fes():
    """issue 26 item 1: the in-plane reduction (tests/models/test_dem3d.py's pair: the tubes
    held in their planes, frictionless, settled, the light striker) with a top slider of
    0.1 N on both: dem-fe's one slider per guide of n = 2 tubes is the two tubes' own
    sliders with F_c / n and k_s / n each. Within the slider-free reduction's tolerances
    the sensor force (1e-6 of its peak; measured 8.4e-8) and the deflection (1 %;
    measured 7.6e-4) agree, and so does the sliders' loss (asserted 1e-3 of it; measured
    4.7e-4), which is booked in both accounts (each closing within the contract's 2e-5
    of the impact energy; measured 6.4e-6)."""
    _scene, flat, solid = _in_plane_pair(guides__top_slide_force="0.1 N")
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert flat.dt == solid.dt and f.shape == g.shape
    assert np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = flat.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    a, b = (r.histories["energy_dissipated_top_slider"] for r in (flat, solid))
    assert a[-1] > 0.0 and np.abs(a - b).max() <= 1e-3 * a[-1]
    for run in (flat, solid):
        terms = np.sum([v for k, v in run.histories.items() if declared(k).energy], axis=0)
        assert np.abs(terms - terms[0]).max() <= 2e-5 * run.meta["impact_energy_J"]
