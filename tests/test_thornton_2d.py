"""Thornton's law on the 2-D levels (issue 23 item 2): the pair contacts (striker, bead-bead,
sensor) of dem2d and dem-fe run core/normal_law.normal_force as chain1d's Verlet kernel does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.assembly import assemble
from granchain.config import apply_overrides, build_config
from granchain.contact_laws import BY_ID, THORNTON_LAW
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.normal_law import PARAM_YIELD_OVERLAP, STATE_MAX_OVERLAP, plastic_total
from granchain.core.structs import (
    FLAG_FRICTION,
    Dem2dVerletRun,
    chain_laws_state,
    dem2d_histories,
)
from granchain.models import chain1d, dem, settle
from granchain.models.base import chain_laws

STRAIGHT = {"offsets": [0.0]}
# the paper's straight chain, the 113 g striker, Thornton on steel, rigid guides, one dt
THORNTON = ("striker.masses=[113 g]", "contact.normal_law.steel_steel=thornton",
            "guides.rigid=true", "solver.dt=5 ns")


def scene_of(*overrides: str):
    return build_config(apply_overrides(STRAIGHT, overrides)).scenes[0]


@pytest.fixture(scope="module")
def runs():
    scene = scene_of(*THORNTON)
    return {"chain1d": chain1d.simulate(scene),
            **{level: dem.simulate(scene, level) for level in ("dem2d", "dem-fe")}}


def test_a_straight_thornton_chain_is_the_same_on_every_level(runs):
    """issue 23 item 2: a straight Thornton chain gives the same sensor force on chain1d,
    dem2d and dem-fe in rigid guides at an equal dt, within 1e-9 of the peak, and yields
    (its peak below Hertz's: tests/test_normal_laws.py holds the chain1d comparison)."""
    ref = runs["chain1d"].histories["sensor_force"]
    peak = ref.max()
    assert peak > 10 * ref[0]  # the wave arrived
    for level in ("dem2d", "dem-fe"):
        got = runs[level].histories["sensor_force"]
        n = min(got.size, ref.size)
        assert n > 0.9 * ref.size
        assert np.abs(got[:n] - ref[:n]).max() < 1e-9 * peak, level


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_a_thornton_chain_closes_its_energy_account_on_the_2d_levels(runs, level):
    """issue 23 item 2: on the 2-D levels the plastic channel holds the work of yielding
    (0 at the start: the settled chain is below yield; at the end the same fraction of the
    impact as chain1d's within 1e-6), and kinetic + contact + strain + gravity + damping +
    plastic stays at its start within 1e-6 of the impact energy."""
    run = runs[level]
    h = run.histories
    e_in = run.meta["impact_energy_J"]
    plastic = h["energy_dissipated_plastic"]
    assert plastic.size == h["t_guide"].size
    assert plastic[0] == 0.0
    assert plastic[-1] > 0.1 * e_in
    ref = runs["chain1d"].histories["energy_dissipated_plastic"][-1]
    assert abs(plastic[-1] - ref) < 1e-6 * e_in
    assert abs(h["energy_error"]).max() < 1e-6 * e_in


def test_a_hertz_run_on_the_2d_levels_stores_no_plastic_history():
    """issue 23 item 2: the plastic channel is written only where a law yields."""
    run = dem.simulate(scene_of("guides.rigid=true", "solver.t_end=0.2 ms"), "dem2d")
    assert "energy_dissipated_plastic" not in run.histories


PAST_YIELD = ("contact.normal_law.steel_steel=thornton", "contact.yield_pressure=0.3 GPa",
              "solver.t_end=0.2 ms")


@pytest.mark.parametrize(("level", "offset"), [("dem2d", 0.0), ("dem2d", 0.0405),
                                               ("dem-fe", 0.0405)])
def test_a_chain_settled_past_yield_rests_on_its_loading_curve_on_the_2d_levels(level, offset):
    """issue 23 item 2: a chain whose weight loads its contacts past yield (p_y = 0.3 GPa)
    settles on the 2-D levels on each contact's loading curve: every settled overlap is the
    twin's loading-curve inverse of the kernel's static force on it (1e-9), the law state
    is what that overlap implies (largest overlap = it), the straight chain's static forces
    are its weights; the plastic work at t = 0 (the settle's, booked in the channel's first
    sample) is the twin's loading minus unloading area at those overlaps (1e-9, and
    chain1d's on the straight chain); from there the chain stays at rest and yields no
    further; the run's energy account closes (1e-5 of the impact energy: Hertz's on the
    same scene is 6e-6)."""
    scene = build_config(apply_overrides({"offsets": [offset]}, (
        *PAST_YIELD, f"guides.rigid={'true' if level == 'dem2d' else 'false'}"))).scenes[0]
    s = dem.setup(scene, level)
    x = dem.initial_state(s)
    laws = chain_laws_state(chain_laws(scene))
    settle.settle_cache_clear()
    diag = settle.settle(scene, s, x, laws=laws)
    assert diag["settle_residual"] < settle.STATIC_ACCEPT
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    states = laws.state.copy()
    p = settle._Static(scene, s, x, flags, laws)
    p.force(p.z())
    assert np.array_equal(laws.state, states)  # what the settled overlaps imply
    fn, overlap = p.work.normal_force[1:], p.overlaps(p.z())  # contacts 1..N
    n = scene.beads.count
    for c in range(1, n + 1):
        law = BY_ID[int(laws.law[c])]
        assert overlap[c - 1] == pytest.approx(law.overlap_at_force(laws.params[c], fn[c - 1]),
                                               rel=1e-9)
        # (the kernel's distance and numpy's hypot differ in rounding)
        assert laws.state[c, STATE_MAX_OVERLAP] == pytest.approx(overlap[c - 1], rel=1e-9)
    # past yield below the top contact (which carries one bead, less on the curved chain)
    assert (laws.state[2:, STATE_MAX_OVERLAP] > laws.params[2:, PARAM_YIELD_OVERLAP]).all()
    if offset == 0.0:
        weights = np.cumsum(assemble(scene).mass[1:]) * scene.gravity
        assert fn == pytest.approx(weights, rel=1e-6)
    areas = math.fsum(BY_ID[int(laws.law[c])].work_at_overlap(laws.params[c], overlap[c - 1])
                      - BY_ID[int(laws.law[c])].rebound_energy(laws.params[c], overlap[c - 1])
                      for c in range(1, n + 1))
    assert plastic_total(laws) == pytest.approx(areas, rel=1e-9)
    x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)  # striker away: the chain stays put
    dt = dem.stable_dt(scene, s)
    steps = int(5e-4 / dt)
    status, *_ = integrate_dem2d(s.model, x, Dem2dVerletRun(dt, steps, steps, steps, 1.0, 1e300),
                                 dem2d_histories(1, 2, s.monitor), laws, None, None,
                                 mechanisms_of(s.model))
    assert status == 0 and np.abs(x.vel).max() < 1e-4
    assert plastic_total(laws) == pytest.approx(areas, rel=1e-9)
    run = dem.simulate(scene, level)
    h = run.histories
    assert h["energy_dissipated_plastic"][0] == pytest.approx(areas, rel=1e-9)
    if offset == 0.0:
        ref = chain1d.simulate(scene).histories
        assert h["energy_dissipated_plastic"][0] == pytest.approx(
            ref["energy_dissipated_plastic"][0], rel=1e-9)
    e_in = run.meta["impact_energy_J"]
    assert h["energy_dissipated_plastic"][-1] > h["energy_dissipated_plastic"][0]
    assert np.abs(h["energy_error"]).max() < 1e-5 * e_in


def test_the_settled_state_is_cached_per_law():
    """issue 23 item 2: the settle's cache key holds the contacts' law rows: the same scene
    with Hertz and with Thornton past yield settles twice (different states), and the
    Thornton one again comes from the cache with its law state."""
    base = ("guides.rigid=true", "solver.t_end=0.2 ms")
    hertz = build_config(apply_overrides(STRAIGHT, base)).scenes[0]
    thornton = build_config(apply_overrides(STRAIGHT, (*base, *PAST_YIELD))).scenes[0]
    settle.settle_cache_clear()
    got = []
    for scene in (hertz, thornton, thornton):
        s = dem.setup(scene, "dem2d")
        x = dem.initial_state(s)
        laws = chain_laws_state(chain_laws(scene))
        diag = settle.settle(scene, s, x, laws=laws)
        got.append((diag["settle_cached"], x.pos.copy(), None if laws is None else laws.state))
    assert [g[0] for g in got] == [0, 0, 1]
    assert not np.array_equal(got[0][1], got[1][1])
    assert np.array_equal(got[1][1], got[2][1]) and np.array_equal(got[1][2], got[2][2])
    settle.settle_cache_clear()


def test_a_straight_thornton_dimer_is_the_same_on_chain1d_and_dem2d():
    """issue 23 item 2: unequal beads (a dimer) with Thornton: each contact's law row is built
    from its own R*, E* and m* (the assembly), so chain1d and dem2d in rigid guides at one
    dt give the same sensor force within 1e-9 of the peak, and both yield."""
    from tests.test_heterogeneous import DIMER, chain

    s = chain(DIMER, **{"guides.rigid": True, "solver.dt": "5 ns",
                        "contact.normal_law.steel_steel": "thornton",
                        "striker.impact_velocity": 2.0})
    one = chain1d.simulate(s)
    two = dem.simulate(s, "dem2d")
    ref, got = one.histories["sensor_force"], two.histories["sensor_force"]
    peak = ref.max()
    assert peak > 10 * ref[0]
    n = min(got.size, ref.size)
    assert np.abs(got[:n] - ref[:n]).max() < 1e-9 * peak
    for run in (one, two):
        assert run.histories["energy_dissipated_plastic"][-1] > 0.0


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_thornton_on_the_bead_guide_role_yields_and_closes_the_account(level):
    """issue 23 item 2: Thornton on the bead-guide role (PTFE, with its warning): on the
    reduced curved chain the guide contacts alone yield (plastic work > 0 at the end, 0 at
    the start), and the energy account with the plastic channel closes as Hertz's does
    (its largest error within 1e-6 of the impact energy of the Hertz run's)."""
    from tests.scenes import reduced_scene

    hertz = dem.simulate(reduced_scene(level), level)
    scene = reduced_scene(level, contact__normal_law__steel_guide="thornton")
    assert any(w.startswith("contact.normal_law thornton on steel_guide") for w in scene.warnings)
    run = dem.simulate(scene, level)
    h = run.histories
    e_in = run.meta["impact_energy_J"]
    assert h["energy_dissipated_plastic"][0] == 0.0
    assert h["energy_dissipated_plastic"][-1] > 1e-3 * e_in
    assert abs(np.abs(h["energy_error"]).max()
               - np.abs(hertz.histories["energy_error"]).max()) < 1e-6 * e_in


def test_a_straight_chain_never_touches_its_guides_so_a_guide_law_changes_nothing():
    """issue 23 item 2: in straight rigid guides no bead-guide contact closes, so Thornton on
    the bead-guide role gives Hertz's sensor force bit for bit, and no plastic work."""
    base = ("guides.rigid=true", "solver.t_end=0.2 ms")
    hertz = dem.simulate(scene_of(*base), "dem2d").histories
    guide = dem.simulate(scene_of(*base, "contact.normal_law.steel_guide=thornton"),
                         "dem2d").histories
    assert np.array_equal(hertz["sensor_force"], guide["sensor_force"])
    assert not guide["energy_dissipated_plastic"].any()


def test_thornton_with_dopri5_builds_on_every_level():
    """issue 23 item 2: the twin declares DOPRI5 for Thornton on both kernels (its state a
    stage copy committed at acceptance, contact_laws.STAGE_COPY): a straight chain (chain1d)
    and a curved one (dem-fe) with DOPRI5 load with Thornton on either role; the one
    integrator still refused, Takahashi-Imada, is tested in tests/test_normal_laws.py."""
    assert THORNTON_LAW.integrators == {"chain1d": frozenset({"verlet", "dopri5"}),
                                        "dem2d": frozenset({"verlet", "dopri5"}),
                                        "dem3d": frozenset({"verlet"})}  # issue 26 item 4
    for role in ("steel_steel", "steel_guide"):
        overrides = (f"contact.normal_law.{role}=thornton", "solver.integrator=dopri5")
        for raw in (STRAIGHT, {"offsets": [0.0405]}):
            scene = build_config(apply_overrides(raw, overrides)).scenes[0]
            assert scene.contact.law(role) == "thornton"


# issue 23 item 2: Thornton on the 2-D levels' DOPRI5 (core/dem2d_dopri5.py: the law state
# on a scratch along the stages, committed at accepted steps), against Verlet at a small dt
DOPRI5 = ("solver.integrator=dopri5",)


@pytest.fixture(scope="module")
def dopri5_runs():
    return {level: dem.simulate(scene_of(*THORNTON, *DOPRI5, f"solver.model={level}"), level)
            for level in ("dem2d", "dem-fe")}


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_a_straight_thornton_chain_on_dopri5_follows_verlet(runs, dopri5_runs, level):
    """issue 23 item 2: a straight Thornton chain in rigid guides on DOPRI5 (rtol 1e-8) gives
    Verlet's sensor force at dt = 5 ns within 1e-5 of the peak (3.7e-6 measured on dem2d:
    Verlet's own error) and its plastic work within 3e-6 of the impact energy (of ~0.31 of
    it; 8.6e-7 measured), and its energy account with the plastic channel closes within 1e-7
    of the impact energy (2.2e-8 measured)."""
    ref, run = runs[level].histories, dopri5_runs[level]
    h, e_in = run.histories, run.meta["impact_energy_J"]
    got, want = h["sensor_force"], ref["sensor_force"]
    assert got.size == want.size
    assert np.abs(got - want).max() < 1e-5 * want.max()
    plastic = h["energy_dissipated_plastic"]
    assert plastic[0] == 0.0 and plastic[-1] > 0.1 * e_in
    assert abs(plastic[-1] - ref["energy_dissipated_plastic"][-1]) < 3e-6 * e_in
    assert np.abs(h["energy_error"]).max() < 1e-7 * e_in


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_thornton_on_the_bead_guide_role_on_dopri5_follows_verlet(level):
    """issue 23 item 2: on the reduced curved chain with Thornton on the bead-guide role
    (the guide contacts yield: 5.4 % of the impact on dem2d, 1.2 % on dem-fe), DOPRI5 gives
    Verlet's sensor force at dt = 2 ns within 5e-6 of the peak (7.5e-7 / 8.8e-7 measured)
    and its plastic work within 1e-6 of the impact energy (2.4e-7 / 3.6e-8 measured), and
    its energy account with the plastic channel closes within 1e-6 (the contract bound;
    4.5e-8 / 1.7e-8 measured)."""
    from tests.scenes import reduced_scene

    guide = {"contact__normal_law__steel_guide": "thornton"}
    verlet = dem.simulate(reduced_scene(level, solver__dt="2 ns", **guide), level).histories
    run = dem.simulate(reduced_scene(level, "dopri5", **guide), level)
    h, e_in = run.histories, run.meta["impact_energy_J"]
    got, want = h["sensor_force"], verlet["sensor_force"]
    assert got.size == want.size
    assert np.abs(got - want).max() < 5e-6 * want.max()
    plastic = h["energy_dissipated_plastic"]
    assert plastic[0] == 0.0 and plastic[-1] > 1e-2 * e_in
    assert abs(plastic[-1] - verlet["energy_dissipated_plastic"][-1]) < 1e-6 * e_in
    assert np.abs(h["energy_error"]).max() < 1e-6 * e_in


def test_thornton_on_the_sensor_cap_on_dopri5_follows_verlet():
    """issue 23 item 2: the bead-sensor contact on the cap runs the law on DOPRI5 as on
    Verlet (core/dem2d.py: the cap's contact is pair contact N): a straight dem2d chain
    struck at 2.5 m/s, whose cap contact yields (at 0.44 m/s it does not), gives Verlet's
    (dt = 5 ns) transducer signal within 5e-5 of its peak (1.5e-5 measured) and plastic work
    within 3e-6 of the impact energy (of 0.77 of it; 2.7e-7 measured); the account closes
    within 1e-7 (2.6e-9 measured)."""
    from granchain.contact_laws import PARAM_YIELD_OVERLAP
    from granchain.models.base import chain_laws

    cap = (*THORNTON, "striker.impact_velocity=2.5", "sensor.stiffness=1e9",
           "sensor.cap_mass=5.2 g", "solver.model=dem2d")
    verlet = dem.simulate(scene_of(*cap), "dem2d").histories
    scene = scene_of(*cap, *DOPRI5)
    run = dem.simulate(scene, "dem2d")
    h, e_in = run.histories, run.meta["impact_energy_J"]
    _ids, rows = chain_laws(scene)
    assert h["max_overlap"][2] > rows[-1, PARAM_YIELD_OVERLAP]  # the cap's contact yields
    got, want = h["sensor_signal"], verlet["sensor_signal"]
    assert np.abs(got - want).max() < 5e-5 * np.abs(want).max()
    assert abs(h["energy_dissipated_plastic"][-1]
               - verlet["energy_dissipated_plastic"][-1]) < 3e-6 * e_in
    assert np.abs(h["energy_error"]).max() < 1e-7 * e_in


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_thornton_below_yield_on_dopri5_is_hertz_bit_for_bit(level):
    """issue 23 item 2: on the reduced curved chain with Thornton on every role and a yield
    pressure no contact reaches, DOPRI5 through the law path (scratch states along the
    stages, committed at accepted steps, the peak search on its own scratch) takes Hertz's
    steps: every history is Hertz's bit for bit but the stored contact energy, whose formula
    differs by rounding (within 1e-15 of the impact energy), and no plastic work. The settle
    is off: a law scene settles through the law entry (models.settle), which lands Hertz's
    static state to rounding only, and DOPRI5's step control carries that (1.7e-9 of the
    peak on dem-fe)."""
    from tests.scenes import reduced_scene

    hertz = dem.simulate(reduced_scene(level, "dopri5", solver__settle=False), level)
    law = dem.simulate(reduced_scene(level, "dopri5", solver__settle=False,
                                     contact__normal_law="thornton",
                                     contact__yield_pressure="1000 GPa"), level)
    e_in = hertz.meta["impact_energy_J"]
    assert not law.histories["energy_dissipated_plastic"].any()
    for name, want in hertz.histories.items():
        got = law.histories[name]
        if name in ("energy_contact", "energy_error"):
            assert np.abs(got - want).max() < 1e-15 * e_in, name
        else:
            assert np.array_equal(got, want), name
