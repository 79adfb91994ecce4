"""The dem3d-fe settle in a loose holder (guides.clearance > 0: the beads smaller than the gap
between the tubes; models.dem3d_setup.settle, docs/model.md section 15.9; issue 26 item 2).

From the placed chain no bead touches a tube, and a curved chain of beads on normal contacts
alone is a mechanism (its compression a negative lateral stiffness), so the gravity ramp's
Newton wandered; the settle now puts gravity on in the snug holder (the gap closed) and then
opens the gap in steps (``_Opening``). The reduced scene (five beads, eight elements a
tube), frictionless: the settle's potential has no friction."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.core.dem3d import dem3d_forces, dem3d_work
from granchain.core.structs3d import LAW3_HERTZ
from granchain.models import chain1d, dem3d_setup
from granchain.models.dem3d_setup import (
    _Static3d,
    holder_setup,
    loose_gap,
    placed_state,
    settle,
)
from granchain.models.settle import (
    RAMP_ITERATIONS,
    RAMP_STEPS,
    STATIC_TOLERANCE,
    load_continuation,
    settle_cache_clear,
)
from tests.scenes import FRICTIONLESS, LIGHT, reduced_scene

GAP = 30e-6  # m: the radial gap between a bead and each tube


def _forces(model, state):
    """(bead forces, tube nodal forces, work) of dem3d_forces at ``state`` at rest."""
    n, nd = state.pos.shape[0], state.tube_dof.size
    work = dem3d_work(n, model.tube_elems.shape[0], nd)
    zero, zero_d = np.zeros((n, 3)), np.zeros(nd)
    dem3d_forces(model, state.pos, zero, zero, zero, zero, np.inf, 0.0, 0.0, state.tube_dof,
                 zero_d, zero_d, state, 0.0, work)
    return work.bead_force.copy(), work.tube_force.copy(), work


def test_a_loose_straight_chain_in_rigid_tubes_settles_to_chain1ds_stack():
    """issue 26 item 2: five beads in four rigid tubes 30 um loose settle on the sensor to
    chain1d's heights to 1e-12 m, on the axis (where gravity and the contacts put them: no
    lateral force), every bead the gap away from every tube, the sensor carrying the chain's
    weight to 1e-8."""
    s = reduced_scene("dem3d-fe", offset=0.0, mass=LIGHT, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=GAP)
    assert loose_gap(setup) == pytest.approx(GAP, rel=1e-9)
    state = placed_state(s, setup)
    info = settle(s, setup, state)
    heights = chain1d.initial_state(s, chain1d.build_chain(s)).height[1:]
    assert np.abs(state.pos[:, 1] - heights).max() < 1e-12
    assert np.abs(state.pos[:, [0, 2]]).max() < 1e-15
    _, _, work = _forces(setup.model, state)
    assert np.abs(work.tube_delta + GAP).max() < 1e-12  # all open by the gap
    weight = setup.model.beads[:, 0].sum() * s.gravity_along
    assert work.normal_force[-1] == pytest.approx(weight, rel=1e-8)
    assert info["settle_residual"] < STATIC_TOLERANCE


@pytest.mark.parametrize("out_of_plane", ["free", "fixed"])
def test_a_loose_curved_chain_settles_in_balance_where_the_gravity_ramp_does(out_of_plane):
    """issue 26 item 2: the curved chain (4 mm) 30 um loose in elastic tubes (free, and held in
    their planes): every bead's net force and every tube's nodal force below the settle's
    tolerance (1e-6 bead weights); the sensor carries the weight the chain does not hand to
    the tubes (the tubes' contact forces on the beads, computed apart, plus the sensor's
    balance the chain's weight to 1e-6 of it; the tubes' part is not small: free, they press
the chain down by 0.6 % of its weight, the sensor reading more than the weight); every bead
    rests on a tube; and where the old path (gravity ramped in the loose holder) converges,
    as here, both find the same equilibrium (measured 1.2e-12 m, 1e-10 asserted)."""
    s = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane=out_of_plane,
                      **FRICTIONLESS)
    setup = holder_setup(s, in_plane=out_of_plane == "fixed", clearance=GAP)
    state = placed_state(s, setup)
    settle(s, setup, state)
    m = setup.model
    weights = m.beads[:, 0] * s.gravity_along
    bead_force, tube_force, work = _forces(m, state)
    free = m.inverse_mass > 0.0
    assert np.abs(bead_force).max() < STATIC_TOLERANCE * weights.max()
    assert np.abs(tube_force[free]).max() < STATIC_TOLERANCE * weights.max()
    sensor = work.normal_force[-1]
    touching = (work.tube_delta.reshape(state.pos.shape[0], -1) > 0.0).any(axis=1)
    assert touching.all()
    untubed = m._replace(tube_pairs=m.tube_pairs * 0.0)  # the same state, no tube contact
    without, _, _ = _forces(untubed, state)
    by_tubes = (bead_force - without).sum(axis=0)  # the tubes' contact forces on the beads
    assert sensor + by_tubes[1] == pytest.approx(weights.sum(), rel=1e-6)
    assert abs(by_tubes[0]) < 1e-6 * weights.sum()  # the sensor face takes no lateral load
    assert abs(by_tubes[2]) < 1e-6 * weights.sum()
    assert abs(by_tubes[1]) > 1e-3 * weights.sum()  # not trivial: the tubes carry a part

    old = placed_state(s, setup)  # the gravity ramp in the loose holder, which converges here
    p = _Static3d(s, setup, old)
    placed, n = p.z(), p.n
    above = np.cumsum(m.beads[:, 0])

    def guess(frac: float) -> np.ndarray:
        z = placed.copy()
        below = (above * (frac * s.gravity_along) / m.pairs[1:, LAW3_HERTZ]) ** (2 / 3)
        z[1:3 * n:3] -= np.cumsum(below[::-1])[::-1]
        return z

    z, _, _, _, collapse = load_continuation(p, guess, 1.0 / RAMP_STEPS, RAMP_ITERATIONS,
                                             float(m.beads[:, 2].max()))
    assert collapse is None
    assert np.abs(z[:3 * n].reshape(n, 3) - state.pos).max() < 1e-10


def test_the_loose_settle_is_deterministic():
    """issue 26 item 2: the loose curved chain settled twice from scratch (the cache
    cleared): the same bits (bead centres and tube DOF)."""
    s = reduced_scene("dem3d-fe", mass=LIGHT, **FRICTIONLESS)
    out = []
    for _ in range(2):
        settle_cache_clear()
        setup = holder_setup(s, clearance=GAP)
        state = placed_state(s, setup)
        info = settle(s, setup, state)
        assert info["settle_cached"] == 0
        out.append((state.pos.copy(), state.tube_dof.copy()))
    assert np.array_equal(out[0][0], out[1][0])
    assert np.array_equal(out[0][1], out[1][1])


def test_a_loose_settle_that_cannot_open_the_gap_says_where_in_one_line(monkeypatch):
    """issue 26 item 2: where the continuation cannot open the clearance (here made to fail
    at a quarter of it), the settle's one line names the clearance and how far it opened."""
    real = dem3d_setup.load_continuation
    calls = []

    def failing(p, guess, first, max_iter, radius):
        calls.append(first)
        out = real(p, guess, first, max_iter, radius)
        return out if len(calls) == 1 else (out[0], 1.0, 3, 1, (0.25, "failed"))

    monkeypatch.setattr(dem3d_setup, "load_continuation", failing)
    s = reduced_scene("dem3d-fe", offset=0.0, mass=LIGHT, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=GAP)
    settle_cache_clear()  # the straight test's settle is cached; this failure would be
    try:
        with pytest.raises(ValueError, match=r"^dem3d settle: no static equilibrium found "
                                             r"opening the 30 um clearance, at 7\.5 um "
                                             r"\(residual \S+ bead weights after \d+ Newton "
                                             r"iterations\); set solver\.settle: false to "
                                             r"start from the placed chain$"):
            settle(s, setup, placed_state(s, setup))
    finally:
        settle_cache_clear()
    assert calls == [1.0 / RAMP_STEPS, 1.0 / dem3d_setup.LOOSE_STEPS]
