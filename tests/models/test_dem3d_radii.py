"""Per-bead radii at dem3d-fe (beads.radius a list; issue 26 item 4; docs/model.md section
15.11): each bead's tube law has its own exact equivalent radius (R_eq / R depends on R:
models.dem3d_setup.tube_lambda, one lambda per bead, assembly.sphere_lambda); a straight chain
of mixed radii in four rigid tubes is chain1d's, in the plane it is dem-fe's with the same
per-bead lambdas, and a curved chain of mixed radii settled under gravity is refused (the
3-D settle has no rest placement of beads with clearance yet)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from granchain.assembly import assemble
from granchain.core import elliptic_hertz as eh
from granchain.core.structs3d import LAW3_HERTZ
from granchain.models.base import simulate
from granchain.models.dem3d_setup import _Static3d, holder_setup, placed_state, tube_lambda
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
    (guides.out_of_plane: fixed), frictionless, the chain placed touching (solver.settle:
    false: the refusal below), is dem-fe's with tubes_per_side 2 at 45 deg and each bead's
    own exact lambda (tube_lambda's tuple, 0.6546 and 0.7213): the sensor force to 1e-6 of
    its peak (the projection's second-order geometry, as the uniform chain's reduction test;
    measured 1.2e-7), the guides' deflection to 1 % (measured 1.0e-3); the tubes neither
    twist nor bend out of their planes and the beads stay in the plane (exactly 0). This
    checks the holder's geometry, bodies and contacts of a chain of mixed radii in the
    plane; the smaller beads' own lambda it does not: with 3.18 mm of clearance they never
    touch a tube here (dem-fe with the larger beads' lambda for all gives the same bits),
    and where they would, the guide law moves the sensor force by ~1e-7 of its peak
    (measured with 30-80 um of clearance), under the projection's bound. The test below
    checks each bead's law directly."""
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


def test_a_curved_chain_of_mixed_radii_settled_under_gravity_is_refused_in_one_line():
    """What the 3-D settle cannot do yet (dem-fe's rest placement of beads with clearance,
    geometry.resting_placement, has no 3-D counterpart: from the centre line a smaller bead
    has no lateral stiffness until it touches a tube, and Newton wanders: measured, a
    residual of 2.8e-3 bead weights after 608 iterations) is refused at load naming the key;
    the same chain straight, or not settled, loads; at g = 0 with a precompression, which
    the settle holds, and horizontal (its weight across the tubes), it is refused too."""
    keys = {"beads.count": 5, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]},
            "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
            "guides.out_of_plane": "free"}
    assert refusal(keys, mass=LIGHT, offset=4e-3) == (
        "<config>: beads.radius: expected one radius for every bead of a curved chain settled "
        "under gravity or a precompression (the 2-D levels' rest placement of beads with "
        "clearance, geometry.resting_placement, has no 3-D settle yet; set solver.settle: "
        "false, or gravity: 0 without a precompression) on dem3d-fe (dem3d-fe does not model "
        "it yet), got (0.00953, 0.00635, 0.00953, 0.00635, 0.00953)")
    still = {"gravity": 0.0, "striker.impact_velocity": 0.443}
    # at g = 0 a held force settles the chain too (docs/model.md section 23): refused alike
    assert refusal({**keys, **still, "striker.precompression": "2 N"}, mass=LIGHT,
                   offset=4e-3).startswith("<config>: beads.radius: expected one radius")
    # and a horizontal chain, which settles under its weight across the tubes
    assert refusal({**keys, "gravity_angle": "90 deg", "striker.impact_velocity": 0.443},
                   mass=LIGHT, offset=4e-3).startswith(
        "<config>: beads.radius: expected one radius")
    for more, offset in (({}, 0.0), ({"solver.settle": False}, 4e-3), (still, 4e-3)):
        assert level_for(make_scene({**keys, **more}, mass=LIGHT, offset=offset)).name == (
            "dem3d-fe")
