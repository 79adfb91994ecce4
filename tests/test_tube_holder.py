"""The four-tube holder in the bending-plane model (docs/model.md section 15).

n tubes per side at +-theta out of the bending plane: each tube's Hertz overlap is the
in-plane approach a times cos(theta), their out-of-plane forces cancel, and the equivalent
in-plane guide is n tubes' beam whose line sits (R + R_G) cos(theta) from the chain.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from granchain.assembly import bead_guide_hertz
from granchain.config import ConfigError, build_config
from granchain.core.dem2d import dem2d_forces, dem2d_work, mechanisms_of
from granchain.core.structs import Dem2dVelocities
from granchain.models import dem
from tests.conftest import make_scene

FOUR_TUBES = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
STILL = {"gravity": 0.0, "striker.impact_velocity": 0.4, "beads.count": 3}


def _scene(**overrides):
    return make_scene(overrides, mass=0.0141)


def _lateral_force(s, x, bead: int, shift: float) -> float:
    """x force on ``bead`` moved ``shift`` towards the right guide (guides undeformed)."""
    x.pos[:] = s.geometry.beads
    x.pos[bead, 0] += shift
    work = dem2d_work(x.pos.shape[0], s.frame.n_dof, s.model.guides)
    dem2d_forces(s.model, x, Dem2dVelocities(x.vel, x.spin, x.guide_vel), 0.0, work,
                 None, None, mechanisms_of(s.model))
    return float(work.bead_force[bead, 0])


def test_a_bead_pushed_sideways_settles_at_the_predicted_tube_overlap():
    """issue 15 item 1: a bead pushed towards two tubes at +-45 deg with F = 1 N comes to
    rest where each tube's Hertz overlap delta_t obeys F = n B delta_t^(3/2) cos(theta),
    delta_t measured in 3-D from the bead centre to each tube's axis."""
    scene = _scene(**STILL, **FOUR_TUBES)
    s = dem.setup(scene, "dem-fe")
    x = dem.initial_state(s)
    n, theta = 2, math.radians(45.0)
    radius, rg = scene.beads.radius, scene.guides.radius
    push = 1.0  # N, towards +x
    a = brentq(lambda d: _lateral_force(s, x, 1, d) + push, 0.0, 1e-3, xtol=1e-16)
    # independent 3-D geometry: the right guide line (tube axes projected) at x_g, each axis
    # (R + R_G) sin(theta) out of the plane
    x_g = float(s.frame.nodes[s.frame.elem_nodes[s.frame.guide_elems[1, 0], 0], 0])
    assert x_g == pytest.approx((radius + rg) * math.cos(theta), rel=1e-12)
    centre = float(s.geometry.beads[1, 0]) + a
    overlap_3d = (radius + rg) - math.hypot(x_g - centre, (radius + rg) * math.sin(theta))
    predicted = (push / (n * bead_guide_hertz(scene) * math.cos(theta))) ** (2.0 / 3.0)
    # the linearised overlap a cos(theta) differs from the 3-D one at second order:
    # a^2 sin^2(theta) / (2 (R + R_G)), 1.6e-4 of it here
    assert overlap_3d == pytest.approx(predicted, rel=5e-4)
    second_order = a**2 * math.sin(theta) ** 2 / (2 * (radius + rg))
    assert predicted - overlap_3d == pytest.approx(second_order, rel=1e-2)
    assert a * math.cos(theta) == pytest.approx(predicted, rel=1e-12)


def test_one_tube_per_side_keeps_the_paper_law():
    """issue 15 item 1: tubes_per_side 1 at angle 0 is exactly the paper's contact law."""
    paper = dem.setup(_scene(**STILL), "dem-fe")
    same = dem.setup(_scene(**STILL, **{"guides.tubes_per_side": 1, "guides.tube_angle": 0}),
                     "dem-fe")
    assert np.array_equal(paper.model.contacts.guide, same.model.contacts.guide)
    assert np.array_equal(paper.frame.nodes, same.frame.nodes)


def _beam_first_mode(length: float, ei: float, rho_a: float, elements: int) -> float:
    """An independent Euler-Bernoulli beam (lateral w, rotation only: the bending problem),
    clamped at the bottom and held sideways at the top: its lowest omega by scipy eigh."""
    from scipy.linalg import eigh

    le = length / elements
    k = np.zeros((2 * elements + 2,) * 2)
    m = np.zeros_like(k)
    ke = ei / le**3 * np.array([[12, 6 * le, -12, 6 * le],
                                [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                                [-12, -6 * le, 12, -6 * le],
                                [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
    me = rho_a * le / 420 * np.array([[156, 22 * le, 54, -13 * le],
                                      [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                                      [54, 13 * le, 156, -22 * le],
                                      [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
    for e in range(elements):
        sl = slice(2 * e, 2 * e + 4)
        k[sl, sl] += ke
        m[sl, sl] += me
    keep = [i for i in range(k.shape[0]) if i not in (0, 1, 2 * elements)]
    w2 = eigh(k[np.ix_(keep, keep)], m[np.ix_(keep, keep)], eigvals_only=True)
    return math.sqrt(w2[0])


def test_two_tube_guide_first_mode_matches_an_independent_beam():
    """issue 15 item 1: the equivalent guide of two tubes per side bends as a beam of twice
    the bending stiffness and twice the mass: its first mode matches an independently
    assembled consistent-mass Euler-Bernoulli beam (2 E I, 2 rho A) and the analytic
    clamped-pinned value beta L = 3.9266; its stiffness and mass are twice one tube's."""
    consistent = {"guides.mass_matrix": "consistent"}
    one = dem.setup(_scene(**consistent), "dem-fe")
    two = dem.setup(_scene(**consistent, **FOUR_TUBES), "dem-fe")
    for mine, single in ((two.frame.stiffness, one.frame.stiffness),
                         (two.frame.mass, one.frame.mass)):
        single = single.toarray()
        assert np.abs(mine.toarray() - 2 * single).max() < 1e-12 * np.abs(single).max()
    g = _scene(**FOUR_TUBES).guides
    first, last = two.frame.guide_elems[1]
    bottom, top = two.frame.elem_nodes[first, 0], two.frame.elem_nodes[last - 1, 1]
    length = float(two.frame.nodes[top, 1] - two.frame.nodes[bottom, 1])
    e, rho = g.material.youngs_modulus, g.material.density
    w_fe = 2 * math.pi * two.first_bending_frequency
    w_beam = _beam_first_mode(length, 2 * e * g.second_moment, 2 * rho * g.area, 60)
    assert w_fe == pytest.approx(w_beam, rel=1e-7)
    w_analytic = 3.9266**2 / length**2 * math.sqrt(e * g.second_moment / (rho * g.area))
    assert w_fe == pytest.approx(w_analytic, rel=1e-4)


@pytest.mark.parametrize("guides, key, expected", [
    ({"tube_angle": "45 deg"}, "guides.tube_angle", "expected 0 with guides.tubes_per_side: 1"),
    ({"tubes_per_side": 3, "tube_angle": "45 deg"}, "guides.tubes_per_side",
     "expected 1 or an even guides.tubes_per_side"),
    ({"tubes_per_side": 2}, "guides.tube_angle", "expected an angle above 0"),
    ({"tubes_per_side": 2, "tube_angle": "45 deg", "rigid": True}, "guides.tubes_per_side",
     "exists only where the guides are elastic"),
])
def test_holder_config_is_checked_at_load(guides, key, expected):
    """issue 15 item 1: an inconsistent holder, or one on rigid guides, is refused in one line."""
    with pytest.raises(ConfigError) as err:
        build_config({"offsets": [0.0, "40.5 mm"], "guides": guides}, "c.yaml")
    text = str(err.value)
    assert text.startswith(f"c.yaml: {key}: ") and expected in text and "\n" not in text


def test_the_fold_check_follows_the_guide_line():
    """issue 15 item 1: the guide line sits (R + R_G) cos(theta) from the chain, so a bend
    that folds the in-plane tube of the paper passes with tubes at 45 deg."""
    raw = {"offsets": ["10 mm"], "beads": {"count": 3}}
    with pytest.raises(ConfigError, match="fold over itself"):
        build_config(raw, "c.yaml")
    build_config({**raw, "guides": {"tubes_per_side": 2, "tube_angle": "60 deg"}}, "c.yaml")
