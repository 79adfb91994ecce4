"""The model's validity limits (docs/validity.md): a contact overlap past
solver.max_overlap_ratio of its effective radius fails the run, a Hertz peak pressure past
the onset of yield warns (issue 13 item 3)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from granchain import analysis, quantities
from granchain.assembly import (
    bead_bead_hertz,
    bead_guide_hertz,
    bead_sensor_hertz,
    bead_striker_hertz,
    hertz_coefficient,
)
from granchain.core import elliptic_hertz
from granchain.models import registry
from granchain.models.base import (
    CONTACT_TYPES,
    RunResult,
    SimulationError,
    check_contacts,
    contact_kinds,
    yield_onset,
)
from granchain.quantities import AnalysisInputs
from granchain.sweep import execute
from tests.conftest import make_scene, reduced_scene

SCENE = make_scene(mass=14.1e-3)
R = SCENE.beads.radius


def result_with(overlaps) -> RunResult:
    return RunResult(run_id="r", model="chain1d", status="ok",
                     histories={"max_overlap": np.asarray(overlaps, dtype=float)})


def test_contact_kinds_are_the_hertz_laws_the_levels_use():
    """issue 13 item 3: each contact type's R_eff and E* build exactly its Hertz coefficient,
    in the order of the max_overlap history."""
    kinds = contact_kinds(SCENE)
    assert tuple(k.name for k in kinds) == CONTACT_TYPES == (
        "striker_bead", "bead_bead", "bead_sensor", "bead_guide")
    assert [k.radius for k in kinds] == [R, R / 2, R, SCENE.contact.sphere_cylinder_lambda * R]
    laws = (bead_striker_hertz, bead_bead_hertz, bead_sensor_hertz, bead_guide_hertz)
    for kind, law in zip(kinds, laws, strict=True):
        assert hertz_coefficient(kind.radius, kind.modulus) == pytest.approx(law(SCENE),
                                                                             rel=1e-15)
    # a stored scene's JSON gives the same geometry
    stored = contact_kinds(quantities.stored_scene(SCENE.to_json()))
    assert [(k.radius, k.modulus) for k in stored] == [(k.radius, k.modulus) for k in kinds]


@pytest.mark.parametrize("kind", range(4))
def test_peak_pressure_against_a_direct_hertz_computation(kind):
    """issue 13 item 3: p0 = (2 E*/pi) sqrt(delta / R_eff) equals 3 F / (2 pi a^2) with the
    Hertz force F = (4/3) sqrt(R_eff) E* delta^1.5 and contact radius a = sqrt(R_eff delta)."""
    k = contact_kinds(SCENE)[kind]
    for delta in (1e-7, 1e-5, 3e-4):
        force = 4.0 / 3.0 * math.sqrt(k.radius) * k.modulus * delta**1.5
        a = math.sqrt(k.radius * delta)
        direct = 3.0 * force / (2.0 * math.pi * a * a)
        assert analysis.hertz_peak_pressure(delta, k.radius, k.modulus) == pytest.approx(
            direct, rel=1e-13)
        assert analysis.overlap_ratio(delta, k.radius) == delta / k.radius
    assert analysis.hertz_peak_pressure(-1e-6, R, 1e11) == 0.0  # apart: no pressure


def test_yield_onset_factor_is_johnsons_and_grows_with_poisson_ratio():
    """issue 13 item 3: first yield of a Hertz sphere contact at p0 = C(nu) Y, C(0.3) = 1.60
    (Johnson 1985), within 0.2 % of Green's (2005) fit over 0 <= nu <= 0.5."""
    assert analysis.yield_onset_factor(0.3) == pytest.approx(1.60, abs=0.015)
    for nu in np.linspace(0.0, 0.5, 11):
        fit = 1.30075 + 0.87825 * nu + 0.54373 * nu**2
        assert analysis.yield_onset_factor(nu) == pytest.approx(fit, rel=2e-3)
    steel, ptfe = SCENE.beads.material, SCENE.guides.material
    assert (steel.yield_strength, ptfe.yield_strength) == (1.9e9, 10e6)  # the sourced defaults
    assert yield_onset(steel) == pytest.approx(1.589 * 1.9e9, rel=1e-3)
    assert yield_onset(ptfe) == pytest.approx(1.820 * 10e6, rel=1e-3)
    # steel on PTFE yields in the PTFE; two steels in the steel
    kinds = {k.name: k for k in contact_kinds(SCENE)}
    assert kinds["bead_guide"].weaker_material() == ptfe  # values: the assembly is cached
    assert kinds["bead_bead"].weaker_material() == steel


def test_an_overlap_past_the_ratio_fails_naming_the_contact_and_by_how_much():
    """issue 13 item 3: the issue's message, the worst contact first, others listed."""
    bead_bead = 0.342 * R / 2
    with pytest.raises(SimulationError) as err:
        check_contacts(SCENE, result_with([1e-6, bead_bead, 1e-6, math.nan]))
    assert str(err.value) == (
        "bead_bead overlap 1.63 mm = 0.34 of the effective radius 4.77 mm, past "
        "solver.max_overlap_ratio = 0.05: outside Hertz's small-strain validity")
    with pytest.raises(SimulationError) as err:
        check_contacts(SCENE, result_with([0.06 * R, bead_bead, 0.01 * R, math.nan]))
    assert str(err.value).startswith("bead_bead overlap 1.63 mm = 0.34 ")
    assert str(err.value).endswith("validity; also past it: striker_bead 0.06")
    # at the limit, or with a raised limit, the run stands
    check_contacts(SCENE, result_with([0.05 * R, 0.0, 0.0, math.nan]))
    raised = make_scene({"solver.max_overlap_ratio": 0.5}, mass=14.1e-3)
    assert raised.run_id == SCENE.run_id  # unhashed: no run id changes
    check_contacts(raised, result_with([1e-6, bead_bead, 1e-6, math.nan]))


def overlap_at(kind: str, pressure: float) -> float:
    """The overlap at which contact type ``kind`` of SCENE has Hertz peak pressure ``pressure``."""
    k = next(k for k in contact_kinds(SCENE) if k.name == kind)
    return ((k.pressure_radius or k.radius) * (math.pi * pressure / (2.0 * k.modulus)) ** 2
            / k.approach)


def test_a_peak_pressure_past_the_onset_of_yield_warns_once_per_contact_type():
    """issue 13 item 3: p0 past C(nu) Y of the weaker body adds a one-line warning naming the
    contact type, p0, the material and its onset; the run stays ok."""
    overlaps = [overlap_at("striker_bead", 2.0e9), overlap_at("bead_bead", 5.0e9),
                overlap_at("bead_sensor", 2.9e9), overlap_at("bead_guide", 30e6)]
    result = result_with(overlaps)
    check_contacts(SCENE, result)
    assert result.warnings == [
        "bead_bead contact: Hertz peak pressure p0 = 5 GPa passes the onset of yield of "
        "steel_440c, 3.02 GPa = 1.59 x its yield strength 1.9 GPa: plastic, outside the "
        "elastic Hertz law",
        "bead_guide contact: Hertz peak pressure p0 = 30 MPa passes the onset of yield of "
        "ptfe, 18.2 MPa = 1.82 x its yield strength 10 MPa: plastic, outside the elastic "
        "Hertz law"]
    assert result.status == "ok"
    calm = result_with([overlap_at("striker_bead", 2.0e9), overlap_at("bead_bead", 3.0e9),
                        0.0, math.nan])
    check_contacts(SCENE, calm)
    assert calm.warnings == []
    # a material without a yield strength (a user's own) gives no warning
    unknown = make_scene({"materials.steel_440c.yield_strength": None}, mass=14.1e-3)
    assert unknown.run_id == SCENE.run_id  # unhashed: warnings, not histories
    silent = result_with(overlaps[:3] + [0.0])
    check_contacts(unknown, silent)
    assert silent.warnings == []


def test_the_diagnostics_are_derived_quantities():
    """issue 13 item 3: max_overlap_ratio, max_contact_pressure_Pa and yield_onset_ratio from
    the max_overlap history; NaN for a run stored without it."""
    overlaps = np.array([overlap_at("striker_bead", 2.0e9), overlap_at("bead_bead", 5.0e9),
                         overlap_at("bead_sensor", 2.9e9), math.nan])
    t = np.linspace(0.0, 2e-3, 201)
    histories = {"t": t, "sensor_force": np.sin(t * 3e3) ** 2, "max_overlap": overlaps}
    inputs = AnalysisInputs.of_scene(SCENE)
    d = quantities.derive(histories, inputs, "chain1d")
    radii = np.array([k.radius for k in contact_kinds(SCENE)])
    assert d["max_overlap_ratio"] == pytest.approx(np.nanmax(overlaps / radii), rel=1e-15)
    assert d["max_contact_pressure_Pa"] == pytest.approx(5.0e9, rel=1e-12)
    assert d["yield_onset_ratio"] == pytest.approx(5.0e9 / yield_onset(SCENE.beads.material),
                                                   rel=1e-12)
    old = quantities.derive({"t": t, "sensor_force": histories["sensor_force"]}, inputs)
    assert all(math.isnan(old[k]) for k in ("max_overlap_ratio", "max_contact_pressure_Pa",
                                           "yield_onset_ratio"))


def test_every_level_passes_the_check(monkeypatch):
    """issue 13 item 3: the check sits in the simulate path (models.base.simulate), not in
    a level."""
    import types

    from granchain.models import base

    level = registry.LEVELS["chain1d"]
    fake = types.SimpleNamespace(simulate=lambda scene: result_with([0.2 * R, 0, 0, math.nan]))
    monkeypatch.setattr(base.importlib, "import_module", lambda name: fake)
    with pytest.raises(SimulationError, match="^striker_bead overlap 1.91 mm = 0.2 of"):
        base.simulate(SCENE, level)


# --- end to end: real runs through the sweep's worker ----------------------------------------


@pytest.mark.parametrize("override", [{"striker.impact_velocity": "1000 m/s"},
                                      {"striker.drop_height": "1000 km"}])
def test_an_impact_far_outside_hertz_fails_naming_the_contact(override):
    """issue 13 item 3: 1,000 m/s, or a 1,000 km drop, used to end "ok" with overlaps of
    millimetres on a 9.53 mm bead; the run now fails, naming the contact and by how much."""
    run = execute(make_scene(override, mass=14.1e-3))
    assert run.status == "failed" and not run.histories
    assert re.fullmatch(
        r"bead_bead overlap [\d.]+ mm = [\d.]+ of the effective radius 4\.77 mm, past "
        r"solver\.max_overlap_ratio = 0\.05: outside Hertz's small-strain validity; also past "
        r"it: .*striker_bead [\d.]+.*", run.error), run.error
    ratio = float(run.error.split(" = ")[1].split()[0])
    assert ratio > 0.5  # millimetres of overlap: far outside, not at the edge


@pytest.mark.parametrize("mass, ratio, p0_bead_bead", [(14.1e-3, 0.0015, 2.70e9),
                                                       (678e-3, 0.0055, 5.11e9)])
def test_the_papers_runs_stay_valid_and_heavy_strikers_warn_of_yield(mass, ratio, p0_bead_bead):
    """issue 13 item 3: the paper's lightest and heaviest strikers stay far under the overlap
    ratio; the heaviest reaches about 5 GPa between the steel beads, past 440C's onset of
    yield (3.02 GPa), and says so; the lightest (2.7 GPa) is soft enough to stay silent."""
    run = execute(make_scene(mass=mass))
    assert run.status == "ok"
    d = run.derived
    assert d["max_overlap_ratio"] == pytest.approx(ratio, rel=0.05) and ratio < 0.05 / 9
    assert d["max_contact_pressure_Pa"] == pytest.approx(p0_bead_bead, rel=0.01)
    kinds = contact_kinds(run_scene := make_scene(mass=mass))
    p0 = analysis.hertz_peak_pressure(run.histories["max_overlap"], [k.radius for k in kinds],
                                      [k.modulus for k in kinds])
    assert p0[1] == d["max_contact_pressure_Pa"] and math.isnan(p0[3])  # no guides in chain1d
    onset = yield_onset(run_scene.beads.material)
    assert d["yield_onset_ratio"] == pytest.approx(p0_bead_bead / onset, rel=0.01)
    past = [name for name, p in zip(CONTACT_TYPES, p0, strict=True) if p > onset]
    assert [w.split(" contact:")[0] for w in run.warnings] == past
    if mass > 0.5:
        assert past == ["striker_bead", "bead_bead", "bead_sensor"]
        assert run.warnings[1].startswith("bead_bead contact: Hertz peak pressure p0 = 5.1")
    else:
        assert run.warnings == []


def test_a_curved_chain_checks_its_bead_guide_contacts():
    """issue 13 item 3: on a dem level the bead-guide (sphere-on-cylinder) contact is tracked
    too; steel on PTFE yields in the PTFE, at a few tens of MPa."""
    run = execute(reduced_scene("dem-fe", mass=0.113))
    assert run.status == "ok"
    scene = reduced_scene("dem-fe", mass=0.113)
    guide = contact_kinds(scene)[3]
    overlap = run.histories["max_overlap"][3]
    assert overlap > 0
    p0 = float(guide.peak_pressure(overlap))
    onset = yield_onset(scene.guides.material)
    assert 20e6 < p0 < 60e6 and p0 > onset  # tens of MPa, past PTFE's 18.2 MPa
    (warned,) = [w for w in run.warnings if w.startswith("bead_guide contact:")]
    assert warned == (f"bead_guide contact: Hertz peak pressure p0 = {p0 * 1e-6:.3g} MPa passes "
                      "the onset of yield of ptfe, 18.2 MPa = 1.82 x its yield strength 10 MPa: "
                      "plastic, outside the elastic Hertz law")


@pytest.mark.parametrize("tubes", [1, 2])
def test_bead_guide_pressure_is_the_ellipse_of_each_tube(tubes):
    """issue 26 item 1 (found by core.elliptic_hertz): the bead-guide peak pressure is each
    tube's elliptical Hertz contact (Johnson 4.2, the sphere on a straight cylinder) carrying
    the force the model's law gives at that tube's approach, cos(theta) of the tracked
    in-plane overlap; the overlap ratio is that approach over lambda R. The lambda-sphere's
    formula read 4.8 % low on one tube, and 19 % high (1/sqrt(cos 45 deg)) on four."""
    scene = make_scene({"guides.tubes_per_side": tubes, "guides.tube_angle": "45 deg"}
                       if tubes > 1 else {}, mass=14.1e-3)
    k = contact_kinds(scene)[3]
    c = math.cos(math.radians(45.0)) if tubes > 1 else 1.0
    assert k.approach == pytest.approx(c, rel=1e-15)
    a_curv, b_curv = elliptic_hertz.sphere_on_tube_curvatures(scene.beads.radius,
                                                              scene.guides.radius)
    for overlap in (1e-6, 3e-5):
        approach = c * overlap
        force = hertz_coefficient(k.radius, k.modulus) * approach**1.5  # one tube's law
        ellipse = elliptic_hertz.elliptic_contact(force, a_curv, b_curv, k.modulus)
        assert float(k.peak_pressure(overlap)) == pytest.approx(ellipse.peak_pressure,
                                                                rel=1e-12)
        assert float(k.overlap_ratio(overlap)) == pytest.approx(approach / k.radius, rel=1e-15)
        sphere = float(analysis.hertz_peak_pressure(approach, k.radius, k.modulus))
        assert float(k.peak_pressure(overlap)) / sphere == pytest.approx(1.0484, abs=1e-4)
    # the derived quantity reads the same geometry, from the stored scene too
    inputs = AnalysisInputs.of_scene(quantities.stored_scene(scene.to_json()))
    assert inputs.contact_approach[3] == k.approach
    assert inputs.contact_pressure_radius[3] == pytest.approx(k.pressure_radius, rel=1e-15)
    # the other types keep the circle: R_p = R_eff, approach 1
    for other in contact_kinds(scene)[:3]:
        assert (other.approach, other.pressure_radius) == (1.0, 0.0)
    # past the overlap limit the message names the in-plane overlap and each tube's approach
    overlap = 0.1 * k.radius / c
    with pytest.raises(SimulationError) as err:
        check_contacts(scene, result_with([0.0, 0.0, 0.0, overlap]))
    tube = f" (each tube's approach {0.1 * k.radius * 1e3:.3g} mm)" if tubes > 1 else ""
    assert str(err.value).startswith(f"bead_guide overlap {overlap * 1e3:.3g} mm{tube} = 0.1 of ")
