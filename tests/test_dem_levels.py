"""dem2d and dem-fe model levels: physics checks on short scenes (docs/model.md sections 2-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.beam import build_frame
from granchain.core.guide_contact import closest_point, curve_position
from granchain.geometry import build_geometry
from granchain.models import chain1d, dem
from granchain.models.base import SimulationError
from granchain.scene import force_window_end
from tests.scenes import CONSERVATIVE, make_scene

PAPER_DELTA = 40.5e-3


def scene(offset=0.0, mass=28.2e-3, t_end=1.5e-3, conservative=False, **sections):
    """make_scene with whole config sections (``beads={"count": 5}``) as keyword arguments;
    ``conservative``: damping, friction and gravity off."""
    overrides = {"solver.t_end": t_end}
    if conservative:
        overrides |= {**CONSERVATIVE, "contact.friction.steel_steel": 0.0,
                      "contact.friction.steel_guide": 0.0}
    for section, values in sections.items():
        overrides |= {f"{section}.{key}": value for key, value in values.items()}
    return make_scene(overrides, mass=mass, offset=offset)


@pytest.mark.parametrize("shape", ["sine", "arc", "clamped"])
def test_geometry_beads_touch_and_guides_are_offset(shape):
    r, rg, n = 9.53e-3, 6.35e-3, 21
    geo = build_geometry(shape, PAPER_DELTA, n, r, rg, 0.0, 40)
    gaps = np.hypot(*np.diff(geo.beads, axis=0).T)
    assert np.allclose(gaps, 2 * r, rtol=0, atol=1e-12)
    assert geo.beads[-1] == pytest.approx([0.0, r], abs=1e-12)  # bottom bead on the sensor
    assert geo.beads[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert geo.top == pytest.approx(geo.beads[0, 1] + r)
    if shape != "clamped" or n % 2:  # mid-height offset
        mid = np.interp(0.5 * (geo.beads[0, 1] + r), geo.beads[::-1, 1], geo.beads[::-1, 0])
        assert mid == pytest.approx(PAPER_DELTA, rel=2e-3)
    frame = build_frame(geo.guides, 0.46e9, 1.0, 1.0, 1.0)
    q = np.zeros(6)
    for g, (first, last) in enumerate(frame.guide_elems):
        assert geo.guides[g][0][0, 1] == pytest.approx(0.0, abs=1e-12)  # from the sensor face
        assert geo.guides[g][0][-1, 1] == pytest.approx(geo.top, abs=1e-12)  # to the chain top
        for p in geo.beads:
            e, xi = closest_point(first, 0.5, first, last, p[0], p[1], q, False,
                                  frame.elem_nodes, frame.elem, q)
            c = curve_position(e, xi, frame.elem, q)
            assert math.hypot(p[0] - c[0], p[1] - c[1]) == pytest.approx(r + rg, abs=1e-7)


@pytest.mark.parametrize("shape", ["sine", "arc", "clamped"])
@pytest.mark.parametrize("offset", [0.0, 11.4e-3, PAPER_DELTA])
def test_the_guides_offset_points_are_each_points_own_bit_for_bit(shape, offset):
    """issue 25 item 4: the guide lines' points, the centre line evaluated on the whole
    array at once (geometry._offset_points), are the floats of each point evaluated alone
    (geometry._offset_point), on either side; and each lies the offset distance from its
    centre-line point, along the normal (the offset curve's definition)."""
    from granchain.geometry import _offset_point, _offset_points, centre_line

    curve = centre_line(shape, offset, 0.39)
    s = np.linspace(-0.02, 0.41, 2401)
    for dist in (-0.0159, 0.0159):
        together = _offset_points(curve, s, dist, 9.53e-3)
        alone = np.array([_offset_point(curve, t, dist, 9.53e-3) for t in s])
        assert together.tobytes() == alone.tobytes()
        x, _slope = curve(s)
        centre = np.column_stack([np.asarray(x, float), 9.53e-3 + s])
        assert np.allclose(np.hypot(*(together - centre).T), abs(dist), rtol=0, atol=1e-12)


def test_straight_height_is_21_diameters():
    assert build_geometry("sine", 0.0, 21, 9.53e-3, 6.35e-3, 0.0, 40).top == pytest.approx(
        0.40026)


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_straight_chain_agrees_with_chain1d(level):
    s = scene()
    ref = chain1d.simulate(s).histories
    got = dem.simulate(s, level).histories
    assert got["t"][-1] == pytest.approx(ref["t"][-1])
    peak = ref["sensor_force"].max()
    n = min(got["t"].size, ref["t"].size)
    assert np.abs(got["sensor_force"][:n] - ref["sensor_force"][:n]).max() < 1e-3 * peak
    assert got["sensor_force"][0] == pytest.approx(21 * 28.2e-3 * 9.81, rel=1e-5)  # settled


def test_energy_balance_closes_and_converges_at_second_order():
    s = scene(PAPER_DELTA, conservative=True)
    coarse = dem.simulate(s, "dem-fe")
    fine = dem.simulate(scene(PAPER_DELTA, conservative=True, solver={"dt": coarse.dt / 2}),
                        "dem-fe")
    e_in = coarse.meta["impact_energy_J"]
    err_c = np.abs(coarse.histories["energy_error"]).max()
    err_f = np.abs(fine.histories["energy_error"]).max()
    assert err_c < 1e-4 * e_in
    assert 3.5 < err_c / err_f < 4.5
    # the guides took part: strain energy and deflection are not zero
    assert coarse.histories["energy_guide_strain"].max() > 1e-3 * e_in
    assert np.abs(coarse.histories["guide_deflection"]).max() > 0


@pytest.mark.parametrize("mass", [14.1e-3, 678e-3])
def test_energy_balance_closes_at_second_order_with_friction_and_damping(mass):
    # Everything on, 10 ms of the paper's curved chain. The Mindlin springs advance with the
    # half-step sliding rate and, loading, with the midpoint stiffness, and their account
    # books the work of the forces the beads felt: the balance is second order in dt. With
    # the end-of-step rate it was 3-5e-4 here; with the end-of-step stiffness and the
    # account's trapezoid begun at the rescaled force, 3-7e-5 and first order.
    coarse = dem.simulate(scene(PAPER_DELTA, mass=mass, t_end=10e-3), "dem-fe")
    fine = dem.simulate(scene(PAPER_DELTA, mass=mass, t_end=10e-3,
                              solver={"dt": coarse.dt / 2}), "dem-fe")
    h = coarse.histories
    assert h["energy_dissipated_sliding"][-1] > 0.0  # friction did slide
    assert h["energy_dissipated_tangential"][-1] > 0.0
    err_c = np.abs(h["energy_error"]).max()
    err_f = np.abs(fine.histories["energy_error"]).max()
    # 1.4-1.5e-5: after the force record the slow phase's 5 x dt (numerics version 5; 7e-6
    # in one step throughout), and the order is kept: the slow step halves with dt
    assert err_c < 3e-5 * coarse.meta["impact_energy_J"]
    assert 3.0 < err_c / err_f < 5.0


def test_stuck_contacts_converge_at_second_order():
    # mu = 1 on the steel contacts: the bead-bead springs stick and are loaded and unloaded
    # by every wave. Successive dt halvings of the guide deflection and the sensor force
    # shrink 4-7x (with the end-of-step stiffness on loading 1.8x and 2.3x: first order).
    runs = []
    for dt_safety in (1.0, 0.5, 0.25):
        runs.append(dem.simulate(scene(PAPER_DELTA, mass=678e-3, t_end=4e-3,
                                       contact={"friction": {"steel_steel": 1.0,
                                                             "steel_guide": 0.0}},
                                       solver={"dt_safety": dt_safety}), "dem-fe").histories)
    for key in ("guide_deflection", "sensor_force"):
        a, b, c = (r[key] for r in runs)
        ratio = np.abs(a - b).max() / np.abs(b - c).max()
        assert 3.0 < ratio < 8.0, (key, ratio)


def test_first_bending_frequency_matches_beam_theory():
    """Straight guide, bottom clamped, top held sideways only: clamped-pinned, beta L = 3.9266."""
    s = scene()
    setup = dem.setup(s, "dem-fe")
    g = s.guides
    length = setup.geometry.top
    exact = 3.926602312**2 / (2 * math.pi * length**2) * math.sqrt(
        g.material.youngs_modulus * g.second_moment / (g.material.density * g.area))
    assert setup.first_bending_frequency == pytest.approx(exact, rel=1e-2)
    # the cheap bound used for dt is an upper bound of the real highest frequency
    assert setup.max_frequency >= setup.frame.max_frequency() * (1 - 1e-9)


def test_dem_fe_setup_at_2000_beads_is_sparse_and_right():
    """2,000 beads, guides.elements auto (5,997 per guide, 36k DOF), settle off: nothing of
    size n_dof^2 (dense K and M would be 9 GB), built in seconds, and the first bending mode
    of the 38 m guide is the clamped-pinned beam's (beta L = 3.9266)."""
    import tracemalloc

    from granchain.geometry import scene_geometry

    s = scene(beads={"count": 2000}, solver={"settle": False, "t_end": 8e-6,
                                             "slow_sample_rate": 1e6})
    assert s.guides.elements == 3 * (2000 - 1)
    dem._guides.cache_clear()
    setup = dem.setup(s, "dem-fe")  # its time is benchmarks/bench_dem_fe.py's (scaling)
    frame = setup.frame
    n_dof, n_el = frame.n_dof, frame.elem_nodes.shape[0]
    assert n_dof == 2 * 3 * (s.guides.elements + 1)
    # every kernel array is O(n_dof): the largest are the (n_el, 6, 6) element matrices
    model = setup.model
    arrays = [*model.contacts, *model.guides, model.flags, setup.start_elements]
    assert max(np.asarray(v).size for v in arrays) <= 36 * n_el < 12 * n_dof
    assert frame.stiffness.nnz <= 36 * n_el and frame.mass.nnz <= 36 * n_el
    # the FE part (the geometry is O(n) by construction, and slow under tracemalloc)
    geometry = scene_geometry(s)
    tracemalloc.start()
    fe = dem.guide_frame(s, geometry)
    fe.eigen(1, guide=0)
    fe.max_frequency_bound()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 0.01 * 2 * 8 * n_dof**2  # bytes: 1 % of a dense K and M (~30 MB here)
    g = s.guides
    length = setup.geometry.top
    exact = 3.926602312**2 / (2 * math.pi * length**2) * math.sqrt(
        g.material.youngs_modulus * g.second_moment / (g.material.density * g.area))
    # 1.3e-4 off at 5,997 elements (within 1e-4 at 3,998): the shift-invert solve of a beam
    # K whose condition number grows as n^4 (~1e15 here) loses digits there
    assert setup.first_bending_frequency == pytest.approx(exact, rel=5e-4)
    # and it runs: a few steps of the real kernel, the energy balance sampled every 1 us
    r = dem.simulate(s, "dem-fe")
    assert r.status == "ok" and r.n_steps > 20 and r.histories["t_guide"].size == 9
    assert np.abs(r.histories["energy_error"]).max() < 1e-4 * r.meta["impact_energy_J"]


def test_t_end_auto_covers_the_first_bending_period():
    s = scene(PAPER_DELTA, t_end="auto")
    fe = dem.setup(s, "dem-fe")
    assert dem.run_end(s, fe) == pytest.approx(1 / fe.first_bending_frequency)
    assert dem.run_end(s, fe) > force_window_end(s)
    assert dem.run_end(s, dem.setup(s, "dem2d")) == pytest.approx(force_window_end(s))


def test_mesh_convergence_of_the_guide_deflection():
    """Lighter version of benchmarks/mesh_convergence.py (a full run there): 8 ms."""
    maxima = []
    for elements in (40, 80):
        r = dem.simulate(scene(PAPER_DELTA, mass=113e-3, t_end=8e-3,
                               guides={"elements": elements}), "dem-fe")
        maxima.append(np.abs(r.histories["guide_deflection"]).max())
    assert maxima[0] > 1e-4
    assert maxima[1] == pytest.approx(maxima[0], rel=1e-2)


def test_run_result_contract():
    r = dem.simulate(scene(PAPER_DELTA, t_end=1e-3), "dem-fe")
    h = r.histories
    need = ["t", "sensor_force", "striker_force", "t_guide", "guide_deflection",
            "energy_kinetic", "energy_contact", "energy_guide_strain", "energy_gravity",
            "energy_dissipated_normal", "energy_dissipated_tangential",
            "energy_dissipated_sliding", "energy_error"]
    assert set(need) <= set(h)
    assert r.model == "dem-fe" and r.status == "ok" and r.n_steps > 0 and r.dt > 0
    for name in (k for k in need if k not in ("t", "t_guide")):
        base = r.time_bases[name]
        assert base in ("t", "t_guide") and h[name].shape == h[base].shape, name
        assert name in r.units
    assert r.time_bases["sensor_force"] == "t" and r.time_bases["guide_deflection"] == "t_guide"
    assert np.allclose(np.diff(h["t"]), 1e-6)
    assert np.allclose(np.diff(h["t_guide"]), 50e-6)
    for key in ("impact_energy_J", "sample_every", "guide_first_bending_frequency_Hz",
                "guide_elements"):
        assert key in r.meta
    assert h["energy_dissipated_normal"][-1] > 0
    assert np.abs(h["energy_error"]).max() < 0.01 * r.meta["impact_energy_J"]
    rigid = dem.simulate(scene(PAPER_DELTA, t_end=1e-3), "dem2d")
    assert rigid.model == "dem2d" and not rigid.histories["guide_deflection"].any()
    assert rigid.histories["sensor_force"].max() > 0


def test_unstable_dt_raises_with_a_stable_suggestion():
    with pytest.raises(SimulationError, match=r"dt .* at most"):
        dem.simulate(scene(PAPER_DELTA, t_end=2e-3, solver={"dt": 4e-5}), "dem-fe")


def test_rayleigh_damping_and_consistent_mass_options():
    base = dem.simulate(scene(PAPER_DELTA, mass=113e-3, t_end=3e-3), "dem-fe")
    damped = dem.simulate(scene(PAPER_DELTA, mass=113e-3, t_end=3e-3,
                                guides={"rayleigh_alpha": 50.0}), "dem-fe")
    h = damped.histories
    assert h["energy_dissipated_structural"][-1] > 0
    assert np.abs(h["energy_error"]).max() < 0.01 * damped.meta["impact_energy_J"]
    assert np.abs(h["guide_deflection"]).max() < np.abs(
        base.histories["guide_deflection"]).max()
    # stiffness-proportional damping: its power is booked, so the balance still closes
    beta = dem.simulate(scene(PAPER_DELTA, mass=113e-3, t_end=3e-3,
                              guides={"rayleigh_beta": 1e-5}), "dem-fe").histories
    assert beta["energy_dissipated_structural"][-1] > 0
    assert np.abs(beta["energy_error"]).max() < 0.01 * damped.meta["impact_energy_J"]
    consistent = dem.setup(scene(PAPER_DELTA, guides={"mass_matrix": "consistent"}), "dem-fe")
    lumped = dem.setup(scene(PAPER_DELTA), "dem-fe")
    assert consistent.first_bending_frequency == pytest.approx(lumped.first_bending_frequency,
                                                               rel=1e-2)
    run = dem.simulate(scene(PAPER_DELTA, t_end=0.5e-3, conservative=True,
                             guides={"mass_matrix": "consistent"}), "dem-fe")
    assert np.abs(run.histories["energy_error"]).max() < 1e-4 * run.meta["impact_energy_J"]
