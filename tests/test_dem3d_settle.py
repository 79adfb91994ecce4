"""The dem3d-fe chain's static equilibrium (models.dem3d_setup.settle, models.settle's Newton
continuation on the 3-D forces; settle_fire, FIRE in granchain/core/dem3d_settle.py, its
check; docs/model.md section 15.9; issue 26 item 2): the settled stack, dem-fe's settle,
the squeezed holder, and the two methods against each other.

The reduced scene (five beads, eight elements a tube, the 14.1 g striker), frictionless: the
settle's potential has no friction (dem-fe's neither)."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.core.dem3d import dem3d_energy, dem3d_forces, dem3d_work
from granchain.core.structs3d import (
    ENERGY3_ENTRIES,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_TUBE_STRAIN,
    LAW3_HERTZ,
)
from granchain.models import chain1d, dem
from granchain.models.dem3d_setup import (
    holder_setup,
    placed_state,
    settle,
    settle_fire,
    tube_lambda,
)
from granchain.models.settle import settle as settle_2d
from tests.scenes import reduced_scene

FRICTIONLESS = {"guides__tubes_per_side": 2, "guides__tube_angle": "45 deg",
                "contact__friction__steel_steel": 0.0, "contact__friction__steel_guide": 0.0}
LIGHT = 14.1e-3
DT = 2.5e-7  # s: the reduced scene's dem-fe step


def _at_rest(setup, state):
    """(work, energies) of dem3d_forces at ``state`` with zero velocities."""
    n, nd = state.pos.shape[0], state.tube_dof.size
    work = dem3d_work(n, setup.model.tube_elems.shape[0], nd)
    zero, zero_d = np.zeros((n, 3)), np.zeros(nd)
    dem3d_forces(setup.model, state.pos, zero, zero, zero, zero, np.inf, 0.0, 0.0,
                 state.tube_dof, zero_d, zero_d, state, 0.0, work)
    energy = np.zeros(ENERGY3_ENTRIES)
    dem3d_energy(setup.model, state, work, np.zeros(4), energy)
    return work, energy


def test_a_straight_chain_in_rigid_tubes_settles_to_chain1ds_stack():
    """issue 26 item 2: five beads in four rigid tubes with 0.5 mm clearance settle on the
    sensor to chain1d's settled heights (its closed-form stack: each contact carries the
    weight above it) to 1e-12 m, on the axis, the sensor carrying the chain's weight to
    1e-8; then the striker's face rests on the top bead at the impact speed."""
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=0.5e-3)
    state = placed_state(s, setup)
    info = settle(s, setup, state)
    heights = chain1d.initial_state(s, chain1d.build_chain(s)).height[1:]
    assert np.abs(state.pos[:, 1] - heights).max() < 1e-12
    assert np.abs(state.pos[:, [0, 2]]).max() == 0.0
    work, _ = _at_rest(setup, state)
    weight = setup.model.beads[:, 0].sum() * s.gravity_along
    assert work.normal_force[-1] == pytest.approx(weight, rel=1e-8)
    assert state.striker[0] == pytest.approx(state.pos[0, 1] + s.beads.radius, abs=1e-15)
    assert state.striker[1] == -s.striker.impact_velocity
    assert info["settle_residual"] < 1e-6


@pytest.mark.parametrize(("angle", "clearance"), [
    ("60 deg", 0.0), ("60 deg", 0.5e-3), ("90 deg", 0.0)], ids=["snug", "loose", "horizontal"])
def test_a_tilted_straight_chain_rests_on_its_lower_tubes(angle, clearance):
    """docs/model.md section 22 (gravity_angle at dem3d-fe): five beads in four rigid tubes,
    tilted (60 deg, snug and with 0.5 mm clearance; 90 deg, horizontal, no precompression:
    the beads touch at zero force, as on dem-fe), settled (the lateral weights ramped with
    the axial ones): each bead rests on the two lower (-x) tubes alone, the upper two open,
    and the sum over its tube contacts of the reactions A delta^(3/2) along their normals
    (the tube's axis to the bead's centre) balances its lateral weight m g sin(angle) to the
    settle's tolerance, 1e-6 bead weights (measured 1.3e-11, 1.9e-8, 1.2e-11 of m g sin);
    the settled state is a minimum of the energy (settle_negative_modes 0) but for the
    horizontal chain's one free direction along it (1; 0 under a held force:
    ::test_a_horizontal_straight_chain_under_a_held_force_is_a_minimum);
    nothing leaves the plane (the holder is symmetric about z = 0): the reactions' z parts
    cancel (7.9e-10 of m g sin at most) and every centre is at |z| < 1e-12 R (1.4e-15 m at
    most); the loose chain crossed its gap (x = -0.72 mm); the sensor carries N m g
    cos(angle) (1e-8 rel, measured 1.7e-9 and 9.4e-11; at 90 deg exactly 0)."""
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, gravity_angle=angle,
                      striker__impact_velocity=0.3, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=clearance)
    state = placed_state(s, setup)
    info = settle(s, setup, state)
    work, _ = _at_rest(setup, state)
    # a minimum of the energy, but horizontal: its beads touch at zero force, so nothing
    # holds the chain's position along it (one non-positive mode, as dem-fe's, section 22)
    assert info["settle_negative_modes"] == (1 if angle == "90 deg" else 0)
    m = setup.model.beads[:, 0]
    tubes = setup.holder.tubes
    lower = np.array([line.nodes[0, 0] < 0.0 for line in tubes])
    assert lower.sum() == 2
    delta = work.tube_delta.reshape(s.beads.count, len(tubes))
    assert (delta[:, lower] > 0.0).all() and (delta[:, ~lower] < 0.0).all()
    reaction = np.zeros((s.beads.count, 2))
    for i, row in enumerate(delta):
        for t, line in enumerate(tubes):
            if row[t] > 0.0:
                normal = state.pos[i, [0, 2]] - line.nodes[0, [0, 2]]
                reaction[i] += (setup.model.tube_pairs[i * len(tubes) + t, LAW3_HERTZ]
                                * row[t] ** 1.5 * normal / np.linalg.norm(normal))
    lateral = m * s.gravity_lateral
    assert np.abs(reaction[:, 0] - lateral).max() < 1e-6 * m.max() * s.gravity
    assert np.abs(reaction[:, 1]).max() < 1e-6 * m.max() * s.gravity
    assert np.abs(state.pos[:, 2]).max() < 1e-12 * s.beads.radius
    assert (state.pos[:, 0] < -clearance).all()  # across the gap, onto the lower tubes
    along = m.sum() * s.gravity_along
    if along > 0.0:
        assert work.normal_force[-1] == pytest.approx(along, rel=1e-8)
    else:
        assert work.normal_force[-1] == 0.0


def test_a_horizontal_straight_chain_under_a_held_force_is_a_minimum():
    """docs/model.md section 12, settle_negative_modes at dem3d-fe: the horizontal straight
    chain of the test above with 2 N held along it (striker.precompression) is held along
    the chain too: its settled state's Hessian has no non-positive mode (0, as dem-fe's
    precompressed horizontal chain)."""
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, gravity_angle="90 deg",
                      striker__impact_velocity=0.3, striker__precompression="2 N",
                      **FRICTIONLESS)
    setup = holder_setup(s, rigid=True)
    assert settle(s, setup, placed_state(s, setup))["settle_negative_modes"] == 0


def test_the_in_plane_holder_settles_where_dem_fe_settles():
    """issue 26 item 2: the curved chain (Δ = 4 mm) with the tubes held in their planes,
    frictionless, settles where dem-fe's settle does: every bead centre within 1e-9 m
    (measured 2.5e-10 m, both at their tolerances), in the plane to round-off."""
    s = reduced_scene("dem-fe", mass=LIGHT, **FRICTIONLESS)
    s = reduced_scene("dem-fe", mass=LIGHT, contact__sphere_cylinder_lambda=tube_lambda(s),
                      **FRICTIONLESS)
    flat = dem.setup(s, "dem-fe")
    x = dem.initial_state(flat)
    settle_2d(s, flat, x)
    setup = holder_setup(s, in_plane=True)
    state = placed_state(s, setup)
    settle(s, setup, state)
    assert np.abs(state.pos[:, :2] - x.pos).max() < 1e-9
    assert np.abs(x.pos - setup.holder.beads[:, :2]).max() > 1e-6  # it did settle
    assert np.abs(state.pos[:, 2]).max() < 1e-15  # the finite differences' round-off


def test_an_interference_squeezes_every_bead_and_the_tubes_give():
    """issue 26 item 2: tubes set 5 um into the beads (clearance -5 um) squeeze a straight
    chain. Rigid tubes: every bead on the axis, each of its four contacts 5 um deep (1e-12),
    the sensor carrying the chain's weight (1e-8: the tubes push sideways). Elastic tubes: they bend
    outwards, every contact stays closed and shallower, the beads stay on the axis
    (round-off), the bent tubes' tilted surfaces carry 5.3e-5 of the weight, and the
    potential is lower than with rigid tubes (FIRE minimises it)."""
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, **FRICTIONLESS)
    interference = 5e-6
    potentials = []
    for rigid in (True, False):
        setup = holder_setup(s, rigid=rigid, clearance=-interference)
        state = placed_state(s, setup)
        settle(s, setup, state)
        work, energy = _at_rest(setup, state)
        potentials.append(energy[ENERGY3_HERTZ] + energy[ENERGY3_TUBE_STRAIN]
                          + energy[ENERGY3_GRAVITY])
        weight = setup.model.beads[:, 0].sum() * s.gravity_along
        if rigid:
            assert work.normal_force[-1] == pytest.approx(weight, rel=1e-8)
            np.testing.assert_allclose(work.tube_delta, interference, rtol=0, atol=1e-12)
            assert np.abs(state.pos[:, [0, 2]]).max() < 1e-15
        else:
            assert (work.tube_delta > 0.1 * interference).all()
            assert (work.tube_delta < 0.99 * interference).all()
            assert np.abs(state.pos[:, [0, 2]]).max() < 1e-15
            assert energy[ENERGY3_TUBE_STRAIN] > 0.0
            # the bent tubes' surfaces tilt: they carry a little of the weight (5.3e-5)
            assert 0.0 < 1.0 - work.normal_force[-1] / weight < 1e-4
    assert potentials[1] < potentials[0]


@pytest.mark.parametrize("angle", ["0 deg", "60 deg"])
@pytest.mark.parametrize("case", ["squeezed", "in_plane"])
def test_newton_and_fire_find_the_same_equilibrium(case, angle):
    """issue 26 item 2: two methods, one minimum: the Newton continuation (coloured
    finite-difference Hessian) and FIRE (damped dynamics on the forces alone) settle the
    squeezed straight chain (elastic tubes, 5 um interference) and the curved in-plane
    holder to the same bead centres and tube DOF (measured 5e-16 and 6e-14 m; 1e-12
    asserted); so they do tilted 60 deg (docs/model.md section 22: the lateral weights
    ramped in Newton's continuation, on from the start in FIRE's dynamics; measured 7.9e-14
    and 5.7e-14 m, the tube DOF 2.6e-12)."""
    if case == "squeezed":
        s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, gravity_angle=angle,
                          **FRICTIONLESS)
        setups = [holder_setup(s, clearance=-5e-6) for _ in range(2)]
    else:
        s = reduced_scene("dem-fe", mass=LIGHT, gravity_angle=angle, **FRICTIONLESS)
        setups = [holder_setup(s, in_plane=True) for _ in range(2)]
    newton, fire = (placed_state(s, setup) for setup in setups)
    settle(s, setups[0], newton)
    settle_fire(s, setups[1], fire, DT, tolerance=1e-8)
    assert np.abs(newton.pos - fire.pos).max() < 1e-12
    assert np.abs(newton.tube_dof - fire.tube_dof).max() < 1e-9  # rotations included


def test_a_settle_without_gravity_or_convergence_is_refused_in_one_line():
    """issue 26 item 2: no gravity and no held force, nothing to settle under; FIRE out of
    steps: one line naming the out-of-balance force left."""
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, gravity=0.0,
                      striker__impact_velocity=0.443, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=0.5e-3)
    for method in (lambda st: settle(s, setup, st), lambda st: settle_fire(s, setup, st, DT)):
        with pytest.raises(ValueError, match=r"^dem3d settle: expected gravity \(along or "
                                             r"across the chain\) or a precompression "
                                             r"\(striker\.precompression\)$"):
            method(placed_state(s, setup))
    s = reduced_scene("dem-fe", offset=0.0, mass=LIGHT, **FRICTIONLESS)
    setup = holder_setup(s, rigid=True, clearance=0.5e-3)
    with pytest.raises(ValueError, match=r"^dem3d settle: FIRE left an out-of-balance force "
                                         r"of \S+ bead weights after 10 steps, expected "
                                         r"below 1e-09$"):
        settle_fire(s, setup, placed_state(s, setup), DT, max_steps=10)


def test_a_horizontal_curved_chain_settles_under_a_held_force_and_fails_without_naming_it():
    """A curved chain lying horizontal (gravity_angle 90 deg) has no load along it: its beads
    rest on the lower tubes and nothing holds the chain in its curve, so the 3-D settle
    finds no equilibrium (Newton leaves 1.3e-3 bead weights) and its one line names the way
    out, striker.precompression; with 2 N held it settles (4e-10 bead weights, 21
    iterations), and the sensor carries the held force plus at most the weights' components
    along the chain: |F_N - F0| <= sum_i m g |sin phi_i|, phi_i the chain's slope at bead i
    (measured 3.1e-5 N against the bound's 0.16 N)."""
    s = reduced_scene("dem3d-fe", gravity_angle="90 deg", striker__impact_velocity=0.3)
    setup = holder_setup(s)
    with pytest.raises(ValueError) as caught:
        settle(s, setup, placed_state(s, setup))
    assert str(caught.value).startswith("dem3d settle: no static equilibrium found")
    assert str(caught.value).endswith(
        "; a curved chain with no load along it (horizontal, no striker.precompression) has "
        "nothing holding it in its curve: set striker.precompression, or solver.settle: false")
    held = reduced_scene("dem3d-fe", gravity_angle="90 deg", striker__impact_velocity=0.3,
                         striker__precompression="2 N")
    setup = holder_setup(held)
    state = placed_state(held, setup)
    assert settle(held, setup, state)["settle_residual"] < 1e-6
    work, _ = _at_rest(setup, state)
    chain = np.diff(state.pos[:, :2], axis=0)
    slope = np.abs(chain[:, 0]) / np.linalg.norm(chain, axis=1)
    m = setup.model.beads[:, 0]
    bound = (m[1:] * held.gravity * slope).sum() + m[0] * held.gravity * slope[0]
    assert abs(work.normal_force[-1] - 2.0) <= bound
    assert bound < 0.5  # the weights' axial share is small beside the held force
