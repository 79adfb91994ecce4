"""The chain's inclination (gravity_angle) and the static precompression held on bead 1
(striker.precompression): docs/model.md sections 22 and 23 (issue 24 item 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain import analysis
from granchain.assembly import contact_positions
from granchain.core.dem2d import dem2d_forces, dem2d_work, mechanisms_of
from granchain.core.structs import Dem2dVelocities
from granchain.models import chain1d, dem, settle
from granchain.models.base import normal_contacts
from granchain.quantities import AnalysisInputs, derive
from granchain.schema import ConfigError
from tests.conftest import CONSERVATIVE, make_scene, reduced_scene

M_BEAD = 28.2e-3
SHORT = {"beads.count": 5, "solver.t_end": "0.3 ms", "solver.dt": "5 ns"}


def test_chain1d_at_an_angle_is_chain1d_in_g_cos_of_it():
    """issue 24 item 5: chain1d at 60 deg is, bit for bit, chain1d vertical in gravity
    g cos 60 deg (only the component along the chain acts), every history."""
    tilted = make_scene({**SHORT, "gravity_angle": "60 deg"}, mass=0.1)
    assert tilted.gravity_along == pytest.approx(9.81 * 0.5, rel=1e-12)
    upright = tilted.replace(gravity=tilted.gravity_along, gravity_angle=0.0)
    a, b = chain1d.simulate(tilted).histories, chain1d.simulate(upright).histories
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(np.asarray(a[key]), np.asarray(b[key]), equal_nan=True), key


def test_a_horizontal_chain_carries_no_preload_and_the_held_force_is_every_contacts():
    """issue 24 item 5: at 90 deg the sensor force at t = 0 is exactly 0 (no preload); with
    a precompression F0 every bead contact carries F0 at t = 0 (to 1e-9 of it: overlaps are
    differences of heights, rounded) and the analysis's preload is F0; vertical, contact c
    carries c m g + F0 and the preload is N m g + F0 (the sensor's static force, Psi-bar's
    baseline)."""
    flat = make_scene({**SHORT, "gravity_angle": "90 deg", "striker.impact_velocity": 0.3},
                      mass=0.1)
    assert flat.gravity_along == 0.0 and flat.gravity_lateral == 9.81
    assert chain1d.simulate(flat).histories["sensor_force"][0] == 0.0
    for angle, g in (("90 deg", 0.0), ("0 deg", 9.81)):
        scene = make_scene({**SHORT, "gravity_angle": angle, "striker.impact_velocity": 0.3,
                            "striker.precompression": "12 N"}, mass=0.1)
        res = chain1d.simulate(scene)
        forces = np.asarray(res.histories["contact_forces"])[0, 1:]
        want = 12.0 + g * M_BEAD * np.arange(1, 6)
        assert forces == pytest.approx(want, rel=1e-9)
        values = derive(res.histories, AnalysisInputs.of_scene(scene), "chain1d")
        assert values["preload_N"] == pytest.approx(want[-1], rel=1e-12)
        # the held force's work is in the balance: the run conserves energy to rounding
        assert abs(res.histories["energy_error"][-1]) < 1e-9 * res.meta["impact_energy_J"]


def test_dem2d_settles_an_inclined_precompressed_chain_on_its_lower_guide():
    """issue 24 item 5: a straight 5-bead chain in rigid guides (dem2d) at 30, 60 and 90 deg,
    with and without 5 N held on bead 1, settles with every bead pressed on the lower guide
    (x < 0), the guides' lateral reactions summing to m_total g sin(angle) and the sensor
    force to m_total g cos(angle) + F0 (equilibrium, within 1e-6)."""
    m_total = 5 * M_BEAD
    for angle, held in (("30 deg", "0 N"), ("60 deg", "5 N"), ("90 deg", "5 N")):
        scene = make_scene({**SHORT, "gravity_angle": angle, "striker.precompression": held,
                            "striker.impact_velocity": 0.3, "solver.model": "dem2d"},
                           mass=0.1)
        s = dem.setup(scene, "dem2d")
        x = dem.initial_state(s)
        diag = settle.settle(scene, s, x)
        assert diag["settle_negative_modes"] == 0
        assert (x.pos[:, 0] < 0).all()
        # the forces without the lateral weights: the guides' reactions (and the pairs',
        # which cancel), summed over the beads
        model = s.model._replace(bodies=s.model.bodies._replace(gravity_lateral=0.0))
        work = dem2d_work(5, s.frame.n_dof, model.guides)
        dem2d_forces(model, x, Dem2dVelocities(x.vel, x.spin, x.guide_vel), 0.0, work,
                     None, None, mechanisms_of(model))
        theta = scene.gravity_angle
        assert work.bead_force[:, 0].sum() == pytest.approx(
            m_total * 9.81 * math.sin(theta), rel=1e-6)
        assert work.normal_force[-1] == pytest.approx(
            m_total * 9.81 * math.cos(theta) + scene.striker.precompression, rel=1e-6, abs=1e-9)


def test_a_precompressed_chain_carries_sound_at_the_linearised_hertz_speed():
    """issue 24 item 5 (must show): a 60-bead uniform chain, g = 0, no damping, 20 N held on
    bead 1, struck by a half-bead striker at 2 mm/s (a pulse of 0.43-0.28 N, at most 2.2 % of
    F0, dispersing as it goes): its pulse
    crosses contacts 5-55 at the linearised Hertz sound speed c0 = 2R sqrt(k/m), k = (3/2)
    A^(2/3) F0^(1/3), within 2 % (measured 0.18 % fast). Arrival: the time the force minus
    its t = 0 value first reaches half of the leading pulse's amplitude (analysis.
    arrival_time at the level of analysis.leading_pulse): the pulse disperses on the linear
    chain, so its peak lags the front, and the derived wave_speed_m_s (from the peaks) is
    2.1 % slow, as the test states."""
    f0, n = 20.0, 60
    scene = make_scene({**CONSERVATIVE, "beads.count": n, "striker.impact_velocity": 0.002,
                        "striker.precompression": f"{f0} N", "solver.t_end": "3 ms"},
                       mass=0.5 * M_BEAD)
    a = normal_contacts(scene)[0][1]
    mat = scene.beads.material  # Hertz A of two equal spheres: (4/3) E* sqrt(R / 2)
    e_star = mat.youngs_modulus / (2 * (1 - mat.poisson_ratio**2))
    assert a == pytest.approx(4 / 3 * e_star * math.sqrt(scene.beads.radius / 2), rel=1e-12)
    c0 = 2 * scene.beads.radius * math.sqrt(1.5 * a ** (2 / 3) * f0 ** (1 / 3)
                                            / scene.beads.mass)
    res = chain1d.simulate(scene)
    t = np.asarray(res.histories["t"])
    forces = np.asarray(res.histories["contact_forces"])
    assert forces[0, 1:] == pytest.approx(f0, rel=1e-9)  # the settle's compressed chain
    _, amplitude = analysis.leading_pulses(t, forces)
    contacts = np.arange(forces.shape[1])
    inner = analysis.interior(contacts, n)
    assert np.nanmax(amplitude[inner]) < 0.025 * f0  # a small pulse on the preload
    arrival = np.array([analysis.arrival_time(t, forces[:, c], 0.5,
                                              peak=forces[0, c] + amplitude[c])
                        for c in contacts])
    x = np.asarray(contact_positions(scene))
    speed = analysis.wave_speed(x[inner], arrival[inner])
    assert speed / c0 == pytest.approx(1.0, abs=0.02)
    assert speed / c0 == pytest.approx(1.0018, abs=1e-3)
    peaks = derive(res.histories, AnalysisInputs.of_scene(scene), "chain1d")["wave_speed_m_s"]
    assert peaks / c0 == pytest.approx(0.979, abs=2e-3)  # the dispersed peak's lag


@pytest.mark.parametrize(("raw", "message"), [
    ({"gravity_angle": "100 deg"},
     "<config>: gravity_angle: expected an angle in [0, 90 deg], got '100 deg'"),
    ({"gravity_angle": 2},
     "<config>: gravity_angle: expected an angle in [0, 90 deg], got 2"),
    ({"striker.precompression": "-2 N"},
     "<config>: striker.precompression: expected a value >= 0, got '-2 N'"),
    ({"gravity_angle": "90 deg"},
     "<config>: striker.impact_velocity: expected a speed (auto = sqrt(2 g h) needs gravity "
     "> 0 along the chain), got 'auto'"),
])
def test_bad_angles_and_forces_are_refused_in_one_line(raw, message):
    """issue 24 item 5: an angle outside [0, 90 deg] (a bare number is radians), a negative
    precompression, and a free-fall speed on a horizontal chain: one line naming the key."""
    with pytest.raises(ConfigError) as err:
        make_scene(raw)
    assert str(err.value) == message


def test_the_defaults_keep_the_run_id():
    """issue 24 item 5: gravity_angle 0 and precompression 0 are out of the run id (every
    stored id kept: tests/test_run_ids.py pins the paper's); any other value is in it."""
    plain = make_scene({"striker.impact_velocity": 0.3}, mass=0.1)
    same = make_scene({"striker.impact_velocity": 0.3, "gravity_angle": "0 deg",
                       "striker.precompression": "0 N"}, mass=0.1)
    assert plain.run_id == same.run_id
    for raw in ({"gravity_angle": "10 deg"}, {"striker.precompression": "1 N"}):
        assert make_scene({"striker.impact_velocity": 0.3, **raw}, mass=0.1).run_id != plain.run_id


def test_the_integrators_and_the_levels_agree_on_an_inclined_precompressed_chain():
    """issue 24 item 5: a 5-bead chain at 30 deg with 8 N held on bead 1, struck at 0.3 m/s:
    chain1d's Verlet, DOPRI5 and Takahashi-Imada kernels (each takes the held force in its
    own accelerations) start from the same preload, 5 m g cos 30 deg + 8 N, and give the same
    sensor force within 1e-5 of its peak (measured 2e-6); dem2d (the beads pressed on the
    lower guide by g sin 30 deg, guide friction on) within 1e-3 (measured 1.1e-4); every
    run's energy account closes within 1e-5 of the impact energy."""
    raw = {"beads.count": 5, "solver.t_end": "0.4 ms", "gravity_angle": "30 deg",
           "striker.impact_velocity": 0.3, "striker.precompression": "8 N"}
    runs = {integrator: chain1d.simulate(make_scene(
        {**raw, "solver.integrator": integrator, "solver.model": "chain1d"}, mass=0.05))
        for integrator in ("verlet", "dopri5", "takahashi_imada")}
    runs["dem2d"] = dem.simulate(make_scene({**raw, "solver.model": "dem2d"}, mass=0.05),
                                 "dem2d")
    verlet = np.asarray(runs["verlet"].histories["sensor_force"])
    assert verlet[0] == pytest.approx(5 * M_BEAD * 9.81 * math.cos(math.pi / 6) + 8.0,
                                      rel=1e-9)
    for name, res in runs.items():
        force = np.asarray(res.histories["sensor_force"])
        assert force.shape == verlet.shape
        gap = float(np.abs(force - verlet).max() / verlet.max())
        assert gap < (1e-3 if name == "dem2d" else 1e-5), name
        assert abs(res.histories["energy_error"][-1]) < 1e-5 * res.meta["impact_energy_J"]


def test_soft_guides_settle_a_tilted_precompressed_curved_chain():
    """issue 24 item 5: the reduced curved chain in soft PTFE guides (dem-fe, the settle's
    load-step continuation) tilted 30 and 90 deg with 2 N held on bead 1 settles to a
    minimum of the energy (no negative mode) with its end beads pushed towards the lower
    (-x) guide; horizontal, the sensor's static force is the held force within 1e-4 (the
    weight acts across the chain; measured 1.1e-5, the curved guides' share); the impact
    run closes its energy account within 1e-5 of the impact energy."""
    for angle in ("30 deg", "90 deg"):
        scene = reduced_scene("dem-fe", gravity_angle=angle, striker__precompression="2 N",
                              striker__impact_velocity=0.3)
        s = dem.setup(scene, "dem-fe")
        x = dem.initial_state(s)
        upright = dem.initial_state(dem.setup(scene.replace(gravity_angle=0.0), "dem-fe"))
        diag = settle.settle(scene, s, x)
        settle.settle(scene.replace(gravity_angle=0.0), dem.setup(
            scene.replace(gravity_angle=0.0), "dem-fe"), upright)
        assert diag["settle_negative_modes"] == 0
        assert x.pos[0, 0] < upright.pos[0, 0] and x.pos[-1, 0] < upright.pos[-1, 0]
        res = dem.simulate(scene, "dem-fe")
        if angle == "90 deg":
            assert res.histories["sensor_force"][0] == pytest.approx(2.0, rel=1e-4)
        assert abs(res.histories["energy_error"][-1]) < 1e-5 * res.meta["impact_energy_J"]
