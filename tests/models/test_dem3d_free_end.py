"""A free far end at dem3d-fe (far_end: free; issue 26 item 4; docs/model.md section 15.11):
no sensor face, the face infinitely far below as on dem-fe and chain1d (models.dem3d_setup's
_strike, models.dem.at_impact). A straight chain in four rigid tubes is chain1d's free end,
keeps its momentum and closes its energy account; the values read from the sensor are NaN,
as dem-fe stores them (quantities.py), not zeros stored as ok."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from granchain import quantities
from granchain.core.dem3d import integrate_dem3d
from granchain.core.status import STATUS_OK
from granchain.core.structs import CAP_DISPLACEMENT, OVERLAP_BEAD_SENSOR
from granchain.core.structs3d import Dem3dRun, dem3d_histories
from granchain.histories import declared
from granchain.models import dem3d
from granchain.models.base import simulate
from granchain.models.dem3d_setup import placed_state, tube_lambda
from granchain.scene import impact_energy
from tests.scenes import CONSERVATIVE, FRICTIONLESS, LIGHT, reduced_scene

FREE = {"far_end": "free", **{k.replace(".", "__"): v for k, v in CONSERVATIVE.items()},
        **FRICTIONLESS}
# what quantities.py reads from the sensor force: NaN at a free end
SENSOR_VALUES = ("peak_force_N", "arrival_s", "window_start_s", "window_end_s", "impulse_Ns",
                 "energy_J", "preload_N", "peak_time_s")


@functools.cache
def _straight_pair() -> tuple:
    """dem3d-fe (four rigid tubes) and chain1d on the same straight reduced chain with a
    free end, g = 0, damping and friction off, at the same dt."""
    keys = {**FREE, "solver__dt": "50 ns"}
    solid = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True, **keys)
    line = reduced_scene("chain1d", **keys)
    return solid, simulate(solid), simulate(line)


def test_a_straight_free_end_in_rigid_tubes_is_chain1ds_and_closes_its_account():
    """A straight chain in four rigid tubes with a free end at dem3d-fe is chain1d's free
    end (the face at -inf on both): no sensor force at any sample (exactly 0), every contact
    force to 1e-11 of the peak at the same dt (round-off; measured 2.3e-12), the largest
    overlap on the sensor 0 as chain1d's (and dem-fe's), no NaN in any history; with
    damping and friction off the energy account closes to Verlet's accuracy (1e-6 of the
    impact energy; measured 2.7e-7, chain1d's 2.8e-7)."""
    scene, solid, line = _straight_pair()
    assert (solid.model, line.model) == ("dem3d-fe", "chain1d") and solid.dt == line.dt
    h, g = solid.histories, line.histories
    assert not h["sensor_force"].any() and not g["sensor_force"].any()
    f, c = h["contact_forces"], g["contact_forces"]
    assert f.shape == c.shape and c.max() > 100.0  # the wave runs down the chain
    assert np.abs(f - c).max() <= 1e-11 * c.max()
    assert h["max_overlap"][OVERLAP_BEAD_SENSOR] == g["max_overlap"][OVERLAP_BEAD_SENSOR] == 0.0
    for name, values in h.items():
        assert not np.isnan(values).any(), name
    terms = [v for k, v in h.items() if declared(k).energy]
    account = np.sum(terms, axis=0)
    e_in = impact_energy(scene)
    assert np.abs(account - account[0]).max() <= 1e-6 * e_in


def test_a_free_end_in_rigid_tubes_keeps_the_momentum_of_striker_and_beads():
    """With no far wall and g = 0 nothing takes momentum along the chain: the striker's and
    the beads' total m v stays the striker's -m_s v0 at every chunk's end to round-off
    (1e-12 of it; measured 4.0e-15) while nothing touches the tubes (a straight chain in
    rigid tubes at zero clearance: no bead-tube overlap above the placement's round-off,
    1e-15 m; measured 0), and no momentum leaves the chain's axis (x and z exactly 0). The
    run is the kernel's, chunk by chunk on one state, in the signature
    tests/models/test_dem3d_plate.py compiles."""
    scene, _solid, _line = _straight_pair()
    s = dem3d.setup(scene)
    x = placed_state(scene, s)
    assert x.sensor_cap[CAP_DISPLACEMENT] == -math.inf
    m_s, m = s.model.striker_mass, s.model.beads[:, 0]
    steps, chunks = 200, 30  # 0.3 ms at 50 ns: the wave's transit and the chain's flight
    run = Dem3dRun(scene.solver.dt, steps, steps, steps, impact_energy(scene), 0.05, 0, 1)
    p0 = m_s * x.striker[1]
    momenta, tube_overlap = [], 0.0
    for _ in range(chunks):
        out = dem3d_histories(2, 2, scene.beads.count)
        assert integrate_dem3d(s.model, x, run, out)[0] == STATUS_OK
        momenta.append(m_s * x.striker[1] + m @ x.vel[:, 1])
        assert not x.vel[:, [0, 2]].any()
        tube_overlap = max(tube_overlap, out.max_overlap[3])
    assert x.vel[-1, 1] < -0.1  # the last bead flies off below
    assert np.abs(np.array(momenta) - p0).max() <= 1e-12 * abs(p0)
    assert tube_overlap <= 1e-15


def test_a_free_ends_sensor_values_are_dem_fes_nan():
    """In the plane (guides.out_of_plane: fixed, the reduced curved scene, g = 0, the chain
    placed touching) a free end at dem3d-fe is dem-fe's free end (dem-fe with the exact
    lambda): the contact forces to 1e-6 of their peak (the projection's second-order
    geometry, as the wall end's reduction test; measured 1.4e-9), both sensor forces exactly
    0, the largest sensor overlap 0 on both, and every derived value dem-fe stores as NaN is
    NaN at dem3d-fe too, the sensor's (F_peak, arrival, window, impulse, energy, preload,
    peak time) among them: not zeros stored as ok."""
    keys = {**FREE, "solver__settle": False}
    scene = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane="fixed", **keys)
    flat = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                         guides__tube_angle="45 deg",
                         contact__sphere_cylinder_lambda=tube_lambda(scene), **keys)
    solid, planar = simulate(scene), simulate(flat)
    assert solid.dt == planar.dt
    h, g = solid.histories, planar.histories
    assert not h["sensor_force"].any() and not g["sensor_force"].any()
    f, c = h["contact_forces"], g["contact_forces"]
    assert f.shape == c.shape
    assert np.abs(f - c).max() <= 1e-6 * c.max()
    assert h["max_overlap"][OVERLAP_BEAD_SENSOR] == g["max_overlap"][OVERLAP_BEAD_SENSOR] == 0.0
    got = quantities.derive(h, quantities.AnalysisInputs.of_scene(scene), solid.model)
    want = quantities.derive(g, quantities.AnalysisInputs.of_scene(flat), planar.model)
    assert all(math.isnan(got[k]) for k in SENSOR_VALUES)
    both = [q.name for q in quantities.PER_RUN
            if q.applies_to(solid.model) and q.applies_to(planar.model)]
    assert {k for k in both if math.isnan(got[k])} == {k for k in both if math.isnan(want[k])}
    for k in both:
        if not math.isnan(want[k]):
            assert got[k] == pytest.approx(want[k], rel=1e-3, abs=1e-12), k


def test_a_free_end_changes_no_float_until_the_wall_would_push():
    """The face at -inf changes nothing the wall's face at rest does not: the free-end run
    and the wall run of the same straight chain (same dt) write every fast history bit for
    bit until the wall's first nonzero sensor force (the wave's arrival), then differ (the
    last bead leaves). The guards in core.dem3d (the cap's energies only with a cap, the
    sensor overlap's start) are on this path for both."""
    scene, solid, _line = _straight_pair()
    wall = simulate(scene.replace(far_end="wall"))
    f = wall.histories["sensor_force"]
    first = int(np.flatnonzero(f > 0.0)[0])
    assert first > 10
    for name, values in wall.histories.items():
        if wall.time_bases.get(name) == "t":
            assert np.array_equal(solid.histories[name][:first], values[:first]), name
    assert not np.array_equal(solid.histories["contact_forces"], wall.histories["contact_forces"])
