"""The sphere striker at dem3d-fe (striker.shape: sphere; docs/model.md sections 15.11 and 21):
the ball's contact with bead 1 is a 3-D sphere-sphere Hertz-Mindlin contact of a ball of
striker.radius guided along the chain (core.contact3d.ball_face3d, Dem3dModel.striker_radius),
in the kernel the flat face's call site with a run-time radius (no second specialisation).

The reduced scenes (five beads, 4 mm, eight elements a tube; tests/scenes.py), a ball of the
beads' own radius."""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import pytest

from granchain.core.contact3d import HISTORY3_COLUMNS, ball_face3d, sphere_sphere3d
from granchain.core.dem3d import dem3d_forces, dem3d_work
from granchain.core.structs3d import (
    LAW3_FRICTION,
    LAW3_HERTZ,
    LAW3_MINDLIN,
    LAW3_TANGENTIAL_DAMPING,
    LAW3_TSUJI,
)
from granchain.models.base import simulate
from granchain.models.dem3d_setup import holder_setup, placed_state, tube_lambda
from tests.scenes import CONSERVATIVE, FRICTIONLESS, LIGHT, reduced_scene

BEAD_RADIUS = 9.53e-3  # m: the reduced scene's beads (the paper's)


def _ball(radius: float = BEAD_RADIUS) -> dict:
    return {"striker__shape": "sphere", "striker__radius": radius}


def test_the_balls_contact_is_sphere_sphere3d_of_a_guided_ball_that_does_not_spin():
    """The kernel's striker contact with a ball (friction and damping on, bead 1 moved 30 um
    off the axis in x and 10 um in z, spinning, the ball falling at 0.4 m/s, 20 steps of
    dem3d_forces advancing the tangential history): bead 1's force and torque, the overlap,
    the normal force and the history row are core.contact3d.sphere_sphere3d's of bead 1 on a
    sphere of striker.radius centred R_s above the striker's y on the axis, moving along y,
    not spinning (1e-10 of each quantity's largest: the tangent plane's round-off); the
    striker takes the y component alone (its guide the rest); the flat and the ball models
    are one numba type (one kernel)."""
    scene = reduced_scene("dem3d-fe", mass=LIGHT, **_ball())
    s = holder_setup(scene, clearance=1e-3)  # no bead on a tube
    m = s.model
    assert m.striker_radius == BEAD_RADIUS
    assert numba.typeof(m) == numba.typeof(m._replace(striker_radius=0.0))
    x = placed_state(scene, s)
    n, nd = x.pos.shape[0], x.tube_dof.size
    r = m.beads[0, 2]
    x.pos[0] += (30e-6, 1e-3, 10e-6)  # bead 1 up, off its neighbour, and off the axis
    vel, spin = np.zeros((n, 3)), np.zeros((n, 3))
    vel[0], spin[0] = (0.01, -0.1, 0.02), (40.0, 25.0, -60.0)
    v_s = -0.4
    y_s = x.pos[0, 1] + r - 2e-6
    work = dem3d_work(n, m.tube_elems.shape[0], nd)
    zero_d = np.zeros(nd)
    hist = np.zeros(HISTORY3_COLUMNS)
    row = m.pairs[0]
    dt = 1e-7
    mine, theirs = [], []
    for _ in range(20):
        x.pos[:] += dt * vel
        y_s += dt * v_s
        # the laws passed as None, as the settle passes them: its compiled call
        fs = dem3d_forces(m, x.pos, vel, spin, vel, spin, y_s, v_s, v_s, x.tube_dof, zero_d,
                          zero_d, x, dt, work, None, None)
        res = sphere_sphere3d(
            tuple(x.pos[0]), (0.0, y_s + m.striker_radius, 0.0), tuple(vel[0]),
            (0.0, v_s, 0.0), tuple(spin[0]), (0.0, 0.0, 0.0), tuple(vel[0]), (0.0, v_s, 0.0),
            tuple(spin[0]), (0.0, 0.0, 0.0), r, m.striker_radius, row[LAW3_HERTZ],
            row[LAW3_TSUJI], row[LAW3_MINDLIN], row[LAW3_TANGENTIAL_DAMPING],
            row[LAW3_FRICTION], True, True, dt, hist)
        weight = m.beads[0, 0] * m.gravity
        mine.append(np.concatenate([work.bead_force[0] + (0.0, weight, 0.0),
                                    work.bead_torque[0], [work.pair_delta[0]],
                                    [work.normal_force[0]], x.tan_pairs[0],
                                    [fs + m.striker_mass * m.gravity]]))
        theirs.append(np.concatenate([res[2], res[4], [res[0]], [res[1]], hist,
                                      [-res[2][1]]]))
    mine, theirs = np.array(mine), np.array(theirs)
    assert theirs[:, 6].min() > 0.0  # closed throughout
    assert np.abs(theirs[:, 0]).max() > 1e-3 * np.abs(theirs[:, 1]).max()  # tilted
    assert np.abs(x.tan_pairs[0]).max() > 0.0  # the spring loaded
    scale = np.maximum(np.abs(theirs).max(axis=0), 1e-300)
    assert (np.abs(mine - theirs).max(axis=0) <= 1e-10 * scale).all()


@functools.cache
def _in_plane_pair(radius: float) -> tuple:
    """dem-fe and dem3d-fe (tubes held in their planes) on the reduced four-tube scene with a
    ball of ``radius``, frictionless, settled, the light striker, dem-fe with the exact
    lambda (tests/models/test_dem3d.py's pair): (scene, dem-fe's run, dem3d-fe's)."""
    keys = {**FRICTIONLESS, **_ball(radius), "solver__state_sample_rate": "1 MHz"}
    scene = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane="fixed", **keys)
    flat = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                         guides__tube_angle="45 deg",
                         contact__sphere_cylinder_lambda=tube_lambda(scene), **keys)
    return scene, simulate(flat), simulate(scene)


def _miss(radius: float) -> float:
    _, flat, solid = _in_plane_pair(radius)
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert f.shape == g.shape and flat.dt == solid.dt
    return float(np.abs(f - g).max() / f.max())


def test_a_flat_face_passes_through_ball_face3d_unchanged():
    """issue 26 item 4: the flat striker (radius 0) and a ball at infinity (the settle's
    open striker) get the face they gave, the same floats, so flat-striker runs are today's;
    a ball's plane is tangent to it at its point nearest the bead, its normal the line of
    centres (unit, to 1e-15)."""
    bead, point, normal = (3e-5, -0.02, -1e-5), (0.0, 0.01, 0.0), (0.0, -1.0, 0.0)
    assert ball_face3d(bead, point, normal, 0.0) == (point, normal)
    assert ball_face3d(bead, (0.0, math.inf, 0.0), normal, 0.01) == ((0.0, math.inf, 0.0),
                                                                     normal)
    radius = 0.01
    plane, n = ball_face3d(bead, point, normal, radius)
    centre = np.array(point) - radius * np.array(normal)
    line = np.array(bead) - centre
    np.testing.assert_allclose(n, line / np.linalg.norm(line), rtol=0, atol=1e-15)
    np.testing.assert_allclose(plane, centre + radius * np.array(n), rtol=0, atol=1e-15)


def test_in_the_plane_the_ball_is_dem_fes_ball_but_for_the_tilt_dem_fe_leaves_out():
    """The in-plane reduction with a ball: dem-fe keeps the ball's contact normal on the
    chain's axis (docs/model.md section 21), dem3d-fe takes it along the line of centres, so
    bead 1's sideways motion x_1 (25 um here) tilts it by x_1 / (R_s + R_1) and the levels
    differ by that first-order tilt, no more. A ball of 1000 R_1 (no tilt to speak of) is
    dem-fe's to the flat striker's reduction tolerance, 1e-6 of the peak sensor force
    (measured 8.6e-8, the flat striker's own 8.4e-8: the projection); the beads' own size
    misses by 9.4e-6, under the tilt's bound max |F_s x_1| / (R_s + R_1) over the peak
    (3.0e-5), and ten times the radius by 1.72e-6: the miss falls as 1 / (R_s + R_1)
    (the ratio 5.48 against 5.50). The deflections stay within 1 % and the tubes in their
    planes (exactly)."""
    r1 = BEAD_RADIUS
    assert _miss(1000 * r1) <= 1e-6
    scene, flat, solid = _in_plane_pair(r1)
    h = solid.histories
    d, e = flat.histories["guide_deflection"], h["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    assert np.abs(h["energy_guide_bending_out_of_plane"]).max() == 0.0
    x1 = h["bead_position"][:, 0, 0]
    fs = np.interp(h["t_state"], h["t"], h["striker_force"])
    bound = np.abs(fs * x1).max() / (2 * r1) / flat.histories["sensor_force"].max()
    miss, tenfold = _miss(r1), _miss(10 * r1)
    assert 1e-6 < miss <= bound
    assert miss / tenfold == pytest.approx(11 * r1 / (2 * r1), rel=0.05)


@functools.cache
def _straight_pair(settle: bool) -> tuple:
    """dem3d-fe (four rigid tubes, free out of the plane) and chain1d on the same straight
    reduced chain struck by the ball, on the sensor cap, at the same dt (their auto dt
    differ): tests/models/test_dem3d.py's straight pair with the ball."""
    keys = {"sensor__stiffness": "1 kN/um", "sensor__cap_mass": "5.2 g", **_ball(),
            "solver__dt": "50 ns", "solver__settle": settle}
    solid = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True, **keys)
    line = reduced_scene("chain1d", **keys)
    return solid, simulate(solid), simulate(line)


@pytest.mark.parametrize(("settle", "bound"), [(False, 1e-11), (True, 3e-10)])
def test_a_straight_chain_struck_by_a_ball_in_rigid_tubes_is_chain1d(settle, bound):
    """A straight chain in four rigid tubes struck by the ball at dem3d-fe is chain1d's
    sphere striker (the assembly's two-sphere R* row) on the same scene: sensor_force,
    sensor_signal and the striker force to ``bound`` of their peaks at the same dt, the flat
    striker's bounds (tests/models/test_dem3d.py's straight chain on the cap in rigid
    tubes): on the axis the ball's normal is the axis. Unsettled: round-off (measured 3.0e-12 of
    the sensor force, 5.5e-12 of the striker's); settled: the two settles' difference
    (measured 1.1e-10 and 1.7e-10)."""
    scene, solid, line = _straight_pair(settle)
    assert (solid.model, line.model) == ("dem3d-fe", "chain1d") and solid.dt == line.dt
    for name in ("sensor_force", "sensor_signal", "striker_force"):
        f, g = solid.histories[name], line.histories[name]
        assert f.shape == g.shape
        assert np.abs(f - g).max() <= bound * g.max(), name
    # the ball, not the flat face: R* = R_s R_1 / (R_s + R_1), half the flat face's
    flat = reduced_scene("chain1d", solver__dt="50 ns", solver__settle=settle,
                         sensor__stiffness="1 kN/um", sensor__cap_mass="5.2 g")
    assert simulate(flat).histories["striker_force"].max() > 1.05 * g.max()


def _conservative_run(dt: str) -> tuple:
    """The reduced curved chain in four free tubes struck by the ball, damping, friction and
    gravity off (unsettled: the chain placed touching), at ``dt``."""
    cons = {k.replace(".", "__"): v for k, v in CONSERVATIVE.items()}
    scene = reduced_scene("dem3d-fe", **FRICTIONLESS, **cons, **_ball(), solver__dt=dt,
                          solver__state_sample_rate="1 MHz")
    return scene, simulate(scene)


def test_the_energy_account_with_the_ball_closes_to_second_order():
    """Damping, friction and gravity off, the curved chain in free tubes struck by the ball:
    the account (beads, spins, striker, tubes, Hertz) closes to Verlet's order: the error
    falls by 4 when dt halves (asserted 3.5-4.5; measured 3.98), within 2e-6 of the impact
    energy at 0.1 us (measured 8.0e-7). The ball's contact tilts off the axis (bead 1 moves
    sideways by 65 um, a tilt of 3.4e-3 rad; asserted over 1 um): its sideways reaction, in
    the striker's guide, does no work."""
    errors = []
    for dt in ("100 ns", "50 ns"):
        _scene, run = _conservative_run(dt)
        errors.append(np.abs(run.histories["energy_error"]).max() / run.meta["impact_energy_J"])
    assert errors[0] <= 2e-6
    assert 3.5 <= errors[0] / errors[1] <= 4.5
    h = run.histories
    x1 = h["bead_position"][:, 0, 0]
    assert np.abs(x1 - x1[0]).max() > 1e-6
    assert h["striker_force"].max() > 0.0
    assert np.abs(h["bead_out_of_plane"]).max() <= 1e-12 * BEAD_RADIUS  # symmetric
