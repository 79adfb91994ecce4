"""A scene's four-tube holder as the dem3d-fe kernel's arrays (granchain/models/dem3d_setup.py;
docs/model.md section 15.8; issue 26 item 1): the reduction to dem-fe's bending-plane holder.

The reduced curved scene (five beads, Δ = 4 mm, 8 elements a tube, 0.6 ms, unsettled: the
3-D settle is not built), the 14.1 g striker (a clean wave: the reduced scene's default
56.5 g rattles the chain, which amplifies round-off by ten every 50 µs)."""

from __future__ import annotations

import functools
import math
import re

import numpy as np
import pytest

from granchain.assembly import assemble, effective_modulus
from granchain.core.dem3d import integrate_dem3d
from granchain.core.status import STATUS_OK
from granchain.core.structs3d import LAW3_HERTZ, Dem3dRun, dem3d_histories
from granchain.core.tube_contact import straight_tube_hertz
from granchain.models import dem
from granchain.models.dem3d_setup import holder_setup, placed_state, tube_lambda
from granchain.scene import impact_energy
from tests.scenes import FRICTIONLESS, LIGHT, reduced_scene

HOLDER = {"guides__tubes_per_side": 2, "guides__tube_angle": "45 deg", "solver__settle": False}


def _scene(**overrides):
    s = reduced_scene("dem-fe", mass=LIGHT, **HOLDER, **overrides)
    # dem-fe with the 3-D holder's contact: lambda = R_eq / R of the exact ellipse
    return reduced_scene("dem-fe", mass=LIGHT, contact__sphere_cylinder_lambda=tube_lambda(s),
                         **HOLDER, **overrides)


@functools.cache
def _misses(friction: bool) -> tuple[float, float]:
    """max |F_3d - F_dem-fe| / peak over the run, the tubes held in their planes and free."""
    s = _scene() if friction else _scene(**FRICTIONLESS)
    ref = dem.simulate(s, "dem-fe")
    t, force = ref.histories["t"], ref.histories["sensor_force"]
    every = int(round((t[1] - t[0]) / ref.dt))
    misses = []
    for in_plane in (True, False):
        setup = holder_setup(s, in_plane=in_plane)
        out = dem3d_histories(t.size, t.size, s.beads.count)
        status, _, rows, _ = integrate_dem3d(
            setup.model, placed_state(s, setup),
            Dem3dRun(ref.dt, every * (t.size - 1), every, every, impact_energy(s), 1e-3,
                     0, 1), out)
        assert (status, rows) == (STATUS_OK, t.size)
        assert np.allclose(out.time, t, rtol=1e-12, atol=1e-18)
        assert np.abs(out.bead_position[:, :, 2]).max() == 0.0  # symmetric: in the plane
        misses.append(float(np.abs(out.contact_force[:, -1] - force).max() / force.max()))
    return misses[0], misses[1]


def test_the_in_plane_holder_without_friction_is_dem_fe_to_the_projections_second_order():
    """issue 26 item 1: the 3-D holder with every tube held in its plane (no out-of-plane
    bending or twist) is dem-fe's two tubes per side at 45 deg: the same sensor force to
    the reduction's second-order geometry (each tube's overlap a cos(theta) - a^2
    sin^2(theta) / 2(R + R_G); docs/model.md section 15), 1e-7 of the peak (measured
    2.2e-8). Free to bend out of the plane, the pair spreads (the wedge compliance dem-fe
    leaves out): 4.1e-7, 19 times more."""
    in_plane, free = _misses(friction=False)
    assert in_plane < 1e-7
    assert free > 5.0 * in_plane


def test_friction_in_the_wedge_is_what_dem_fe_leaves_out():
    """issue 26 item 1: a bead moving into a +-45 deg tube pair slides round each tube by
    sin(theta) of its approach, so with friction on (the paper's mu 0.04 on the guides)
    each tube's tangential spring and cap resist the approach; dem-fe's reduction takes
    that motion as normal only (docs/model.md section 15, "Tangential law"). The 3-D
    holder's sensor force differs by 5.5e-6 of the peak (in-plane and free alike), about
    250 times the frictionless reduction's."""
    in_plane, free = _misses(friction=True)
    frictionless = _misses(friction=False)[0]
    assert in_plane > 50.0 * frictionless
    assert free == pytest.approx(in_plane, rel=0.2)


def test_the_tube_law_is_one_tubes_with_the_exact_equivalent_radius():
    """issue 26 item 1: every bead-tube row is one tube's law (not dem-fe's projection):
    Hertz (4/3) sqrt(R_eq) E* with R_eq the elliptical contact's (core.tube_contact.
    straight_tube_hertz) to 1e-12, and its projection n cos^(5/2) theta is dem-fe's
    in-plane row at lambda = R_eq / R."""
    s = _scene()
    setup = holder_setup(s)
    r, rg = s.beads.radius, s.guides.radius
    e_star = effective_modulus(s.beads.material, s.guides.material)
    assert setup.model.tube_pairs.shape[0] == s.beads.count * 4
    np.testing.assert_allclose(setup.model.tube_pairs[:, LAW3_HERTZ],
                               straight_tube_hertz(r, rg, e_star), rtol=1e-12)
    x = assemble(s)
    projected = 2 * math.cos(math.radians(45.0)) ** 2.5 * setup.model.tube_pairs[0, LAW3_HERTZ]
    assert x.params[x.guide][0, 0] == pytest.approx(projected, rel=1e-12)
    assert setup.tube_lambda == pytest.approx(0.6546, abs=1e-4)  # model.md 15.1


@pytest.mark.parametrize(("override", "expected"), [
    ({"guides__tubes_per_side": 1, "guides__tube_angle": 0.0},
     "guides.tubes_per_side: expected 2 (the four tubes at the corners of a square with "
     "guides.tube_angle: 45 deg) on dem3d-fe (one tube a side in the bending plane holds no "
     "bead out of it: a bead moved along z only opens its contacts), got 1"),
])
def test_what_the_holder_does_not_model_yet_is_refused_in_one_line(override, expected):
    """issue 26 item 1: the set-up names what it does not model yet (models.dem3d_scope, the
    laws' twins)."""
    s = reduced_scene("dem-fe", mass=LIGHT, **{**HOLDER, **override})
    with pytest.raises(ValueError, match="^" + re.escape("dem3d setup: " + expected) + "$"):
        holder_setup(s)


def test_a_consistent_holder_carries_its_tubes_mass_as_one_banded_factor():
    """issue 26 item 1: guides.mass_matrix: consistent at dem3d-fe (refused before): the
    model's factor (core.mass3d, 12 x n_dof: the tubes are separate blocks, each numbered
    node by node) is the four consistent tubes' block-diagonal M on the DOF that move (L L^T
    to 1e-12), the top sliders' massless slips decoupled after them, the diagonal M's (zero
    where nothing moves); the top slider's stick spring is bounded on the mass its DOF alone
    carries, 1 / (M^-1)_aa, exactly the dense sqrt(k_s (M_ff^-1)_aa) (M_aa would give a
    lower frequency); lumped, the model's factor is empty (0, 0), the kernel's diagonal path."""
    from scipy import sparse

    from granchain.core.beam import held_mass
    from granchain.core.top_plate import TS_SLIDER0, TS_STIFFNESS, stick_bound

    slide = {"guides__top_slide_force": "5 N"}
    s = holder_setup(_scene(guides__mass_matrix="consistent", **slide))
    m = s.model
    nd = m.inverse_mass.size
    assert all(not t.lumped for t in s.tubes) and m.mass_cholesky.shape == (12, nd)
    moving = m.inverse_mass > 0.0
    full = sparse.block_diag([t.mass for t in s.tubes]).toarray()
    tubes = full.shape[0]
    assert nd == tubes + 4 and not moving[tubes:].any()  # the four slips
    n = nd
    lower = np.zeros((n, n))
    for i in range(12):
        lower[np.arange(i, n), np.arange(n - i)] = m.mass_cholesky[i, :n - i]
    mine = lower @ lower.T
    want = np.eye(n)
    idx = np.flatnonzero(moving)
    want[np.ix_(idx, idx)] = full[np.ix_(idx, idx)]
    assert np.abs(mine - want).max() <= 1e-12 * np.abs(full).max()
    np.testing.assert_array_equal(m.mass_diagonal[idx], np.diag(full)[idx])
    assert not m.mass_diagonal[~moving].any()
    table = m.top_slider
    top = int(table[TS_SLIDER0])
    k = int(np.searchsorted(idx, top))
    exact = math.sqrt(table[TS_STIFFNESS] * np.linalg.inv(full[np.ix_(idx, idx)])[k, k])
    bound = stick_bound(table, held_mass(m.mass_diagonal, m.mass_cholesky, [top]))
    assert bound == pytest.approx(exact, rel=1e-10)
    assert stick_bound(table, m.mass_diagonal) < bound
    assert holder_setup(_scene(**slide)).model.mass_cholesky.shape == (0, 0)
