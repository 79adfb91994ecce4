"""Static settle under gravity on soft guides (models.settle: Newton continuation).

The curved chain (offset 40.5 mm) in FE guides: the paper's PTFE (0.46 GPa) and softer
guides down to just above the fold at ~147 MPa (docs/model.md, "Settling under gravity")
settle to a stable static state that does not depend on how finely gravity is ramped;
below the fold settle fails cleanly, saying why. The settled state is cached per process
on what it depends on, not on the striker.
"""

import numpy as np
import pytest

from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.structs import FLAG_FRICTION, Dem2dVerletRun, dem2d_histories
from granchain.models import dem, settle
from granchain.models.base import SimulationError
from tests.conftest import make_scene


def _scene(modulus="460 MPa", mass=0.0282, **overrides):
    return make_scene({"solver.t_end": "3 ms", "materials.ptfe.youngs_modulus": modulus,
                       **overrides}, mass=mass, offset=0.0405)


def _settled(modulus="460 MPa", scene=None):
    scene = scene or _scene(modulus)
    s = dem.setup(scene, "dem-fe")
    x = dem.initial_state(s)
    diag = settle.settle(scene, s, x)
    return scene, s, x, diag


def _drift(scene, s, x, t=2e-3):
    """Max bead speed over a short run from the settled state (friction on, striker away)."""
    x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)
    dt = dem.stable_dt(scene, s)
    n = int(t / dt)
    status, *_ = integrate_dem2d(s.model, x, Dem2dVerletRun(dt, n, n, n, 1.0, 1e300),
                                 dem2d_histories(1, 2, s.monitor), None, None, None,
                                 mechanisms_of(s.model))
    assert status == 0
    return float(np.abs(x.vel).max())


@pytest.mark.parametrize("modulus", ["460 MPa", "250 MPa", "150 MPa"])
def test_soft_guides_settle_to_a_static_state(modulus):
    scene, s, x, diag = _settled(modulus)
    assert diag["settle_residual"] < settle.STATIC_ACCEPT
    assert diag["settle_negative_modes"] == 0  # a minimum of the energy, not a saddle
    start = x.pos.copy()
    assert _drift(scene, s, x) < 1e-4  # m/s: the beads stay put
    assert np.abs(x.pos - start).max() < 1e-7


def test_paper_guides_keep_their_static_state():
    # The quasi-static state: beads 0-5 on the inner guide, 6-20 on the outer one. The
    # damped relaxation with 8 coarse load steps (before the Newton continuation) threw
    # bead 6 over to the inner guide (1.5317 mm, 1.554 mm: another, neighbouring minimum);
    # the same relaxation with 32 load steps each relaxed to 1e-3 weights gives this state.
    scene, s, x, diag = _settled("460 MPa")
    assert diag["settle_residual"] < settle.static_accept(scene.beads.count)
    assert diag["settle_negative_modes"] == 0  # a minimum of the energy, not a saddle
    assert np.abs(x.guide_dof[1::3]).max() == pytest.approx(1.4939e-3, rel=2e-3)
    shift = (x.pos - s.geometry.beads)[:, 0]
    assert shift.max() == pytest.approx(1.5158e-3, rel=5e-3)
    assert shift[5] < 0 < shift[6]


def test_the_state_does_not_depend_on_the_ramp(monkeypatch):
    # quasi-static loading: halving every load step changes the settled state by rounding
    # only (the coarse damped relaxation this replaces did not pass this test)
    settle.settle_cache_clear()
    scene, _, coarse, coarse_diag = _settled("250 MPa")
    monkeypatch.setattr(settle, "RAMP_STEPS", 2 * settle.RAMP_STEPS)
    settle.settle_cache_clear()
    _, _, fine, fine_diag = _settled("250 MPa")
    for diag in (coarse_diag, fine_diag):
        assert diag["settle_residual"] < settle.static_accept(scene.beads.count)
        assert diag["settle_negative_modes"] == 0
    settle.settle_cache_clear()
    assert np.abs(fine.pos - coarse.pos).max() < 1e-9
    assert np.abs(fine.guide_dof - coarse.guide_dof).max() < 1e-9


@pytest.mark.parametrize("modulus", ["140 MPa", "46 MPa"])
def test_below_the_fold_settle_fails_cleanly(modulus):
    with pytest.raises(SimulationError, match="buckles sideways") as err:
        _settled(modulus)
    msg = str(err.value)
    assert "\n" not in msg and "solver.settle: false" in msg and "stiffer guides" in msg


def test_coloured_hessian_is_the_finite_difference_hessian():
    # Curtis-Powell-Reid colouring: ~20 force evaluations instead of one per unknown
    # (280), and the same matrix as perturbing every unknown on its own
    _scene, s, x, _diag = _settled("460 MPa")
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    p = settle._Static(_scene, s, x, flags)
    z = p.z()
    r = p.force(z)
    hess, colours = p.hessian(z, r)
    dense = np.empty((z.size, z.size))
    for j in range(z.size):
        zj = z.copy()
        zj[j] += p.step[j]
        dense[:, j] = -(p.force(zj) - r) / p.step[j]
    dense = 0.5 * (dense + dense.T)
    assert colours < z.size / 10
    assert np.abs(hess.toarray() - dense).max() < 1e-8 * np.abs(dense).max()


def test_colours_do_not_grow_with_the_chain():
    counts = []
    for n in (21, 63):
        scene = make_scene({"beads.count": n, "guides.elements": 2 * n - 2}, mass=0.0282,
                           offset=0.0405)
        s = dem.setup(scene, "dem-fe")
        x = dem.initial_state(s)
        flags = s.model.flags.copy()
        flags[FLAG_FRICTION] = 0
        p = settle._Static(scene, s, x, flags)
        counts.append(p.hessian(p.z(), p.force(p.z()))[1])
    assert counts[1] <= counts[0] + 2


def _state(x):
    return x.pos, x.guide_dof, x.guide_element, x.guide_search


def test_the_settled_state_is_cached_without_the_striker():
    settle.settle_cache_clear()
    _, _, first, diag = _settled(scene=_scene(mass=0.0282))
    assert diag["settle_cached"] == 0
    # another striker (mass, drop height): the same settled state, from the cache
    _, _, again, diag = _settled(scene=_scene(mass=0.678, **{"striker.drop_height": "1 m"}))
    assert diag["settle_cached"] == 1
    assert all(np.array_equal(a, b) for a, b in zip(_state(first), _state(again), strict=True))
    # softer guides: not the cached state
    _, _, soft, diag = _settled("250 MPa")
    assert diag["settle_cached"] == 0
    assert np.abs(soft.guide_dof - first.guide_dof).max() > 1e-4
    settle.settle_cache_clear()


def test_damping_and_friction_do_not_change_the_settled_state():
    # why the cache key leaves them out: the static solve has zero velocities (no Tsuji
    # damping) and no friction
    states = []
    for overrides in ({}, {"contact.alpha_n": 0.0, "contact.friction.steel_steel": 0.0,
                           "contact.friction.steel_guide": 0.0}):
        settle.settle_cache_clear()
        states.append(_state(_settled(scene=_scene(**overrides))[2]))
    settle.settle_cache_clear()
    assert all(np.array_equal(a, b) for a, b in zip(*states, strict=True))


def test_a_failed_settle_is_cached_too():
    settle.settle_cache_clear()
    for _ in range(2):
        with pytest.raises(SimulationError, match="buckles sideways"):
            _settled(scene=_scene("46 MPa"))
    assert len(settle._SETTLED) == 1
    settle.settle_cache_clear()
