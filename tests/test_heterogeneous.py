"""Heterogeneous chains (per-bead radius, mass, material) and the assembly they are built from
(granchain.assembly; docs/model.md, "Heterogeneous geometry")."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import warnings

import numpy as np
import pytest

from granchain import assembly, geometry
from granchain.assembly import LAW_HERTZ_A, LAW_MINDLIN, LAW_TSUJI, assemble
from granchain.config import ConfigError, build_config
from granchain.contact_laws import HERTZ
from granchain.core.chain1d import integrate_chain1d
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.structs import (
    FLAG_FRICTION,
    Chain1dFixedSteps,
    Dem2dVerletRun,
    chain1d_samples,
    dem2d_histories,
)
from granchain.executors import SerialExecutor
from granchain.geometry import build_geometry
from granchain.models import chain1d, dem, settle
from granchain.models.base import SimulationError, normal_contacts
from granchain.models.chain1d import build_chain
from granchain.models.chain1d import initial_state as chain1d_initial_state
from granchain.scene import assemble_stored, from_dict
from granchain.store import Store
from granchain.sweep import run_sweep
from tests.scenes import make_scene

M = 28.2e-3  # kg, the striker of the checks below
DIMER = {"beads.count": 8, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]}}
TAPERED = {"beads.count": 8, "beads.radius": {"taper": 0.9, "first": "9.53 mm"}}


def chain(pattern: dict, **more) -> object:
    return make_scene({**pattern, "solver.t_end": "0.4 ms", **more}, mass=M)


# --- item 1: the assembly ----------------------------------------------------------------------


@pytest.mark.parametrize("offset", [0.0, 40.5e-3])
def test_the_paper_scene_assembles_to_the_coefficients_of_before(offset):
    """issue 23 item 1: the assembly of a paper scene holds exactly the contact coefficients
    the levels were built from before it (the closed forms of docs/model.md sections 2-3,
    in the same floating-point operations)."""
    s = make_scene(mass=M, offset=offset)
    x = assemble(s)
    b, r, m, n = s.beads, s.beads.radius, s.beads.mass, s.beads.count
    e_bb = assembly.effective_modulus(b.material, b.material)
    a_bb = assembly.hertz_coefficient(assembly.effective_radius(r, r), e_bb)
    a_s = assembly.hertz_coefficient(r, assembly.effective_modulus(b.material,
                                                                   s.striker.material))
    a_w = assembly.hertz_coefficient(r, assembly.effective_modulus(b.material, s.sensor))
    alpha = s.contact.damping("steel_steel")[0]
    assert x.params[0, LAW_HERTZ_A] == a_s and x.params[n, LAW_HERTZ_A] == a_w
    assert (x.params[1:n, LAW_HERTZ_A] == a_bb).all()
    assert x.params[0, LAW_TSUJI] == assembly.tsuji_coefficient(
        alpha, assembly.reduced_mass(M, m), a_s)
    assert (x.params[1:n, LAW_TSUJI] == assembly.tsuji_coefficient(
        alpha, assembly.reduced_mass(m, m), a_bb)).all()
    assert x.params[n, LAW_TSUJI] == assembly.tsuji_coefficient(alpha, m, a_w)
    g = s.guides.material
    lam = s.contact.sphere_cylinder_lambda
    b_guide = assembly.hertz_coefficient(lam * r, assembly.effective_modulus(b.material, g))
    assert (x.params[x.guide, LAW_HERTZ_A] == b_guide).all()
    assert (x.params[x.guide, LAW_MINDLIN] == assembly.mindlin_coefficient(
        lam * r, assembly.effective_shear_modulus(b.material, g))).all()
    assert (x.mass[1:] == m).all() and x.mass[0] == M
    assert (x.inertia[1:] == 0.4 * m * r**2).all()
    assert x.uniform and (x.law == HERTZ).all()
    a, gamma = normal_contacts(s)
    assert (a == x.params[x.chain, LAW_HERTZ_A]).all()
    assert (gamma == x.params[x.chain, LAW_TSUJI]).all()


@pytest.mark.parametrize("pattern", [{}, DIMER, TAPERED])
def test_a_stored_scene_assembles_to_the_same_arrays(pattern):
    """issue 23 item 1: a stored run's scene JSON (Scene.to_json, as the store keeps it)
    builds the same Scene and the same assembly, array for array, so that derived values of
    old runs can be recomputed."""
    s = chain(pattern)
    stored = json.loads(s.to_json())
    assert from_dict(stored) == s
    x, y = assemble(s), assemble_stored(stored)
    assert x.digest() == y.digest()
    for name in ("radius", "mass", "inertia", "r_eff", "e_eff", "m_eff", "params"):
        assert np.array_equal(getattr(x, name), getattr(y, name)), name


# --- item 7: heterogeneous chains ----------------------------------------------------------------


def test_patterns_expand_bead_by_bead_and_masses_follow_density():
    """issue 23 item 7: {repeat: [a, b]} cut where the chain ends, {taper: q, first: R}
    bead k = R q^(k-1), and without a mass each bead's is rho (4/3) pi R^3."""
    dimer = make_scene({"beads.count": 5, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]}},
                       mass=M)
    assert dimer.beads.radius == (9.53e-3, 6.35e-3, 9.53e-3, 6.35e-3, 9.53e-3)
    rho = dimer.beads.material.density
    assert dimer.beads.mass == tuple(rho * 4 / 3 * math.pi * r**3 for r in dimer.beads.radius)
    taper = make_scene({"beads.count": 4, "beads.radius": {"taper": 0.8, "first": "10 mm"}},
                       mass=M)
    assert taper.beads.radius == pytest.approx((10e-3, 8e-3, 6.4e-3, 5.12e-3), rel=1e-15)
    given = make_scene({"beads.count": 2, "beads.radius": ["10 mm", "5 mm"],
                        "beads.mass": ["30 g", "4 g"]}, mass=M)
    assert given.beads.mass == (30e-3, 4e-3)
    # materials per bead: the contact between two materials takes both
    mixed = make_scene({"beads.count": 3, "beads.material": ["steel_440c", "ptfe",
                                                             "steel_440c"]}, mass=M)
    x = assemble(mixed)
    steel, ptfe = mixed.beads.material[0], mixed.beads.material[1]
    assert x.e_eff[1] == assembly.effective_modulus(steel, ptfe)
    assert mixed.beads.mass[1] == pytest.approx(ptfe.density * 4 / 3 * math.pi
                                                * mixed.beads.radius**3, rel=1e-15)


def test_an_equal_list_is_the_scalar():
    """issue 23 item 7: a list whose values are all equal is the scalar: the same Scene,
    run id and histories."""
    plain = make_scene({"beads.count": 5, "solver.t_end": "0.3 ms"}, mass=M)
    listed = make_scene({"beads.count": 5, "solver.t_end": "0.3 ms",
                         "beads.radius": ["9.53 mm"] * 5, "beads.mass": ["28.2 g"] * 5,
                         "beads.material": {"repeat": ["steel_440c"]}}, mass=M)
    assert listed == plain and listed.run_id == plain.run_id
    a, b = chain1d.simulate(plain).histories, chain1d.simulate(listed).histories
    assert a.keys() == b.keys()
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def test_role_names_by_contact_type_share_the_run_ids():
    """issue 23 item 7: bead_bead and bead_guide name the roles steel_steel and steel_guide
    (the same scene and run id); both names of one role are refused."""
    for new, old in (({"contact.alpha_n": {"bead_guide": 0.4}},
                      {"contact.alpha_n": {"steel_guide": 0.4}}),
                     ({"contact.friction": {"bead_bead": 0.2, "bead_guide": 0.1}},
                      {"contact.friction": {"steel_steel": 0.2, "steel_guide": 0.1}})):
        assert make_scene(new, mass=M).run_id == make_scene(old, mass=M).run_id
    with pytest.raises(ConfigError, match=r"^<config>: contact\.alpha_n\.bead_guide: the role "
                       r"contact\.alpha_n\.steel_guide, given too: give one of the two$"):
        make_scene({"contact.alpha_n": {"bead_guide": 0.4, "steel_guide": 0.4}}, mass=M)


@pytest.mark.parametrize(("given", "message"), [
    ({"beads.radius": ["9.53 mm"] * 3},
     r"^<config>: beads\.radius: expected one value or a list of beads\.count = 21 values, "
     r"got \[9\.53 mm, 9\.53 mm, 9\.53 mm\] \(3 values\)$"),
    ({"beads.radius": {"taper": 0.9}},
     r"^<config>: beads\.radius: expected a value, a list of beads\.count values or a "
     r"pattern \{repeat: \[a, b, \.\.\.\]\} \| \{taper: q, first: R\}, got \{taper: 0\.9\}$"),
    ({"beads.material": {"taper": 0.9, "first": "ptfe"}},
     r"^<config>: beads\.material: expected a value, a list of beads\.count values or a "
     r"pattern \{repeat: \[a, b, \.\.\.\]\}, got \{taper: 0\.9, first: ptfe\}$"),
    ({"beads.radius": {"repeat": ["9.53 mm", "-1 mm"]}},
     r"^<config>: beads\.radius\.repeat\[1\]: expected a positive value, got '-1 mm'$"),
    ({"beads.mass": []},
     r"^<config>: beads\.mass: expected a value, a list of beads\.count values or a pattern"),
])
def test_a_wrong_list_or_pattern_is_refused_in_one_line(given, message):
    """issue 23 item 7: a wrong length or pattern is refused in one line naming the key."""
    with pytest.raises(ConfigError, match=message) as err:
        make_scene(given, mass=M)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("offset", [0.0, 20e-3])
def test_unequal_beads_touch_and_the_guides_lie_at_the_largest_reach(offset):
    """issue 23 item 7: consecutive centres R_i + R_i+1 apart on the centre line, bead N on
    the sensor face, the guide lines at the largest R + R_G (smaller beads have clearance)."""
    radii = (9.53e-3, 6.35e-3) * 4
    rg = 6.35e-3
    geo = build_geometry("sine", offset, 8, radii, rg, 0.0, 32)
    gaps = np.hypot(*np.diff(geo.beads, axis=0).T)
    assert np.allclose(gaps, np.add(radii[:-1], radii[1:]), rtol=0, atol=1e-12)
    assert geo.beads[-1, 1] == pytest.approx(radii[-1], abs=1e-12)
    assert geo.top == pytest.approx(geo.beads[0, 1] + radii[0], abs=1e-12)
    if offset == 0.0:
        for nodes, _ in geo.guides:
            assert np.allclose(np.abs(nodes[:, 0]), max(radii) + rg, rtol=0, atol=1e-15)


def _sensor(scene, level: str) -> np.ndarray:
    return (chain1d.simulate(scene) if level == "chain1d"
            else dem.simulate(scene, level)).histories["sensor_force"]


@pytest.mark.parametrize("pattern", [DIMER, TAPERED], ids=["dimer", "tapered"])
def test_a_straight_heterogeneous_chain_is_the_same_on_every_level(pattern):
    """issue 23 item 7: a straight dimer or tapered chain gives the same sensor force on
    chain1d, dem2d and dem-fe in rigid guides at an equal dt, within 1e-9 of the peak (the
    chain settled by each level: exactly in 1-D, by Newton on the 2-D levels)."""
    s = chain(pattern, **{"guides.rigid": True, "solver.dt": "5 ns"})
    ref = _sensor(s, "chain1d")
    peak = ref.max()
    assert peak > 10 * ref[0]  # the wave arrived
    for level in ("dem2d", "dem-fe"):
        got = _sensor(s, level)
        n = min(got.size, ref.size)
        assert np.abs(got[:n] - ref[:n]).max() < 1e-9 * peak, level


def test_an_undamped_dimer_conserves_energy_and_momentum_until_the_wall():
    """issue 23 item 7: a dimer chain with damping off (alpha_n 0; friction does nothing on a
    straight chain) keeps its energy (energy_error within 1e-6 of the impact energy on
    chain1d, 1e-5 on dem2d and dem-fe in rigid guides at their coarser auto dt), and
    with gravity 0 its momentum sum m_i v_i (striker and beads, from the integrated state)
    until the wave reaches the wall."""
    s = chain(DIMER, **{"contact.alpha_n": 0.0, "gravity": 0.0,
                        "striker.impact_velocity": 0.443})
    run = chain1d.simulate(s)
    h = run.histories
    e_in = run.meta["impact_energy_J"]
    assert np.abs(h["energy_error"]).max() < 1e-6 * e_in
    for level in ("dem2d", "dem-fe"):  # rigid guides: the same chain, its own account
        other = dem.simulate(s.replace(guides=dataclasses.replace(s.guides, rigid=True)),
                             level)
        # at their auto dt, 1/200 of the period against chain1d's 1/1000: 25 x the error
        assert np.abs(other.histories["energy_error"]).max() < 1e-5 * e_in, level
    arrival = h["t"][np.flatnonzero(h["sensor_force"] > 0.0)[0]]
    model = build_chain(s)
    p0 = -M * 0.443
    for fraction in (0.3, 0.6, 0.95):  # the wave inside the chain, then almost at the wall
        state = chain1d_initial_state(s, model)
        steps = int(fraction * arrival / run.dt)
        fixed = Chain1dFixedSteps(dt=run.dt, n_steps=steps, sample_every=steps,
                                  energy_scale=e_in, energy_tolerance=1.0)
        integrate_chain1d(model, state, fixed, chain1d_samples(2, s.beads.count + 1), None,
                          None)
        p = float(model.mass @ state.velocity)
        assert abs(p - p0) < 1e-12 * abs(p0), fraction
        assert np.abs(state.velocity[1:]).max() > 0.1 * 0.443  # the wave is under way


def test_an_uncertainty_input_on_unequal_beads_is_refused():
    """issue 23 item 7: an uncertainty input on a per-bead key whose beads differ, drawn
    once for every bead (no per_bead), is refused in one line naming per_bead."""
    raw = {"name": "uq", "offsets": [0.0], "striker": {"masses": ["28.2 g"]},
           "beads": {"count": 4, "radius": {"repeat": ["9.53 mm", "6.35 mm"]}},
           "uncertainty": {"samples": 2, "inputs": {
               "beads.radius": {"normal": ["nominal", "1 %"]}}}}
    with pytest.raises(ConfigError) as info:
        build_config(raw)
    assert str(info.value) == (
        "<config>: uncertainty.inputs.beads.radius: expected a key of one value, got a "
        "per-bead key whose beads differ ([0.00953, 0.00635, 0.00953, 0.00635]): draw each "
        "bead about its own value (per_bead: true)")


# --- item 7: per-bead uncertainty draws (per_bead: true) ---------------------------------------

DISORDERED = {"name": "disordered", "offsets": [0.0], "striker": {"masses": ["28.2 g"]},
              "beads": {"count": 6}, "solver": {"t_end": "0.4 ms"},
              "uncertainty": {"samples": 4, "seed": 3, "inputs": {
                  "beads.radius": {"truncnormal": ["nominal", "3 %", "-10 %", "+10 %"],
                                   "per_bead": True}}}}


def _uq(raw: dict, **inputs) -> dict:
    return {**raw, "uncertainty": {**raw["uncertainty"], "inputs": inputs}}  # a new section


def test_a_per_bead_ensemble_draws_each_bead_and_its_masses_follow_density():
    """issue 23 item 7: per_bead: true gives each scene beads.count radii, bead k the draw
    named beads.radius[k] (stored as the scene's draws), all different, within the
    truncnormal's bounds; with no beads.mass given each mass is its density's, as for any
    list of radii. On a tapered chain each bead is drawn about its own radius; beads.mass
    draws per bead the same way, the radius kept."""
    scenes = build_config(DISORDERED).scenes
    assert [s.sample for s in scenes] == [0, 1, 2, 3]
    r0 = 9.53e-3
    for s in scenes:
        draws = dict(s.draws)
        assert list(draws) == [f"beads.radius[{k}]" for k in range(1, 7)]
        assert s.beads.radius == tuple(draws.values())
        assert len(set(s.beads.radius)) == 6
        assert all(0.9 * r0 <= r <= 1.1 * r0 for r in s.beads.radius)
        rho = s.beads.material.density
        assert s.beads.mass == pytest.approx([rho * 4 / 3 * math.pi * r**3
                                              for r in s.beads.radius], rel=1e-12)
    assert len({s.run_id for s in scenes}) == 4
    tapered = build_config({**DISORDERED, "beads": {"count": 6, "radius": {
        "taper": 0.8, "first": "9.53 mm"}}}).scenes
    for s in tapered:
        for k, r in enumerate(s.beads.radius):
            assert 0.9 <= r / (r0 * 0.8 ** k) <= 1.1
    masses = build_config(_uq(DISORDERED, **{"beads.mass": {
        "uniform": ["-5 %", "+5 %"], "per_bead": True}})).scenes
    for s in masses:  # a mass drawn per bead: the radius stays the scalar
        assert s.beads.radius == r0 and s.beads.mass == tuple(dict(s.draws).values())
        assert all(0.95 * 28.2e-3 <= m <= 1.05 * 28.2e-3 for m in s.beads.mass)


def test_per_bead_draws_that_come_out_equal_are_the_scalar(monkeypatch):
    """issue 23 item 7: a per_bead sample whose beads all draw one value is the scalar's
    scene: the same radius (one float), the same run id as the shared draw (no per_bead) at
    that coordinate; the draws differ only in their names (beads.radius[k] or
    beads.radius), which the run id does not hash."""
    from granchain.study import sensitivity

    us = (0.2, 0.5, 0.9)
    drawn = copy.deepcopy(DISORDERED)
    shared = _uq(drawn, **{"beads.radius": {"truncnormal": ["nominal", "3 %", "-10 %",
                                                             "+10 %"]}})
    for raw in (drawn, shared):
        raw["uncertainty"] |= {"samples": len(us), "sampling": "lhs"}
    monkeypatch.setattr(sensitivity, "design",
                        lambda uq, sens: np.array([[u] * uq.dimensions for u in us]))
    per_bead, one = build_config(drawn).scenes, build_config(shared).scenes
    for a, b in zip(per_bead, one, strict=True):
        assert isinstance(a.beads.radius, float) and a.beads.radius == b.beads.radius
        assert a.run_id == b.run_id
        assert set(dict(a.draws).values()) == set(dict(b.draws).values())


def test_a_disordered_chain_runs_on_chain1d_and_its_energy_account_closes():
    """issue 23 item 7: a sample of a per_bead ensemble (six beads of drawn radii, masses by
    density) runs on chain1d and its energy account closes (energy_error within 1e-6 of the
    impact energy, damping on); the wave reaches the wall."""
    scene = build_config(DISORDERED).scenes[1]
    assert isinstance(scene.beads.radius, tuple)
    run = chain1d.simulate(scene)
    h = run.histories
    assert np.abs(h["energy_error"]).max() < 1e-6 * run.meta["impact_energy_J"]
    assert h["sensor_force"].max() > 10 * h["sensor_force"][0]


def test_per_bead_with_a_swept_bead_count_is_refused_in_one_line():
    """issue 23 item 7: a per_bead input has one column per bead, so a matrix axis over
    beads.count beside it is refused in one line naming the input and the axis."""
    raw = {**DISORDERED, "matrix": {"beads.count": [4, 6]}}
    with pytest.raises(ConfigError) as info:
        build_config(raw)
    assert str(info.value) == (
        "<config>: uncertainty.inputs.beads.radius: expected per_bead on a chain of one "
        "beads.count (one unit-cube column per bead), got beads.count swept by "
        "matrix.beads.count: draw each chain length in a config of its own")


def test_unequal_beads_settle_under_their_own_weights():
    """issue 23 item 7: the settle carries each bead's own weight: on a straight chain of
    unequal masses and materials the sensor's static force is sum m_i g on every level; on
    a curved chain of unequal masses (equal radii) dem2d and dem-fe in rigid guides settle
    to the same state (the same static problem), and soft guides settle too."""
    straight = make_scene({"beads.count": 5, "solver.t_end": "0.2 ms",
                           "beads.mass": ["28.2 g", "10 g", "28.2 g", "5 g", "20 g"],
                           "beads.material": {"repeat": ["steel_440c", "ptfe"]}}, mass=M)
    weight = math.fsum(straight.beads.mass) * straight.gravity
    assert _sensor(straight, "chain1d")[0] == pytest.approx(weight, rel=1e-9)
    for level in ("dem2d", "dem-fe"):
        assert _sensor(straight, level)[0] == pytest.approx(weight, rel=1e-6), level
    curved = {"beads.count": 5, "solver.t_end": "0.2 ms", "guides.elements": 8,
              "beads.mass": {"repeat": ["28.2 g", "10 g"]}}
    rigid = make_scene({**curved, "guides.rigid": True}, mass=M, offset=4e-3)
    f0 = {level: _sensor(rigid, level)[0] for level in ("dem2d", "dem-fe")}
    assert f0["dem2d"] == pytest.approx(f0["dem-fe"], rel=1e-9)
    soft = dem.simulate(make_scene(curved, mass=M, offset=4e-3), "dem-fe")
    assert soft.meta["settle_residual"] < 1e-6


CURVED_DIMER = {"beads.count": 5, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]},
                "guides.elements": 8, "solver.t_end": "0.3 ms"}


def _settled_at_rest(scene, level: str) -> tuple:
    """(setup, settled state, frictionless normal forces) of ``scene`` at ``level``: a stable
    equilibrium (residual below STATIC_ACCEPT, no negative mode), every bead-bead and sensor
    contact closed and pushing."""
    s = dem.setup(scene, level)
    x = dem.initial_state(s)
    settle.settle_cache_clear()
    diag = settle.settle(scene, s, x)
    assert diag["settle_residual"] < settle.STATIC_ACCEPT
    assert diag["settle_negative_modes"] == 0
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    p = settle._Static(scene, s, x, flags)
    p.force(p.z())
    fn = p.work.normal_force.copy()
    assert (fn[1:] > 0.0).all()
    return s, x, fn


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_a_curved_chain_of_unequal_radii_settles_at_rest(level):
    """issue 23 item 7: a curved dimer (its small beads with 3.2 mm clearance) settles: the
    rigid beads' rest state (geometry.resting_placement) then Newton on the kernel's forces
    give a stable equilibrium (residual below STATIC_ACCEPT bead weights, no negative
    mode); every bead-bead and sensor contact is compressive and each small bead rests on a
    guide (the guide force balancing it, pushing); from there the chain stays at rest
    (striker away, friction on: bead speeds below 1e-4 m/s over 1 ms)."""
    scene = make_scene({**CURVED_DIMER, "guides.rigid": level == "dem2d"}, mass=M, offset=4e-3)
    s, x, fn = _settled_at_rest(scene, level)
    weight = assemble(scene).mass[1:] * scene.gravity
    pos = x.pos
    for i in (1, 3):  # the small beads: the guide carries what the pairs and gravity leave
        pairs = np.zeros(2)
        for j, c in ((i - 1, i), (i + 1, i + 1)):
            u = (pos[i] - pos[j]) / np.hypot(*(pos[i] - pos[j]))
            pairs += fn[c] * u
        guide = -(pairs + (0.0, -weight[i]))
        assert np.hypot(*guide) > 1e-3 * weight[i]
        assert np.abs(pos[i, 0] - s.geometry.beads[i, 0]) > 1e-3  # moved off the centre line
    x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)
    dt = dem.stable_dt(scene, s)
    steps = int(1e-3 / dt)
    status, *_ = integrate_dem2d(s.model, x, Dem2dVerletRun(dt, steps, steps, steps, 1.0, 1e300),
                                 dem2d_histories(1, 2, s.monitor), None, None, None,
                                 mechanisms_of(s.model))
    assert status == 0 and np.abs(x.vel).max() < 1e-4
    run = dem.simulate(scene, level)  # accepted at load now, and run from the settled state
    assert run.meta["settle_residual"] < settle.STATIC_ACCEPT
    assert run.histories["sensor_force"][0] == pytest.approx(weight.sum(), rel=1e-2)


@pytest.mark.parametrize("keys", [
    {"gravity": 0.0, "striker.impact_velocity": 0.3, "striker.precompression": "2 N"},
    {"gravity_angle": "60 deg"}], ids=["held_force_at_g0", "tilted_60"])
def test_a_curved_chain_of_unequal_radii_rests_under_what_loads_it_along_the_chain(keys):
    """The 2-D rest state's potential is what loads the chain along it, dem3d-fe's rule:
    the weights along the chain (m g cos of the tilt) and the held force on bead 1. At g = 0
    under a held 2 N the weights alone are zero, and the rest state divided by their sum
    (a RuntimeWarning, a NaN objective, the centre line as the start): now it starts from
    the rigid beads' rest state under F0, with no warning (warnings are errors here), and
    settles to a stable equilibrium (residual below STATIC_ACCEPT, no negative mode), each
    small bead off the centre line on a guide, every bead-bead and sensor contact
    compressive. Tilted 60 deg the weights across the chain (m g sin of the tilt, towards
    -x) are in the potential too (``lateral``): without them the rigid start put the small
    beads on the convex side and Newton failed (residual 1.5e-3 bead weights after 592
    iterations); with them 3 iterations (2 under the held force). The rest state is a KKT
    point: its rigid forces (the multipliers) times the constraints' Jacobian are the loads
    on every bead, across and along, to 1e-12 of their sum (measured 2.5e-14)."""
    scene = make_scene({**CURVED_DIMER, "guides.rigid": True, **keys}, mass=M, offset=4e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s, x, _ = _settled_at_rest(scene, "dem2d")
    for i in (1, 3):
        assert np.abs(x.pos[i, 0] - s.geometry.beads[i, 0]) > 1e-3
    n = scene.beads.count
    load = assemble(scene).mass[1:] * scene.gravity_along
    load[0] += scene.striker.precompression
    g = scene.guides
    across = assemble(scene).mass[1:] * scene.gravity_lateral
    rest = geometry.resting_placement(g.shape, scene.offset, n, scene.beads.radius, g.radius,
                                      g.clearance, s.geometry.height, load, g.tube_cos,
                                      lateral=across)
    assert rest.force.size > 0  # the start's forces are known: a KKT point
    balance = rest.force @ rest.jacobian  # the potential's gradient, (x, y) per bead
    expected = np.zeros(2 * n)
    expected[0::2], expected[1::2] = across, load
    assert np.abs(balance - expected).max() < 1e-12 * (load.sum() + across.sum())
    settle.settle_cache_clear()


def test_the_dimer_config_chain_settles_at_the_paper_offset_in_rigid_guides():
    """issue 23 item 7: configs/dimer.yaml's chain (20 beads, 9.53 / 4.76 mm) bent to the
    paper's 40.5 mm in rigid guides settles from the rigid beads' rest state to a stable
    minimum (residual below static_accept, no negative mode) in at most 6 Newton
    iterations, every small bead moved off the centre line onto a guide."""
    scene = make_scene({"beads.count": 20, "beads.radius": {"repeat": ["9.53 mm", "4.76 mm"]},
                        "guides.rigid": True, "solver.t_end": "0.2 ms"}, mass=M, offset=0.0405)
    s = dem.setup(scene, "dem2d")
    x = dem.initial_state(s)
    settle.settle_cache_clear()
    diag = settle.settle(scene, s, x)
    assert diag["settle_residual"] < settle.static_accept(20)
    assert diag["settle_negative_modes"] == 0 and diag["settle_iterations"] <= 6
    assert (np.abs(x.pos[1::2, 0] - s.geometry.beads[1::2, 0]) > 1e-3).all()
    settle.settle_cache_clear()


def test_a_curved_chain_whose_foot_folds_fails_in_one_line():
    """issue 23 item 7: a steep taper bent 2 cm comes to rest with its last two beads side by
    side on the sensor face (the rigid rest state says so), which the 2-D levels cannot
    hold (bead N alone has a face contact): the run fails in one line saying why and what
    to set; it runs without the settle."""
    taper = {"beads.count": 8, "beads.radius": {"taper": 0.9, "first": "9.53 mm"},
             "guides.rigid": True, "solver.t_end": "0.2 ms"}
    with pytest.raises(SimulationError) as info:
        dem.simulate(make_scene(taper, mass=M, offset=0.02), "dem2d")
    assert str(info.value) == (
        "settle: this curved chain of unequal radii comes to rest with bead 7 beside bead 8 on "
        "the sensor face (its foot folds: the rigid beads' rest state), which the 2-D levels "
        "do not model (bead 8 alone touches the face); set solver.settle: false, or gravity: 0")
    run = dem.simulate(make_scene({**taper, "solver.settle": False}, mass=M, offset=0.02),
                       "dem2d")
    assert run.status == "ok"


def test_a_run_read_back_from_a_store_assembles_to_its_arrays(tmp_path):
    """issue 23 item 1: the scene JSON a store holds for a run (dimer and uniform) builds
    the run's assembly array for array; a key an older store lacks (sensor.stiffness, before
    issue 18) takes its neutral value, the same assembly."""
    config = build_config({"name": "asm", "offsets": [0.0], "striker": {"masses": ["28.2 g"]},
                           "beads": {"count": 4, "radius": {"repeat": ["9.53 mm", "6 mm"]}},
                           "solver": {"t_end": "0.2 ms"}})
    path = tmp_path / "asm.h5"
    run_sweep(config, path, SerialExecutor())
    scene = config.scenes[0]
    stored = Store(path).run(scene.run_id).scene
    assert assemble_stored(stored).digest() == assemble(scene).digest()
    older = {k: v for k, v in stored.items() if k not in ("sensor_stiffness",
                                                         "sensor_cap_mass")}
    assert assemble_stored(older).digest() == assemble(scene).digest()
    assert from_dict(older).run_id == scene.run_id
