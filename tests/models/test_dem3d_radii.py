"""Per-bead radii at dem3d-fe (beads.radius a list; issue 26 item 4; docs/model.md section
15.11): each bead's tube law has its own exact equivalent radius (R_eq / R depends on R:
models.dem3d_setup.tube_lambda, one lambda per bead, assembly.sphere_lambda); a straight chain
of mixed radii in four rigid tubes is chain1d's, in the plane it is dem-fe's with the same
per-bead lambdas; a curved chain of mixed radii settles from the rigid beads' rest state in
the holder's own gaps (models.dem3d_setup._rest_start; docs/model.md section 15.9), under
gravity or a held force, to the equilibrium FIRE finds from the placed chain, and a foot
that folds or a bead narrow enough to leave the holder is refused in one line."""

from __future__ import annotations

import dataclasses
import functools
import re

import numpy as np
import pytest

from granchain.assembly import assemble
from granchain.core import elliptic_hertz as eh
from granchain.core.structs3d import LAW3_HERTZ
from granchain.geometry import _across
from granchain.geometry3d import plane_gaps
from granchain.models import dem3d_setup
from granchain.models.base import simulate
from granchain.models.dem3d_setup import (
    _Static3d,
    holder_setup,
    placed_state,
    settle,
    settle_fire,
    tube_lambda,
)
from granchain.models.settle import settle_cache_clear
from granchain.scene import level_for
from tests.core.test_elliptic_hertz import _johnson_by_quadrature
from tests.scenes import FRICTIONLESS, LIGHT, make_scene, reduced_scene, refusal

# a dimer-like chain: the paper's bead and a smaller one, alternating (tests/test_heterogeneous.py)
R_BIG, R_SMALL = 9.53e-3, 6.35e-3
DIMER = {"beads__radius": {"repeat": ["9.53 mm", "6.35 mm"]}}


@functools.cache
def _straight_pair(settle: bool) -> tuple:
    """dem3d-fe (four rigid tubes, free out of the plane) and chain1d on the same straight
    reduced dimer chain, at the same dt (their auto dt differ)."""
    keys = {**DIMER, "solver__dt": "50 ns", "solver__settle": settle}
    solid = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True, **keys)
    line = reduced_scene("chain1d", **keys)
    return solid, simulate(solid), simulate(line)


@pytest.mark.parametrize(("settle", "bound"), [(False, 1e-11), (True, 3e-10)])
def test_a_straight_chain_of_mixed_radii_in_rigid_tubes_is_chain1d(settle, bound):
    """A straight chain of alternating radii (9.53 and 6.35 mm) in four rigid tubes at
    dem3d-fe is chain1d's same chain: sensor_force and every contact force to ``bound`` of
    the peak at the same dt. Unsettled (gravity on, the chain placed touching): round-off
    (measured 2.0e-12 and 2.8e-12). Settled: the two settles' difference (chain1d's closed
    form, the 3-D Newton to its residual, 2.1e-9 bead weights; measured 2.2e-11 and
    6.2e-11), the first sample the chain's weight on the sensor (1e-8; measured 5.6e-10).
    The smaller beads have 3.18 mm of clearance to every tube and touch none, the larger
    touch at zero overlap: the tubes take no force, as chain1d has none."""
    scene, solid, line = _straight_pair(settle)
    assert scene.beads.radius == (R_BIG, R_SMALL, R_BIG, R_SMALL, R_BIG)
    assert (solid.model, line.model) == ("dem3d-fe", "chain1d") and solid.dt == line.dt
    for name in ("sensor_force", "contact_forces"):
        f, g = solid.histories[name], line.histories[name]
        assert f.shape == g.shape
        assert np.abs(f - g).max() <= bound * g.max(), name
    if settle:
        weight = assemble(scene).mass[1:].sum() * scene.gravity_along
        assert solid.histories["sensor_force"][0] == pytest.approx(weight, rel=1e-8)


def test_in_the_plane_a_chain_of_mixed_radii_is_dem_fe_with_each_beads_lambda():
    """The reduced curved dimer chain in the four-tube holder held in its planes
    (guides.out_of_plane: fixed), frictionless, the chain placed touching (solver.settle: false:
    the placed chain's dynamics alone), is dem-fe's with tubes_per_side 2 at 45 deg and each
    bead's own exact lambda (tube_lambda's tuple, 0.6546 and 0.7213): the sensor force to 1e-6
    of its peak (the projection's second-order geometry, as the uniform chain's reduction test;
    measured 1.2e-7), the guides' deflection to 1 % (measured 1.0e-3); the tubes neither twist
    nor bend out of their planes and the beads stay in the plane (exactly 0). This checks the
    holder's geometry, bodies and contacts of a chain of mixed radii in the plane; the smaller
    beads' own lambda it does not: with 3.18 mm of clearance they never touch a tube here (dem-fe
    with the larger beads' lambda for all gives the same bits), and where they would, the
    guide law moves the sensor force by ~1e-7 of its peak (measured with 30-80 um of clearance),
    under the projection's bound. The test below checks each bead's law directly."""
    keys = {**DIMER, **FRICTIONLESS, "solver__settle": False}
    scene = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane="fixed", **keys)
    lam = tube_lambda(scene)
    assert lam[:2] == pytest.approx((0.6546246, 0.7213101), rel=1e-6) and lam[2] == lam[0]
    flat = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                         guides__tube_angle="45 deg", **keys)
    flat = flat.replace(contact=dataclasses.replace(flat.contact, sphere_cylinder_lambda=lam))
    planar, solid = simulate(flat), simulate(scene)
    assert (planar.model, solid.model) == ("dem-fe", "dem3d-fe") and planar.dt == solid.dt
    f, g = planar.histories["sensor_force"], solid.histories["sensor_force"]
    assert f.shape == g.shape
    assert np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = planar.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    h = solid.histories
    for name in ("energy_guide_torsion", "energy_guide_bending_out_of_plane",
                 "guide_deflection_out_of_plane", "bead_out_of_plane"):
        assert np.abs(h[name]).max() == 0.0, name


def test_each_beads_tube_law_is_johnsons_elliptical_contact_for_its_own_radius():
    """The kernel's bead-tube Hertz stiffness is Johnson's elliptical contact for each
    bead's own radius, not the first bead's: every bead of the straight dimer chain in rigid
    tubes pushed 2 um into one tube (the others and its neighbours open) takes from the
    kernel (dem3d_forces, the settle's call) F = A delta^(3/2) with A = P0 / delta0^(3/2) of
    Johnson's integral relations solved by quadrature (tests/core/test_elliptic_hertz.py's
    reference) at that bead's curvatures: to 1e-9 (measured 1.1e-12 and 2.0e-13); the two
    radii's stiffnesses differ by 17 %, and each of a bead's four rows (k = bead x T + tube)
    holds its own (Johnson's to 1.1e-15)."""
    scene = make_scene({"beads.count": 4, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]},
                        "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
                        "guides.out_of_plane": "free", "guides.rigid": True, "gravity": 0.0,
                        "striker.impact_velocity": 0.443,
                        "guides.elements": 6}, mass=LIGHT)
    s = holder_setup(scene, rigid=True)
    n, t = scene.beads.count, len(s.tubes)
    x = placed_state(scene, s)
    p = _Static3d(scene, s, x)
    delta = 2e-6
    z = p.z().reshape(-1)
    pos = z[:3 * n].reshape(n, 3)
    for i in range(n):  # towards tube 0's axis, by the bead's clearance and delta
        axis = s.holder.tube_point(0, float(s.holder.bead_s[i]))
        e = axis - pos[i]
        gap = np.linalg.norm(e) - scene.beads.radius[i] - scene.guides.radius
        pos[i] += (gap + delta) * e / np.linalg.norm(e)
    force = p.force(z)[:3 * n].reshape(n, 3)
    x_asm = assemble(scene)
    stiffness = {}
    for i in range(n):
        r = scene.beads.radius[i]
        curvatures = eh.sphere_on_tube_curvatures(r, scene.guides.radius)
        e_star = float(x_asm.e_eff[n + 1 + i])
        load = 10.0
        delta0 = _johnson_by_quadrature(load, *curvatures, e_star)[2]
        johnson = load / delta0**1.5
        kernel = float(np.linalg.norm(force[i])) / delta**1.5
        assert kernel == pytest.approx(johnson, rel=1e-9), i
        rows = s.model.tube_pairs[i * t:(i + 1) * t, LAW3_HERTZ]
        assert np.all(rows == rows[0])
        assert rows[0] == pytest.approx(johnson, rel=1e-9)
        stiffness[r] = kernel
    assert stiffness[R_BIG] > 1.15 * stiffness[R_SMALL]


def _settled(in_plane: bool = False, **keys) -> tuple:
    """The reduced curved dimer (Δ = 4 mm, 9.53 / 6.35 mm alternating, four tubes at 45°,
    frictionless) settled by models.dem3d_setup.settle: (scene, setup, state, diagnostics)."""
    scene = reduced_scene("dem3d-fe", mass=LIGHT, **DIMER, **FRICTIONLESS, **keys)
    setup = holder_setup(scene, in_plane=in_plane)
    state = placed_state(scene, setup)
    return scene, setup, state, settle(scene, setup, state)


def _tube_reactions(scene, setup, state) -> tuple:
    """At the settled state, with the kernel's frictionless forces (the settle's): the
    contact forces (bead pairs, sensor), each bead's net force and what its tubes push on
    it, the net force less the pairs', the sensor's, its weight and the held force."""
    p = _Static3d(scene, setup, state)
    n = p.n
    net = p.force(p.z())[:3 * n].reshape(n, 3)
    fn = p.work.normal_force.copy()
    pos = state.pos
    rest = np.zeros((n, 3))
    for i in range(n):
        for j, c in ((i - 1, i), (i + 1, i + 1)):
            if 0 <= j < n:
                u = (pos[i] - pos[j]) / np.linalg.norm(pos[i] - pos[j])
                rest[i] += fn[c] * u
    rest[-1, 1] += fn[n]  # the sensor face, along +y
    rest[:, 1] -= setup.model.beads[:, 0] * scene.gravity_along
    rest[0, 1] -= setup.model.precompression
    return fn, net, net - rest


@pytest.mark.parametrize("held", [False, True], ids=["gravity", "held_force_at_g0"])
def test_a_curved_chain_of_mixed_radii_settles_from_the_rigid_beads_rest_state(held):
    """issue 26 item 4, the refusal lifted: the reduced curved dimer at dem3d-fe (free out
    of the plane) settles from the rigid beads' rest state (models.dem3d_setup._rest_start:
    geometry.resting_placement with the holder's own gaps, geometry3d.plane_gaps, pressed
    into the contacts) under gravity, and at g = 0 under a held 2 N: residual below the
    settle's tolerance, 1e-6 bead weights (measured 8.6e-8 and 2.5e-8, 17 Newton
    iterations each), a static equilibrium of the kernel's frictionless forces: every
    bead's net force within 1e-6 of the load scale, every pair and the sensor compressive,
    the sensor carrying the chain's weight (and the held force) less the tubes' vertical
    share to the residual (5 x 1e-6 of the scale), that share small (measured -2.0e-3 and
    +5.2e-3 of the load; 2e-2 asserted). Each small bead rests on the two +x tubes (the
    convex side) with equal overlaps (1e-9: the holder is symmetric about z = 0), the -x
    tubes open, pushed by them with more than its weight (measured 3.0 and 6.6 weights;
    under the held force 0.17 N, above 1 % of F0): its centre sits the holder's own gap
    across the centre line (5.30 mm; within 1e-4 m, measured 1.7e-5 and 7.4e-5 m, the
    overlaps and the tubes' give), not the bending-plane projection's 2.25 mm. The chain
    stays in the plane to round-off (|z| measured 6.9e-18 and 9.2e-17 m, 1e-15 asserted),
    the tubes' reactions' z parts cancelling (2.2e-12 and 5.2e-12 of the scale)."""
    keys = ({"gravity": 0.0, "striker__impact_velocity": 0.3,
             "striker__precompression": "2 N"} if held else {})
    scene, setup, state, info = _settled(**keys)
    n = scene.beads.count
    assert info["settle_residual"] < 1e-6
    m = setup.model.beads[:, 0]
    scale = m.max() * scene.gravity if not held else 2.0
    fn, net, tubes = _tube_reactions(scene, setup, state)
    assert np.abs(net).max() < 1e-6 * scale
    assert (fn[1:] > 0.0).all()
    load = m.sum() * scene.gravity_along + setup.model.precompression
    assert fn[n] == pytest.approx(load - tubes[:, 1].sum(), abs=n * 1e-6 * scale)
    assert abs(tubes[:, 1].sum()) < 2e-2 * load
    p = _Static3d(scene, setup, state)
    p.force(p.z())
    delta = p.work.tube_delta.reshape(n, len(setup.tubes))
    plus = np.array([line.side == 1 for line in setup.holder.tubes])
    gaps = plane_gaps(setup.holder, scene.beads.radius, n, scene.guides.radius)
    projection = setup.holder.plane_reach - (R_SMALL + scene.guides.radius) * (
        scene.guides.tube_cos)
    assert gaps[1] == pytest.approx(5.2957e-3, rel=1e-4)
    assert projection == pytest.approx(2.2486e-3, rel=1e-4)
    for i in (1, 3):
        assert (delta[i, plus] > 0.0).all() and (delta[i, ~plus] < 0.0).all()
        assert delta[i, plus][0] == pytest.approx(delta[i, plus][1], rel=1e-9)
        assert np.linalg.norm(tubes[i]) > (1e-2 * 2.0 if held else m[i] * scene.gravity)
    # each small bead's signed distance from the chain's centre line (+x side positive)
    across = _across(setup.holder.curve(), setup.holder.bottom, state.pos[[1, 3], :2])[0]
    assert np.abs(across - gaps[[1, 3]]).max() < 1e-4
    assert np.abs(state.pos[:, 2]).max() < 1e-15
    assert np.abs(tubes[:, 2]).max() < 1e-6 * scale


def test_a_tilted_curved_chain_of_mixed_radii_settles_with_its_weights_across_it():
    """The rest state's potential holds the weights across a tilted chain too (m g sin of
    the tilt on each bead towards -x, geometry.resting_placement's ``lateral``; the 2-D
    levels' rule, tests/test_heterogeneous.py): the curved dimer tilted 60 deg settles at
    dem3d-fe to a stable equilibrium (residual below 1e-6 bead weights, measured 2.9e-7,
    17 Newton iterations; 18 from the axial weights alone, to the same centres), every
    bead's net force within 1e-6 of the load scale, every pair and the sensor compressive,
    each small bead pressed by its tubes with more than a tenth of its weight, the chain in
    the plane to round-off."""
    scene, setup, state, info = _settled(gravity_angle="60 deg")
    assert info["settle_residual"] < 1e-6 and info["settle_negative_modes"] == 0
    m = setup.model.beads[:, 0]
    scale = m.max() * scene.gravity
    fn, net, tubes = _tube_reactions(scene, setup, state)  # tubes: less the weights along
    assert np.abs(net).max() < 1e-6 * scale
    assert (fn[1:] > 0.0).all()
    lateral = np.zeros_like(tubes)
    lateral[:, 0] = -m * scene.gravity_lateral  # _tube_reactions leaves it in
    for i in (1, 3):
        assert np.linalg.norm(tubes[i] - lateral[i]) > 0.1 * m[i] * scene.gravity
    assert np.abs(state.pos[:, 2]).max() < 1e-15


def test_in_the_plane_newton_from_the_rest_state_is_fire_from_the_placed_chain():
    """The in-plane reduction (tubes held in their planes) of the curved dimer: Newton's
    continuation from the rigid beads' rest state and FIRE's damped dynamics from the
    placed chain (settle_fire, no rest state: an independent method and start) find the
    same equilibrium, bead centres within 1e-12 m (measured 2.5e-13) and tube DOF within
    1e-9 (1.7e-12), in the plane (|z| 1e-15). Not dem-fe's settle: the bending-plane model
    projects the tubes onto one guide line at (R + R_G) cos(theta), which for a bead
    smaller than the largest is not the holder's contact (a smaller bead sinks between a
    side's two tubes: its in-plane gap a_i = d cos(theta) - sqrt((R_i + R_G)^2 - d^2
    sin^2(theta)), geometry3d.plane_gaps, 5.30 mm here, against the projection's 2.25 mm;
    first order in its radial gap), so dem-fe's settled dimer is off by millimetres
    (measured 3.6 mm) where the equal chain's agrees to 1e-9 m
    (tests/test_dem3d_settle.py). The gaps themselves: the largest bead at zero clearance
    has a = 0, the projection's; a bead moved a_i across touches both tubes' exact axes
    at R_i + R_G (1e-15 m)."""
    scene, setup, newton, _ = _settled(in_plane=True)
    other = holder_setup(scene, in_plane=True)
    fire = placed_state(scene, other)
    settle_fire(scene, other, fire, 2.5e-7, tolerance=1e-8)
    assert np.abs(newton.pos - fire.pos).max() < 1e-12
    assert np.abs(newton.tube_dof - fire.tube_dof).max() < 1e-9
    assert np.abs(newton.pos[:, 2]).max() < 1e-15
    n, h = scene.beads.count, setup.holder
    gaps = plane_gaps(h, scene.beads.radius, n, scene.guides.radius)
    assert abs(gaps[0]) < 1e-15 and gaps[1] > 2e-3
    for i in range(n):  # bead i moved gaps[i] across the centre line, towards +x
        point, frame = h.centre(h.bead_s[i])
        moved = point[0] - gaps[i] * frame[0, 1]  # n points towards -x
        for k, line in enumerate(h.tubes):
            if line.side == 1:
                axis = h.tube_point(k, float(h.bead_s[i]))
                wide = scene.beads.radius[i] + scene.guides.radius
                assert np.linalg.norm(moved - axis) == pytest.approx(wide, abs=1e-15)


def test_a_mixed_chain_whose_foot_folds_or_that_leaves_the_holder_is_refused_in_one_line():
    """The 2-D levels' refusal (tests/test_heterogeneous.py) at dem3d-fe: a taper (8 beads
    from 9.53 mm, ratio 0.93) bent 2 cm in four rigid tubes comes to rest with bead 7 beside
    bead 8 on the sensor face (the rigid rest state says so), which dem3d-fe does not
    model: the settle fails in one line saying why and what to set. A steeper taper
    (0.9: bead 8 of 4.56 mm) passes between a side's two tubes (R + R_G at most d
    sin(theta)): refused at load."""
    keys = {"beads.count": 8, "beads.radius": {"taper": 0.93, "first": "9.53 mm"},
            "guides.rigid": True, "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
            "guides.out_of_plane": "free", "solver.t_end": "0.2 ms"}
    scene = make_scene(keys, mass=LIGHT, offset=0.02)
    setup = holder_setup(scene, rigid=True)
    with pytest.raises(ValueError) as info:
        settle(scene, setup, placed_state(scene, setup))
    assert str(info.value) == (
        "dem3d settle: this curved chain of unequal radii comes to rest with bead 7 beside "
        "bead 8 on the sensor face (its foot folds: the rigid beads' rest state), which "
        "dem3d-fe does not model (bead 8 alone touches the face); set solver.settle: false, "
        "or gravity: 0")
    assert refusal({**keys, "beads.radius": {"taper": 0.9, "first": "9.53 mm"}}, mass=LIGHT,
                   offset=0.02).startswith(
        "<config>: beads.radius: expected every bead's radius above d sin(theta) - R_G = "
        "4.879 mm (narrower, a bead passes between a side's two tubes, out of the holder)")


def test_a_failed_mixed_settle_names_the_rest_state_and_the_way_out(monkeypatch):
    """A settle of a curved mixed chain that ends above its acceptance (forced: an
    acceptance of 0 bead weights) fails in dem3d-fe's style, naming the rest state, the
    residual and the way out (_unsettled_hint)."""
    monkeypatch.setattr(dem3d_setup, "static_accept", lambda _count: 0.0)
    scene = reduced_scene("dem3d-fe", mass=LIGHT, **DIMER, **FRICTIONLESS)
    setup = holder_setup(scene)
    settle_cache_clear()  # the settled state of the tests above is cached on the scene
    with pytest.raises(ValueError) as info:
        settle(scene, setup, placed_state(scene, setup))
    settle_cache_clear()  # nor is this failure left for the tests after
    assert re.fullmatch(
        r"dem3d settle: no static equilibrium found for this curved chain of unequal radii "
        r"from the rigid beads' rest state \(residual \S+ bead weights after \d+ Newton "
        r"iterations\); set solver\.settle: false to start from the placed chain",
        str(info.value))


def test_a_curved_chain_of_mixed_radii_that_settles_loads_at_dem3d_fe():
    """The refusal is gone: the curved dimer settled under gravity, at g = 0 under a held
    force, horizontal, straight and unsettled all load at dem3d-fe."""
    keys = {"beads.count": 5, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]},
            "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
            "guides.out_of_plane": "free"}
    still = {"gravity": 0.0, "striker.impact_velocity": 0.443}
    for more, offset in (({}, 4e-3), ({**still, "striker.precompression": "2 N"}, 4e-3),
                         ({"gravity_angle": "90 deg", "striker.impact_velocity": 0.443},
                          4e-3), ({}, 0.0), ({"solver.settle": False}, 4e-3), (still, 4e-3)):
        assert level_for(make_scene({**keys, **more}, mass=LIGHT, offset=offset)).name == (
            "dem3d-fe")
