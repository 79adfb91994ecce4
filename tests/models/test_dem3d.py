"""The dem3d-fe level (models/dem3d.py; docs/model.md section 15.11; issue 26 items 1-4): its
choice by auto, its refusals at config load, its reduction to dem-fe, the symmetric scene,
the interference, the imperfection, the strain energy by mechanism and the sensor cap. The
contract every level keeps (energy, equilibrium, failures) is tests/models/test_contract.py's."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from granchain import quantities
from granchain.assembly import assemble
from granchain.energy import key
from granchain.histories import declared
from granchain.models import dem, dem3d
from granchain.models.base import SimulationError, simulate
from granchain.models.dem3d_setup import placed_state, tube_lambda
from granchain.models.dem3d_setup import settle as settle_3d
from granchain.models.settle import settle as settle_2d
from granchain.scene import impact_energy, level_for
from tests.scenes import (
    CONSERVATIVE,
    FRICTIONLESS,
    LIGHT,
    REDUCED_OFFSET,
    make_scene,
    reduced_scene,
    refusal,
)

HOLDER = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
PARTS = ("energy_guide_axial", "energy_guide_torsion", "energy_guide_bending_in_plane",
         "energy_guide_bending_out_of_plane")


@pytest.mark.parametrize(("overrides", "offset", "level"), [
    ({}, 40.5e-3, "dem-fe"),
    ({"guides.out_of_plane": "free"}, 40.5e-3, "dem3d-fe"),
    ({"guides.clearance": "-5 um"}, 40.5e-3, "dem3d-fe"),
    ({"beads.out_of_plane.amplitude": "2 um"}, 40.5e-3, "dem3d-fe"),
    ({"guides.rigid": True, "guides.out_of_plane": "free"}, 40.5e-3, "dem3d-fe"),
    ({}, 0.0, "chain1d"),
    ({"guides.out_of_plane": "free"}, 0.0, "dem3d-fe"),
    # issue 26 item 4: the sensor cap leaves the choice as it was, and runs at dem3d-fe
    ({"sensor.stiffness": "1 kN/um", "sensor.cap_mass": "5.2 g"}, 40.5e-3, "dem-fe"),
    ({"sensor.stiffness": "1 kN/um", "sensor.cap_mass": "5.2 g",
      "guides.out_of_plane": "free"}, 40.5e-3, "dem3d-fe"),
])
def test_auto_picks_dem3d_fe_only_where_the_scene_leaves_the_plane(overrides, offset, level):
    """issue 26 item 3: auto takes the 3-D holder only for a scene that needs it (tubes free
    out of the plane, an interference, an out-of-plane imperfection), else the cheaper
    levels as before, for the same four-tube holder."""
    scene = make_scene({**HOLDER, **overrides}, mass=LIGHT, offset=offset)
    assert level_for(scene).name == level


@pytest.mark.parametrize(("overrides", "message"), [
    ({**HOLDER, "guides.out_of_plane": "free", "solver.model": "dem-fe"},
     "guides.out_of_plane: expected fixed with solver.model dem-fe (only dem3d-fe models it), "
     "got 'free'"),
    ({**HOLDER, "guides.clearance": "-5 um", "solver.model": "dem-fe"},
     "guides.clearance: expected a clearance >= 0 with solver.model dem-fe (only dem3d-fe "
     "models it): a negative one is an interference of the 3-D holder, got '-5 um'"),
    ({**HOLDER, "guides.clearance": "-1 mm"},
     "guides.clearance: expected an interference shallower than 311.9 um "
     "(solver.max_overlap_ratio of a bead's R_eq on one tube), got '-1 mm'"),
    ({**HOLDER, "beads.out_of_plane.amplitude": "0.5 mm"},
     "beads.out_of_plane.amplitude: expected an amplitude below 441.1 um (a bead moved out of "
     "the plane by A sinks A sin(guides.tube_angle) - guides.clearance into the tubes on that "
     "side: past solver.max_overlap_ratio of its R_eq there), got '0.5 mm'"),
    ({"guides.out_of_plane": "free"},
     "guides.tubes_per_side: expected 2 (the four tubes at the corners of a square with "
     "guides.tube_angle: 45 deg) on dem3d-fe (one tube a side in the bending plane holds no "
     "bead out of it: a bead moved along z only opens its contacts), got 1 "
     "(the default)"),
    ({**HOLDER, "guides.out_of_plane": "free", "guides.tubes_per_side": 4},
     "guides.tubes_per_side: expected 2 (the four tubes at the corners of a square with "
     "guides.tube_angle: 45 deg) on dem3d-fe (the 3-D holder places each tube, and a side's "
     "third tube would lie in one at +-guides.tube_angle: no key gives a second pair its own "
     "angle), got 4"),
    ({**HOLDER, "guides.out_of_plane": "free", "solver.integrator": "dopri5"},
     "solver.integrator: expected verlet on dem3d-fe (the 3-D holder's kernel is Verlet's), "
     "got 'dopri5'"),
    # issue 26 item 1: the top slider runs at dem3d-fe; the config's slider checks hold there
    ({**HOLDER, "guides.out_of_plane": "free", "guides.top_slide_force": "5 N",
      "guides.top_fixed": ["lateral", "axial"]},
     "guides.top_slide_force: expected null with guides.top_fixed holding axial (a slider "
     "along the guide axis needs a top end free axially: drop axial from top_fixed), got "
     "'5 N'"),
    # issue 26 item 4: the sensor cap runs at dem3d-fe; the config's sensor checks hold there
    ({**HOLDER, "guides.out_of_plane": "free", "sensor.stiffness": "1 kN/um"},
     "sensor.stiffness: expected sensor.cap_mass as well (the transducer is a cap of mass "
     "sensor.cap_mass on a spring sensor.stiffness), or neither, got '1 kN/um'"),
    ({**HOLDER, "guides.out_of_plane": "free", "sensor.stiffness": "1 kN/um",
      "sensor.cap_mass": "5.2 g", "far_end": "free"},
     "sensor.stiffness: expected null with far_end: free (a free end has no sensor face to "
     "carry a cap), got '1 kN/um'"),
    # a mode the 21 beads do not resolve: k = N - 1 is zero at every bead of a straight chain
    # (1.4 % of the amplitude on the reduced curved chain's 5 beads), stored under the amplitude
    ({**HOLDER, "beads.out_of_plane.amplitude": "1 um", "beads.out_of_plane.mode": 20},
     "beads.out_of_plane.mode: expected at most beads.count - 2 = 19 half-waves (sin(k pi s / "
     "H) at the 21 bead centres: k = 20 is zero at every bead of a straight chain, and a "
     "higher k repeats a lower one), got 20"),
    # a loose holder whose uniform beads pass between a side's two tubes (was: the settle's
    # "no static equilibrium found opening the 576 um clearance", unsettled stored as ok)
    ({**HOLDER, "guides.out_of_plane": "free", "guides.tube_angle": "80 deg",
      "guides.clearance": "0.1 mm"},
     "guides.clearance: expected a clearance below (R + R_G)(1 / sin(theta) - 1) cos(theta) = "
     "0.04254 mm at guides.tube_angle 80 deg (wider, every bead passes between a side's two "
     "tubes, out of the holder), which no level models, got '0.1 mm'"),
])
def test_what_dem3d_fe_does_not_model_is_refused_at_load_in_one_line(overrides, message):
    """issue 26 items 2-3: one line naming the key, what was expected and what was given."""
    assert refusal(overrides, mass=LIGHT, offset=40.5e-3) == "<config>: " + message


def test_the_holders_bounds_on_a_mode_and_a_clearance_are_where_the_geometry_puts_them():
    """beads.out_of_plane.mode: k = N - 2 loads and moves a bead by the full amplitude; k =
    N - 1 (refused) is zero at every bead of the straight chain. guides.clearance on uniform
    beads at 45 deg: below the bound a bead is held (R + R_G above d sin(theta), d = R + R_G +
    c / cos(theta)), at 4.7 mm it is refused and would pass between a side's two tubes."""
    from granchain.geometry3d import build_holder

    n, amplitude = 21, 1e-6
    scene = make_scene({**HOLDER, "beads.out_of_plane.amplitude": "1 um",
                        "beads.out_of_plane.mode": n - 2}, mass=LIGHT)
    assert scene.beads.out_of_plane.mode == n - 2
    for mode, peak in ((n - 2, amplitude), (n - 1, 0.0)):
        holder = build_holder("sine", 0.0, n, 9.53e-3, 6.35e-3, 0.0, 8, 2, np.pi / 4,
                              amplitude, mode)
        assert np.abs(holder.beads[:, 2]).max() == pytest.approx(peak, abs=1e-18)
    reach, sin = 9.53e-3 + 6.35e-3, np.sin(np.pi / 4)
    held = make_scene({**HOLDER, "guides.out_of_plane": "free", "guides.clearance": "4.6 mm"},
                      mass=LIGHT)
    assert reach > (reach + held.guides.clearance / held.guides.tube_cos) * sin
    assert reach <= (reach + 4.7e-3 / np.cos(np.pi / 4)) * sin
    assert refusal({**HOLDER, "guides.out_of_plane": "free", "guides.clearance": "4.7 mm"},
                   mass=LIGHT).startswith("<config>: guides.clearance: expected a clearance "
                                          "below (R + R_G)(1 / sin(theta) - 1) cos(theta) = "
                                          "4.651 mm at guides.tube_angle 45 deg")


def _in_plane_scenes(**overrides) -> tuple:
    """(dem3d-fe's, dem-fe's) scene of ``_in_plane_pair``."""
    scene = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane="fixed", **FRICTIONLESS,
                          **overrides)
    flat = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                         guides__tube_angle="45 deg",
                         contact__sphere_cylinder_lambda=tube_lambda(scene), **FRICTIONLESS,
                         **overrides)
    return scene, flat


@functools.cache
def _in_plane_pair(**overrides) -> tuple:
    """dem-fe and dem3d-fe (guides.out_of_plane: fixed, the tubes held in their planes) on
    the reduced four-tube scene, frictionless, settled, at the light striker; dem-fe with
    the 3-D holder's exact lambda = R_eq / R; ``overrides`` (config keys, reduced_scene's
    spelling) on both."""
    scene, flat = _in_plane_scenes(**overrides)
    return scene, simulate(flat), simulate(scene)


def _assert_in_plane_is_dem_fe(flat, solid) -> np.ndarray:
    """The in-plane pair's bounds: dem3d-fe's sensor force within 1e-6 of dem-fe's peak and
    its guides' deflection within 1 %; returns dem3d-fe's deflection history."""
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert f.shape == g.shape
    assert np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = flat.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    return e


def test_the_level_in_the_plane_is_dem_fe_within_the_projections_error():
    """issue 26 must-show: a symmetric in-plane scene with the tubes' out-of-plane motion
    suppressed equals dem-fe with tubes_per_side 2 at 45 deg, each settled by its own Newton
    continuation, at the same dt: the sensor force to 1e-6 of its peak over the run
    (measured 8.4e-8: the projection's second-order geometry, docs/model.md 15.8, and the
    two settles' residuals of 5e-9 bead weights), the guides' deflection to 1 %; the tubes
    neither twist nor bend out of their planes (exactly 0), and the beads leave the plane
    by round-off only (the settle's; measured 4e-17 m)."""
    scene, flat, solid = _in_plane_pair()
    assert (flat.model, solid.model) == ("dem-fe", "dem3d-fe") and flat.dt == solid.dt
    _assert_in_plane_is_dem_fe(flat, solid)
    h = solid.histories
    assert np.abs(h["energy_guide_torsion"]).max() == 0.0
    assert np.abs(h["energy_guide_bending_out_of_plane"]).max() == 0.0
    assert np.abs(h["guide_deflection_out_of_plane"]).max() == 0.0
    assert np.abs(h["bead_out_of_plane"]).max() <= 1e-12 * scene.beads.radius


def test_in_the_plane_a_tilted_chain_is_dem_fe_tilted():
    """docs/model.md section 22 (gravity_angle at dem3d-fe): the in-plane pair above tilted
    by 30 deg (gravity g cos 30 deg along the chain, g sin 30 deg across it towards -x, the
    beads' Dem3dModel.gravity_lateral) is dem-fe's tilted chain with tubes_per_side 2 at
    45 deg and the same lambda, each settled by its own continuation (the lateral weights
    ramped with the axial ones), at the same dt: the sensor force within 1e-6 of its peak,
    the guides' deflection within 1 % (the reduction's bounds; measured 9.2e-8 and 7.4e-4),
    both runs' accounts within the contract's 2e-5 of the impact energy (7.6e-6, the
    lateral weights' work in it). The settled beads agree:
    every centre (x and y) within 1e-9 m of dem-fe's (measured 5.0e-10 m), in the plane to
    round-off, every bead moved towards the lower (-x) tubes from where the vertical chain
    settles by over 1e-6 m (measured 1.2-5.8e-6 m); the settle with the lateral part
    dropped (the kernel before it) misses dem-fe's x by over 1e-6 m (measured 5.6e-6 m)."""
    scene, flat_scene = _in_plane_scenes(gravity_angle="30 deg")
    _scene, flat, solid = _in_plane_pair(gravity_angle="30 deg")
    assert scene.gravity_lateral == pytest.approx(0.5 * scene.gravity, rel=1e-12)
    assert flat.dt == solid.dt
    _assert_in_plane_is_dem_fe(flat, solid)
    for run in (flat, solid):
        assert np.abs(run.histories["energy_error"]).max() <= 2e-5 * run.meta["impact_energy_J"]
    # the settled states (each level's settle cache holds them: the runs' own)
    s2 = dem.setup(flat_scene, "dem-fe")
    x2 = dem.initial_state(s2)
    settle_2d(flat_scene, s2, x2)
    s3 = dem3d.setup(scene)
    x3 = placed_state(scene, s3)
    settle_3d(scene, s3, x3)
    assert np.abs(x3.pos[:, :2] - x2.pos).max() < 1e-9
    assert np.abs(x3.pos[:, 2]).max() < 1e-12 * scene.beads.radius
    upright = scene.replace(gravity_angle=0.0)
    s0 = dem3d.setup(upright)
    x0 = placed_state(upright, s0)
    settle_3d(upright, s0, x0)
    assert (x3.pos[:, 0] - x0.pos[:, 0] < -1e-6).all()
    dropped = dataclasses.replace(s3, model=s3.model._replace(gravity_lateral=0.0))
    xd = placed_state(scene, dropped)
    settle_3d(scene, dropped, xd)
    assert np.abs(xd.pos[:, 0] - x2.pos[:, 0]).max() > 1e-6


def test_in_the_plane_consistent_tubes_are_dem_fe_with_consistent_guides():
    """issue 26 item 1: guides.mass_matrix: consistent on both levels (dem3d-fe refused it
    before; its tubes' M now core.mass3d's banded factor): the in-plane scene is dem-fe's
    within the lumped reduction's bounds (the sensor force to 1e-6 of its peak, the
    deflection to 1 %; measured 8.4e-8 and 7.7e-4, as lumped), at the same dt, the first
    bending frequency (the t_end's mode, eigh with the consistent M) to 1e-9 (measured
    1.5e-12), and the tubes stay in their planes exactly; the consistent run is not the
    lumped one (its mode 0.2 % higher, its deflection 0.4 % apart)."""
    scene, flat, solid = _in_plane_pair(guides__mass_matrix="consistent")
    assert (flat.meta["mass_matrix"], solid.meta["mass_matrix"]) == ("consistent",) * 2
    assert flat.dt == solid.dt
    mode = "guide_first_bending_frequency_Hz"
    assert solid.meta[mode] == pytest.approx(flat.meta[mode], rel=1e-9)
    assert solid.meta[mode] > 1.001 * _in_plane_pair()[2].meta[mode]
    e = _assert_in_plane_is_dem_fe(flat, solid)
    h = solid.histories
    assert np.abs(h["energy_guide_bending_out_of_plane"]).max() == 0.0
    assert np.abs(h["guide_deflection_out_of_plane"]).max() == 0.0
    lumped = _in_plane_pair()[2].histories["guide_deflection"]
    assert np.abs(lumped - e).max() > 1e-3 * np.abs(e).max()


def test_the_dissipation_by_contact_type_is_dem_fes_in_the_plane():
    """issue 26 item 4: the energy account by contact type (granchain.energy; run meta
    dissipated_<channel>_<type>_J) on the in-plane pair: the chain's contacts' normal
    dashpots dissipate what dem-fe's do to 1e-5 (measured 7e-7), the bead-tube ones to 1e-3
    (measured 5.2e-4: the projection's share, as the guides' deflection's 1 %), and the
    frictionless pair dissipates nothing tangentially on either level."""
    _scene, flat, solid = _in_plane_pair()
    for contact, bound in (("striker_bead", 1e-5), ("bead_bead", 1e-5), ("bead_sensor", 1e-5),
                           ("bead_guide", 1e-3)):
        x, y = flat.meta[key("normal", contact)], solid.meta[key("normal", contact)]
        assert x > 0.0 and abs(y - x) <= bound * x
        for channel in ("tangential", "sliding"):
            assert flat.meta[key(channel, contact)] == solid.meta[key(channel, contact)] == 0


def test_the_dissipation_by_contact_type_sums_to_each_channels_total():
    """issue 26 item 4: with friction on, in free tubes, each channel's split over the four
    contact types sums to the channel's dissipated energy at the last sample to rounding
    (1e-12), and the bead-tube contacts take a share of every channel."""
    _scene, run = _free(REDUCED_OFFSET, guides__out_of_plane="free",
                        contact__friction__steel_steel=0.3, contact__friction__steel_guide=0.3)
    types = ("striker_bead", "bead_bead", "bead_sensor", "bead_guide")
    for channel in ("normal", "tangential", "sliding"):
        total = run.histories[f"energy_dissipated_{channel}"][-1]
        parts = [run.meta[key(channel, c)] for c in types]
        assert total > 0.0 and abs(sum(parts) - total) <= 1e-12 * total
        assert run.meta[key(channel, "bead_guide")] > 0.0


VISCO = {"guides__material": "ptfe_viscoelastic"}


def test_in_the_plane_viscoelastic_tubes_are_dem_fe_with_viscoelastic_guides():
    """issue 26 item 4: the in-plane pair of the reduction test above with ptfe_viscoelastic
    tubes (each level's Maxwell arms: core.prony on dem-fe's side beams, core.prony3d on each
    3-D tube, both built with E_inf): the sensor force agrees to 1e-6 of its peak (the
    elastic pair's tolerance; measured 9.3e-8), the deflection to 1 % (measured 6.5e-4),
    and the arms' dissipation, stored as energy_dissipated_viscoelastic on t_guide, to 5e-3
    of its end value (measured 2.1e-3: the projection's geometry, as the strain energy's
    1.9e-3); the tubes still neither twist nor bend out of their planes."""
    scene, flat, solid = _in_plane_pair(**VISCO)
    assert flat.dt == solid.dt
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert f.shape == g.shape and np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = flat.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    p, q = (r.histories["energy_dissipated_viscoelastic"] for r in (flat, solid))
    assert solid.time_bases["energy_dissipated_viscoelastic"] == "t_guide"
    assert p.shape == q.shape and q[0] == 0.0 and p[-1] > 1e-4 * impact_energy(scene)
    assert np.abs(p - q).max() <= 5e-3 * p[-1]
    h = solid.histories
    assert np.abs(h["energy_guide_torsion"]).max() == 0.0
    assert np.abs(h["energy_guide_bending_out_of_plane"]).max() == 0.0


def test_viscoelastic_free_tubes_book_their_arms_and_close_the_account():
    """issue 26 item 4: the reduced curved chain in four free ptfe_viscoelastic tubes: the
    arms dissipate (energy_dissipated_viscoelastic non-decreasing from 0, over 1e-3 of the
    impact energy; measured 2.1e-3) and the account, their dissipation booked and their
    stored energy in energy_guide_strain, closes within the contract's bound, 2e-5 of the
    impact energy (measured 8.6e-6, as the elastic run's): over 50 times below what
    the arms took. The strain energy's four parts, the arms' by mechanism included, sum to
    energy_guide_strain (1e-12)."""
    scene = reduced_scene("dem3d-fe", **VISCO)
    h = simulate(scene).histories
    e_in = impact_energy(scene)
    lost = h["energy_dissipated_viscoelastic"]
    assert lost[0] == 0.0 and np.all(np.diff(lost) >= 0.0) and lost[-1] > 1e-3 * e_in
    assert np.abs(h["energy_error"]).max() <= 2e-5 * e_in < 2e-2 * lost[-1]
    strain = h["energy_guide_strain"]
    assert np.abs(sum(h[p] for p in PARTS) - strain).max() <= 1e-12 * strain.max()


@functools.cache
def _free(offset: float, **overrides) -> tuple:
    scene = reduced_scene("dem3d-fe", offset=offset, **{**FRICTIONLESS, **overrides})
    return scene, simulate(scene)


def test_a_symmetric_scene_in_free_tubes_stays_in_the_plane_and_the_tubes_spread():
    """issue 26 must-show: the curved chain in four free tubes, symmetric about its plane,
    stays in the plane to round-off (|z| below 1e-12 of the radius; measured 5e-17 m); its
    tubes spread out of their planes (bending out of the plane, and twist) while the side's
    mean stays in it; the strain energy's four parts sum to energy_guide_strain (1e-12)."""
    scene, run = _free(REDUCED_OFFSET)
    h = run.histories
    assert np.abs(h["bead_out_of_plane"]).max() <= 1e-12 * scene.beads.radius
    assert np.abs(h["guide_deflection_out_of_plane"]).max() <= 1e-12 * scene.beads.radius
    strain = h["energy_guide_strain"]
    assert np.abs(sum(h[p] for p in PARTS) - strain).max() <= 1e-12 * strain.max()
    assert h["energy_guide_bending_out_of_plane"].max() > 0.1 * strain.max()
    assert h["energy_guide_torsion"].max() > 0.0


def test_an_interference_squeezes_every_bead_and_the_tubes_carry_part_of_the_weight():
    """issue 26 item 2: a straight chain in four free tubes set 5 um into every bead
    (guides.clearance: -5 um), frictionless: the settled squeeze holds elastic energy in
    the bead-tube contacts at t = 0 (the Hertz energy of 4 N contacts at about 5 um), and
    with the tubes bowed out between their held ends the sensor carries the chain's weight
    less what the tubes' slopes take (between 0 and 1e-3 of it; measured 1.4e-4). Without
    the interference the sensor carries the weight to the settle's residual."""
    for clearance, low, high in (("0 um", -1e-8, 1e-8), ("-5 um", -1e-3, 0.0)):
        scene, run = _free(0.0, guides__clearance=clearance)
        weight = assemble(scene).mass[1:].sum() * scene.gravity_along
        share = run.histories["sensor_force"][0] / weight - 1.0
        assert low <= share <= high, clearance
    squeezed = _free(0.0, guides__clearance="-5 um")[1].histories["energy_contact"][0]
    placed = _free(0.0, guides__clearance="0 um")[1].histories["energy_contact"][0]
    assert squeezed > 20 * placed


def test_an_imperfection_starts_as_its_profile_and_its_growth_is_reported():
    """issue 26 items 2 and 5: beads.out_of_plane (1 um, the half-sine) is the beads' z at
    t = 0 on the settled chain, exactly amplitude sin(pi s / H) (the end beads 0 to
    round-off); the derived out_of_plane_growth is max |z| over the amplitude (>= 1)."""
    scene, run = _free(REDUCED_OFFSET, beads__out_of_plane__amplitude="1 um")
    z0 = run.histories["bead_out_of_plane"][0]
    assert z0.max() == pytest.approx(1e-6, rel=1e-9)
    assert abs(z0[0]) < 1e-15 and abs(z0[-1]) < 1e-15
    derived = quantities.derive(run.histories, quantities.AnalysisInputs.of_scene(scene),
                                run.model)
    assert derived["out_of_plane_growth"] == pytest.approx(
        np.abs(run.histories["bead_out_of_plane"]).max() / 1e-6, rel=1e-12)
    assert derived["out_of_plane_growth"] >= 1.0


def test_the_bead_tube_diagnostics_are_one_tubes_own_contact():
    """issue 26 (docs/validity.md, "The 3-D holder"): on dem3d-fe the bead_guide contact
    kind the validity checks read is one tube's: approach 1 (the overlap is the tube's own),
    R_eff the exact elliptical R_eq (lambda 0.6546) and the ellipse's pressure radius; the
    same holder on dem-fe keeps the projection's cos(theta) and lambda R."""
    from granchain.core import elliptic_hertz
    from granchain.models.base import contact_kinds

    solid = make_scene({**HOLDER, "guides.out_of_plane": "free"}, mass=LIGHT, offset=40.5e-3)
    flat = make_scene(HOLDER, mass=LIGHT, offset=40.5e-3)
    curvatures = elliptic_hertz.sphere_on_tube_curvatures(solid.beads.radius,
                                                          solid.guides.radius)
    kind = contact_kinds(solid)[3]
    assert kind.name == "bead_guide" and kind.approach == 1.0
    assert kind.radius == pytest.approx(tube_lambda(solid) * solid.beads.radius, rel=1e-12)
    assert kind.pressure_radius == pytest.approx(elliptic_hertz.pressure_radius(*curvatures),
                                                 rel=1e-12)
    projected = contact_kinds(flat)[3]
    assert projected.approach == pytest.approx(np.cos(np.radians(45.0)), rel=1e-12)
    assert projected.radius == pytest.approx(0.656 * flat.beads.radius, rel=1e-12)


def test_the_state_histories_are_the_runs_own_values():
    """issue 26 item 4 (state histories on dem3d-fe): at solver.state_sample_rate the beads'
    x, y, z and every contact's normal force are the run's: the contact forces at t_state are
    contact_forces' rows there bit for bit, the beads' z those of bead_out_of_plane at the
    common times, and the right tubes' mid-height nodes of tube_displacement give
    guide_deflection and guide_deflection_out_of_plane there (their mean less the first
    value, to 1e-12 of the largest)."""
    scene = reduced_scene("dem3d-fe", solver__state_sample_rate="200 kHz",
                          beads__out_of_plane__amplitude="2 um", **FRICTIONLESS)
    run = simulate(scene)
    h = run.histories
    t, ts, tg = h["t"], h["t_state"], h["t_guide"]
    assert h["bead_position"].shape == (ts.size, scene.beads.count, 3)
    every = int(round((ts[1] - ts[0]) / (t[1] - t[0])))
    assert np.array_equal(h["contact_normal_force"], h["contact_forces"][::every])
    common, in_state, in_guide = np.intersect1d(np.round(ts / run.dt), np.round(tg / run.dt),
                                                return_indices=True)
    assert common.size > 3
    assert np.array_equal(h["bead_position"][in_state, :, 2], h["bead_out_of_plane"][in_guide])
    from granchain.models.dem3d import setup

    s = setup(scene)
    right = [k for k, line in enumerate(s.holder.tubes) if line.side > 0]
    d = h["tube_displacement"]
    for axis, name in ((0, "guide_deflection"), (2, "guide_deflection_out_of_plane")):
        node = [int(np.argmin(np.abs(s.tubes[k].nodes[:, 1] - 0.5 * s.holder.top)))
                for k in right]
        mean = np.mean([d[:, k, j, axis] for k, j in zip(right, node, strict=True)], axis=0)
        mine = (mean - mean[0])[in_state]
        stored = h[name][in_guide]
        assert np.abs(mine - stored).max() <= 1e-12 * max(np.abs(stored).max(), 1e-30), name


def test_converge_compares_dem_fe_against_dem3d_fe_on_one_scene():
    """issue 26 item 3: on the four-tube holder in the plane (guides.out_of_plane: fixed)
    converge's model axis runs dem-fe (the default) against dem3d-fe (the reference, the
    fuller model): the peak force within 1e-4 (measured 3e-6: lambda 0.656 against the exact
    0.6546 and the tubes' circumferential friction, docs/model.md 15.8), the maximum
    deflection within 5 % (1.2 %)."""
    from granchain.converge import run_ladder

    scene = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                          guides__tube_angle="45 deg")
    table = run_ladder(scene, axes=("model",)).set_index("setting")
    assert list(table.index) == ["dem-fe", "dem3d-fe"] and (table["status"] == "ok").all()
    assert bool(table.loc["dem3d-fe", "reference"]) and bool(table.loc["dem-fe", "default"])
    assert 0.0 < table.loc["dem-fe", "err_peak_force_N"] < 1e-4
    assert 0.0 < table.loc["dem-fe", "err_max_deflection_m"] < 5e-2


# --- the sensor cap on its spring (docs/model.md sections 2.6 and 15.11) ---------------------

CAP = {"sensor__stiffness": "1 kN/um", "sensor__cap_mass": "5.2 g"}  # PCB 208C class


@functools.cache
def _straight_pair(settle: bool) -> tuple:
    """dem3d-fe (four rigid tubes, free out of the plane) and chain1d on the same straight
    reduced chain with the cap, at the same dt (their auto dt differ)."""
    keys = {**CAP, "solver__dt": "50 ns", "solver__settle": settle}
    solid = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True, **keys)
    line = reduced_scene("chain1d", **keys)
    return solid, simulate(solid), simulate(line)


@pytest.mark.parametrize(("settle", "bound"), [(False, 1e-11), (True, 3e-10)])
def test_a_straight_chain_on_the_cap_in_rigid_tubes_is_chain1d(settle, bound):
    """issue 26 item 4: a straight chain in four rigid tubes on the sensor cap at dem3d-fe is
    chain1d with the same cap on the same scene: sensor_force and sensor_signal to ``bound``
    of their peaks at the same dt. Unsettled (gravity on, the chain placed touching):
    round-off only (measured 2e-12). Settled: the two settles' difference (chain1d's closed
    form, the 3-D Newton to the residual dem-fe's reaches, 1.5e-8 bead weights on the cap;
    measured 1.2e-10). The cap starts compressed by the chain's weight, w0 = -F0 / k_s."""
    scene, solid, line = _straight_pair(settle)
    assert (solid.model, line.model) == ("dem3d-fe", "chain1d") and solid.dt == line.dt
    for name in ("sensor_force", "sensor_signal"):
        f, g = solid.histories[name], line.histories[name]
        assert f.shape == g.shape
        assert np.abs(f - g).max() <= bound * g.max(), name
    h = solid.histories
    assert h["sensor_signal"].max() > 100 * abs(h["sensor_signal"][0])  # the wave reached it
    if settle:
        weight = assemble(scene).mass[1:].sum() * scene.gravity_along
        assert h["sensor_force"][0] == pytest.approx(weight, rel=1e-8)
        assert solid.meta["settle_sensor_cap_m"] == pytest.approx(
            -h["sensor_force"][0] / scene.sensor_stiffness, rel=1e-9)
        assert h["sensor_signal"][0] == pytest.approx(h["sensor_force"][0], rel=1e-9)


CONSISTENT = {"guides.mass_matrix": "consistent", "guides.rayleigh_alpha": 50.0}


@pytest.mark.parametrize(("overrides", "bound"), [
    ({}, 2e-5), (CONSERVATIVE, 1e-6), (CONSISTENT, 2e-5),
    ({**CONSERVATIVE, "guides.mass_matrix": "consistent"}, 1e-6)])
def test_the_energy_account_closes_with_the_cap(overrides, bound):
    """issue 26 item 4: the curved chain in four free tubes on the cap (damping, friction,
    gravity and the settle on; and conservative): the cap's kinetic and spring energy are in
    energy_kinetic and energy_contact, and the account closes within the contract's bound
    (tests/models/test_contract.py, 2e-5 of the impact energy; measured 5.6e-7) and within
    Verlet's accuracy for the conservative run (as tests/test_sensor.py's 2-D levels).
    issue 26 item 1: the same with consistent tube mass (measured 5.6e-7 and 4.8e-7 again),
    settled, with everything on also Rayleigh alpha M u' on the consistent M (booking 5.9e-4
    of the impact energy)."""
    keys = {**CAP, **{k.replace(".", "__"): v for k, v in overrides.items()}}
    scene = reduced_scene("dem3d-fe", **keys)
    run = simulate(scene)
    h = run.histories
    terms = [v for k, v in h.items() if declared(k).energy]
    account = np.sum(terms, axis=0)
    e_in = run.meta["impact_energy_J"]
    assert np.abs(account - account[0]).max() <= bound * e_in
    np.testing.assert_allclose(h["energy_error"], account - account[0], rtol=0,
                               atol=1e-12 * e_in)
    assert h["sensor_signal"].shape == h["sensor_force"].shape
    assert h["sensor_signal"].max() > 0.5 * h["sensor_force"].max()  # the cap was driven
    if overrides is CONSISTENT:
        assert h["energy_dissipated_structural"].max() > 1e-4 * e_in


@pytest.mark.parametrize(("overrides", "bound"), [
    ({}, 1e-9),
    ({"gravity": 0.0, "striker__impact_velocity": 0.443}, 1e-9),
    (CAP, 1e-8)], ids=["vertical", "g = 0", "cap"])
def test_a_precompressed_chain_settles_with_every_contact_carrying_the_held_force(
        overrides, bound):
    """issue 26 item 4 (striker.precompression, docs/model.md section 23): a straight chain
    in four rigid tubes with F0 = 12 N held on bead 1 settles (the 3-D settle: F0 ramped
    with gravity; at g = 0 under F0 alone, its residual's scale F0) with every bead contact
    c carrying F0 + c m g at t = 0, and the analysis's preload (preload_N, the sensor's
    static force) N m g + F0: to ``bound`` (the settles' own, as the straight chain's
    stack and the cap's: measured 1.2e-10 under gravity and 1.3e-10 at g = 0 on the fixed
    face, 1.4e-9 on the cap, whose rounds end at 6e-8 bead weights). On the cap its settled
    compression is w0 = -(N m g + F0) / k_s and the transducer's signal starts at it (both
    1.0e-9). The run's energy account, the held force's work in it, closes within the
    contract's bound (2e-5 of the impact energy; measured 7.0e-6 at most, damping on)."""
    held = 12.0
    scene = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True,
                          striker__precompression=f"{held} N", **overrides)
    run = simulate(scene)
    h = run.histories
    m = assemble(scene).mass[1]
    want = held + scene.gravity_along * m * np.arange(1, scene.beads.count + 1)
    assert h["contact_forces"][0, 1:] == pytest.approx(want, rel=bound)
    got = quantities.derive(h, quantities.AnalysisInputs.of_scene(scene), run.model)
    assert got["preload_N"] == pytest.approx(want[-1], rel=bound)
    if scene.sensor_spring:
        assert run.meta["settle_sensor_cap_m"] == pytest.approx(
            -want[-1] / scene.sensor_stiffness, rel=bound)
        assert h["sensor_signal"][0] == pytest.approx(want[-1], rel=bound)
    e_in = run.meta["impact_energy_J"]
    assert np.abs(h["energy_error"]).max() <= 2e-5 * e_in
    assert h["sensor_force"].max() > 1.5 * want[-1]  # the wave reached the sensor


def test_a_cap_that_does_not_move_changes_no_float():
    """issue 26 item 4: with the cap on but nothing pushing it (gravity off, no settle: the
    chain placed touching at zero overlap), its w stays exactly 0 until the wave's first
    nonzero sensor force, and every history row before that is the fixed face's (same dt)
    bit for bit; without the cap no sensor_signal is written. (The fixed-face runs are the
    kernel's of before the cap bit for bit: 74 histories of three reduced scenes compared
    with 84c99af, docs/reliability.md.)"""
    keys = {"gravity": 0.0, "solver__settle": False, "striker__impact_velocity": 0.443,
            "solver__dt": "50 ns"}  # the cap lowers the auto dt
    fixed = simulate(reduced_scene("dem3d-fe", **keys))
    on = simulate(reduced_scene("dem3d-fe", **CAP, **keys))
    assert "sensor_signal" not in fixed.histories
    f = fixed.histories["sensor_force"]
    first = int(np.flatnonzero(f > 0.0)[0])
    assert first > 10
    assert np.all(on.histories["sensor_signal"][:first] == 0.0)
    for name, values in fixed.histories.items():
        if fixed.time_bases.get(name) == "t":
            assert np.array_equal(on.histories[name][:first], values[:first]), name
    assert not np.array_equal(on.histories["sensor_force"], f)  # ... and then it moves


def test_the_transducer_signal_feeds_the_derived_values_on_dem3d_fe():
    """issue 26 item 4: analysis.signal: transducer is accepted at dem3d-fe with the cap and
    analyses its sensor_signal (as on the other levels, tests/test_sensor.py): the peak is
    the signal's samples', the preload the settled cap's k_s (-w0)."""
    scene = reduced_scene("dem3d-fe", **CAP, analysis__signal="transducer")
    run = simulate(scene)
    h = run.histories
    got = quantities.derive(h, quantities.AnalysisInputs.of_scene(scene), run.model)
    assert got["peak_force_N"] == float(h["sensor_signal"].max())
    assert got["preload_N"] == pytest.approx(h["sensor_signal"][0], rel=1e-12)
    assert got["preload_N"] == pytest.approx(
        -scene.sensor_stiffness * run.meta["settle_sensor_cap_m"], rel=1e-12)


THORNTON = {"contact__normal_law__steel_steel": "thornton"}
HEAVY = 0.2  # kg: at the paper's speed every pair contact of the reduced chain yields


def test_a_yielding_chain_in_free_tubes_books_its_plastic_work_and_closes_its_account():
    """issue 26 item 4: the reduced curved chain in four free tubes, Thornton's law on its
    pair contacts (striker, bead-bead, sensor), a heavy striker: it settles on the laws'
    loading curves (below yield: Hertz's), stores energy_dissipated_plastic on t_guide,
    non-decreasing from 0, a sizeable part of the impact energy (asserted > 5 %; measured
    17 %), and its energy account, the work of yielding booked, closes to the contract's
    bound, 2e-5 of the impact energy (measured 1.9e-6): the work of yielding is over 1000
    times the bound, so an account without it could not close."""
    scene = reduced_scene("dem3d-fe", mass=HEAVY, **THORNTON)
    run = simulate(scene)
    h = run.histories
    plastic = h["energy_dissipated_plastic"]
    assert run.time_bases["energy_dissipated_plastic"] == "t_guide"
    assert plastic.shape == h["t_guide"].shape and plastic[0] == 0.0
    assert np.all(np.diff(plastic) >= 0.0)
    e_in = impact_energy(scene)
    assert plastic[-1] > 5e-2 * e_in
    assert np.abs(h["energy_error"]).max() <= 2e-5 * e_in < 1e-3 * plastic[-1]


def test_in_the_plane_a_yielding_chain_is_dem_fe_with_thornton():
    """issue 26 item 4: the in-plane pair of the reduction test above (guides.out_of_plane:
    fixed against dem-fe's four-tube holder, frictionless, each settled by its own Newton
    continuation) with Thornton's law on the pair contacts and a heavy striker: the sensor
    force agrees to 1e-3 of its peak (measured 3.2e-4: the projection's error at this load,
    Hertz's own there being 3.5e-4; at the light striker both are 8.4e-8), and so does the
    work of yielding (asserted 1e-3 of its end value; measured 3.5e-5)."""
    scene = reduced_scene("dem3d-fe", mass=HEAVY, guides__out_of_plane="fixed",
                          **FRICTIONLESS, **THORNTON)
    flat = simulate(reduced_scene("dem-fe", mass=HEAVY, guides__tubes_per_side=2,
                                  guides__tube_angle="45 deg",
                                  contact__sphere_cylinder_lambda=tube_lambda(scene),
                                  **FRICTIONLESS, **THORNTON))
    solid = simulate(scene)
    assert flat.dt == solid.dt
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert f.shape == g.shape and np.abs(f - g).max() <= 1e-3 * f.max()
    p, q = (r.histories["energy_dissipated_plastic"] for r in (flat, solid))
    assert p.shape == q.shape and p[-1] > 0.0
    assert np.abs(p - q).max() <= 1e-3 * p[-1]


def test_yielding_tube_contacts_are_each_tubes_own_law_and_close_the_account():
    """issue 26 item 4: Thornton on the bead-tube role alone (steel_guide; the pair contacts
    Hertz) at dem3d-fe: each bead-tube pair runs its own tube's law, the row of one tube
    (the exact R_eq = lambda R, the tube's Hertz coefficient that the Hertz tube pairs use,
    PTFE's yield pressure; not dem-fe's in-plane projection), one per pair k = bead x T +
    tube; the PTFE contacts yield (at a few newtons) and their work of yielding, the only
    one, is stored (asserted > 1e-3 of the impact energy; measured 6.7e-3) and closes the
    account within the contract's 2e-5 (measured 8.6e-6, Hertz's own)."""
    from granchain.contact_laws import PARAM_HERTZ, PARAM_RADIUS, PARAM_YIELD_FORCE, THORNTON
    from granchain.core.structs3d import LAW3_HERTZ
    from granchain.models import dem3d

    scene = reduced_scene("dem3d-fe", contact__normal_law__steel_guide="thornton")
    s = dem3d.setup(scene)
    ids, rows = s.tube_laws
    tubes = s.model.tube_elems.shape[0]
    assert ids.shape == (scene.beads.count * tubes,) and (ids == THORNTON).all()
    assert np.array_equal(rows[:, PARAM_HERTZ], s.model.tube_pairs[:, LAW3_HERTZ])
    assert rows[:, PARAM_RADIUS] == pytest.approx(s.tube_lambda * scene.beads.radius,
                                                  rel=1e-12)
    assert rows[0, PARAM_YIELD_FORCE] < 10.0  # N: PTFE
    run = simulate(scene)
    h = run.histories
    e_in = impact_energy(scene)
    plastic = h["energy_dissipated_plastic"]
    assert plastic[0] == 0.0 and np.all(np.diff(plastic) >= 0.0)
    assert plastic[-1] > 1e-3 * e_in
    assert np.abs(h["energy_error"]).max() <= 2e-5 * e_in


def test_a_sweeps_strikers_share_one_settle_and_its_runs_are_unchanged_by_it():
    """issue 26 (the 3-D settle cached per process in models.settle's store, as dem-fe's):
    the second striker of a scene settles from the cache (settle_cached 1) and the run is
    bit for bit the run of a fresh process's settle (the cache emptied); another holder (a
    squeeze) is not served the first's state."""
    from granchain.models.settle import settle_cache_clear

    light = reduced_scene("dem3d-fe", mass=LIGHT)
    heavy = reduced_scene("dem3d-fe", mass=0.113)
    settle_cache_clear()
    assert simulate(light).meta["settle_cached"] == 0
    cached = simulate(heavy)
    assert cached.meta["settle_cached"] == 1
    settle_cache_clear()
    fresh = simulate(heavy)
    assert fresh.meta["settle_cached"] == 0
    for name, value in fresh.histories.items():
        assert np.array_equal(value, cached.histories[name]), name
    squeezed = simulate(reduced_scene("dem3d-fe", mass=0.113, guides__clearance="-5 um"))
    assert squeezed.meta["settle_cached"] == 0


def test_a_centred_bead_sits_the_holders_depth_inside_its_sides():
    """issue 26 item 4 (the validity guard): a straight chain at rest in four rigid tubes:
    every bead's centre lies (R + R_G + c) cos theta inside the line between the two tubes
    of each side (core.tube_contact.holder_crossing, the run's largest stored as
    holder_crossing_max_m), to round-off."""
    scene = reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True)
    run = simulate(scene)
    depth = ((scene.beads.radius + scene.guides.radius + scene.guides.clearance)
             * np.cos(scene.guides.tube_angle))
    assert run.meta["holder_crossing_max_m"] == pytest.approx(-depth, rel=1e-12)


def test_a_chain_that_passes_between_spreading_tubes_fails_in_one_line():
    """issue 26 item 4 (the validity guard): the paper's model in four free PTFE tubes
    (configs/holder3d.yaml) at 40.5 mm: under the 678 g striker the right tubes spread out
    of the bending plane until a bead's centre passes the line between them (at about
    32 ms); the run stops there and fails in one line naming the bead, the side and when,
    instead of running on (and being stored as ok) with the chain outside the holder. The
    same scene with the tubes held in their planes keeps every bead inside by more than
    half the holder's depth."""
    from granchain.config import load_config

    free, = load_config("configs/holder3d.yaml", ["offsets=[40.5 mm]",
                                                  "striker.masses=[678 g]"]).scenes
    with pytest.raises(SimulationError, match=r"^bead \d+ left the holder at t = [\d.]+ ms: "
                       r"its centre passed [\d.e-]+ mm beyond the line between the two right "
                       r"tubes, which spread out of the bending plane"):
        simulate(free)
    held, = load_config("configs/holder3d.yaml", [
        "offsets=[40.5 mm]", "striker.masses=[678 g]", "guides.out_of_plane=fixed",
        "beads.out_of_plane.amplitude=0", "solver.model=dem3d-fe",
        "solver.t_end=35 ms"]).scenes  # past the free run's escape
    depth = ((held.beads.radius + held.guides.radius + held.guides.clearance)
             * np.cos(held.guides.tube_angle))
    assert simulate(held).meta["holder_crossing_max_m"] < -0.5 * depth
