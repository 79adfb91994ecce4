"""A record that holds the answer (issue 22 item 1), and a failure hint that names the
physical cause (issue 22 item 7, the hint).

t_end: auto is the later of the force window's end and a heavy striker's loading term
(models.base.force_record_end: 1.5 x half a Hertz contact of the striker on the chain's
spring, docs/model.md section 5.3); the dry run estimates it with the same function; a run
whose record may not hold the maximum it reports (models.base.check_record) fails under
t_end: auto and warns under an explicit t_end.

CI cost: the heavy strikers run on the paper's 21-bead chain on chain1d and dem2d (a few
hundredths of a second and about a second a run) and on a 10-bead straight chain on dem-fe
(solver.guide_periods: 0, so the run ends with the force record); the loading time of a
10-bead chain is as well predicted as the paper's (docs/model.md section 5.3). About 25 s in
all with the paper runs of ``test_the_paper_runs_nearest_the_thresholds_pass``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from granchain import scene as scene_module
from granchain.config import ConfigError, load_config, run_plan
from granchain.executors import SerialExecutor
from granchain.models import base, chain1d_plan, dem
from granchain.models.base import SimulationError, record_cut, simulate
from granchain.models.registry import LEVELS
from granchain.scene import (
    RECORD_RULE,
    RECORD_RULE_KEY,
    canonical,
    force_window_end,
    level_for,
    loading_end,
    loading_time_estimate,
)
from granchain.store import Store
from granchain.sweep import execute, run_sweep
from tests.scenes import make_scene, reduced_scene, with_solver

ROOT = Path(__file__).resolve().parents[1]
SMOKE = "configs/smoke.yaml"  # as the refusals quote it (the tests run from the root)
LONG_WINDOW = "12 ms"  # analysis.window of a reference run: its force record lasts 13 ms

# (level, mass, offset, overrides): strikers at the end of the plausible range (10 kg) on
# every level. dem2d: the paper's chain at its smallest offset in rigid guides (past it,
# 10 kg presses the beads into the PTFE past solver.max_overlap_ratio); dem-fe: a 10-bead
# straight chain in FE guides, and the paper's most curved chain, whose soft guides take
# the push (its sensor peaks with the wave: held at e2f98d4 too).
HEAVY = {
    "chain1d-5kg": ("chain1d", "5 kg", 0.0, {}),
    "chain1d-10kg": ("chain1d", "10 kg", 0.0, {}),
    "dem2d-10kg": ("dem2d", "10 kg", 11.4e-3, {"guides.rigid": True}),
    "dem-fe-10kg": ("dem-fe", "10 kg", 0.0, {"beads.count": 10, "solver.model": "dem-fe",
                                             "solver.guide_periods": 0}),
    "dem-fe-curved-10kg": ("dem-fe", "10 kg", 40.5e-3, {"solver.guide_periods": 0}),
}
# the run ids e2f98d4 gave these scenes (computed on a checkout of e2f98d4)
E2F98D4_IDS = {
    "chain1d-5kg": "4b04f391751f1a8c", "chain1d-10kg": "d658fec8c0d259df",
    "dem2d-10kg": "530b1c7eaf1072fb", "dem-fe-10kg": "f68022edf2bad1cf",
    "dem-fe-curved-10kg": "42972c07cf02ab25",
}


def heavy_scene(name: str, integrator: str = "verlet", **more):
    level, mass, offset, overrides = HEAVY[name]
    scene = make_scene({**overrides, "solver.integrator": integrator, **more}, mass=mass,
                       offset=offset)
    assert level_for(scene).name == level
    return scene


def level_t_end(scene) -> float:
    """The level's own t_end of ``scene`` (models.chain1d_plan.t_end, models.dem.run_end)."""
    if level_for(scene).name == "chain1d":
        return chain1d_plan.t_end(scene)
    return dem.run_end(scene, dem.setup(scene, level_for(scene).name))


def record_max(result, end: float) -> float:
    """The largest sensor force of ``result``'s force record up to ``end``."""
    t, f = result.histories["t"], result.histories["sensor_force"]
    return float(f[: int(np.searchsorted(t, end * (1 + 1e-12), side="right"))].max())


@pytest.mark.parametrize("name", HEAVY)
def test_a_heavy_strikers_peak_is_held_under_t_end_auto(name):
    """issue 22 item 1: under t_end: auto the record ended at the force window, before a
    heavy striker's slow push peaked, and peak_force_N was the record's maximum: -32 % at
    10 kg, -9 % at 5 kg on the paper's straight chain, stored "ok". Now the record runs to
    the loading term, its peak is that of a record four times as long, no record warning
    is stored, the dry run's t_end is the level's, and the run id is new exactly where the
    record grew."""
    scene = heavy_scene(name)
    run, reference = execute(scene), execute(heavy_scene(name, **{"analysis.window":
                                                                   LONG_WINDOW}))
    assert run.status == reference.status == "ok", run.error or reference.error
    assert reference.histories["t"][-1] > 2.5 * run.histories["t"][-1]
    assert run.derived["peak_force_N"] == pytest.approx(reference.derived["peak_force_N"],
                                                        rel=1e-12)
    assert not [w for w in run.warnings if w.startswith("peak_force_N")]
    # the record ends at the rule's end, the dry run says the same t_end
    end = base.force_record_end(scene)
    interval = 1.0 / scene.solver.sample_rate
    assert end - interval < run.histories["t"][-1] <= end
    assert run_plan(scene).t_end == level_t_end(scene) == base.auto_t_end(scene)
    window = force_window_end(scene)
    grows = loading_end(scene) > window
    assert (RECORD_RULE_KEY in canonical(scene)) is grows
    assert (scene.run_id != E2F98D4_IDS[name]) is grows
    if name != "dem-fe-curved-10kg":  # the defect was real: the peak came after the window
        assert grows
        assert record_max(reference, window) < 0.95 * reference.derived["peak_force_N"]


@pytest.mark.parametrize("name", ["chain1d-10kg", "dem2d-10kg", "dem-fe-10kg"])
def test_dopri5_holds_a_heavy_strikers_peak(name):
    """issue 22 item 1: DOPRI5 on the same t_end: auto holds the same peak (within 1e-4 of
    Verlet's, its accuracy on the paper's scenes) in fewer, adaptive steps; what bounds
    them is docs/model.md section 5.3's (rtol on chain1d, where solver.max_steps does not
    apply; the Verlet-step estimate t_end / dt on the 2-D levels)."""
    verlet, adaptive = execute(heavy_scene(name)), execute(heavy_scene(name, "dopri5"))
    assert verlet.status == adaptive.status == "ok", adaptive.error
    assert adaptive.derived["peak_force_N"] == pytest.approx(verlet.derived["peak_force_N"],
                                                             rel=1e-4)
    assert adaptive.histories["t"][-1] == verlet.histories["t"][-1]
    assert adaptive.n_steps < verlet.n_steps / 2
    assert not [w for w in adaptive.warnings if w.startswith("peak_force_N")]


E2F98D4_KEPT = [  # scenes whose record the loading term does not lengthen: e2f98d4's ids
    ("1 kg", 0.0, {}, "455070c7396ef72d"),  # its term, 1.80 ms, ends before the window
    ("10 kg", 0.0, {"solver.t_end": "5 ms"}, "088aba6e28f43323"),  # chain1d: to t_end
    ("678 g", 40.5e-3, {}, "9437b3dd02d70b3a"),  # the paper's heaviest, most curved
    ("1 g", 0.0, {}, "7d7c24f629db21c4"),  # the plausible range's lightest
]
E2F98D4_MOVED = [  # scenes whose record it lengthens: new ids
    ("10 kg", 11.4e-3, {"guides.rigid": True, "solver.t_end": "10 ms"}, "78819973af2adee9"),
    ("1 kg", 40.5e-3, {"guides.rigid": True}, "56d5dc0e95892b9d"),  # the bend term's
]


@pytest.mark.parametrize("mass, offset, overrides, e2f98d4", E2F98D4_KEPT + E2F98D4_MOVED)
def test_only_scenes_whose_record_grows_get_new_ids(mass, offset, overrides, e2f98d4,
                                                   monkeypatch):
    """issue 22 item 1: the run id holds ``t_end: auto`` as a rule; the loading term enters
    the canonical form only where it lengthens what the level records (under t_end: auto,
    or on a 2-D level whose force record an explicit t_end past the window now lets run
    on), so every other scene keeps e2f98d4's id and histories; no numerics version bump.
    (Numerics version 5 changed every id since: the ids are compared under version 4.)"""
    monkeypatch.setattr(scene_module, "NUMERICS_VERSION", 4)
    scene = make_scene(overrides, mass=mass, offset=offset)
    kept = (mass, offset, overrides, e2f98d4) in E2F98D4_KEPT
    assert (scene.run_id == e2f98d4) is kept
    assert (canonical(scene).get(RECORD_RULE_KEY) == RECORD_RULE) is not kept


def test_no_shipped_config_gets_new_ids():
    """issue 22 item 1: no scene of the shipped configs has a record the loading term
    lengthens (their heaviest striker is 678 g: its term ends at 0.81-0.84 of its window),
    so every shipped store keeps its ids and histories."""
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        if path.stem in ("paper_sobol", "paper_scatter"):  # paper's scenes, scattered
            continue
        scenes = load_config(path).scenes
        unique = {s.run_id: s for s in scenes}.values()  # within its own output limit
        assert sum(run_plan(s).output_bytes for s in unique) <= scenes[0].solver.max_output_size
        grown = [s for s in scenes if RECORD_RULE_KEY in canonical(s)]
        assert not grown, path.name
        assert max(loading_end(s) / force_window_end(s) for s in scenes) < 0.85


def test_the_loading_estimate_is_half_a_hertz_contact_on_the_chain():
    """issue 22 item 1 (the physics, docs/model.md section 5.3): a heavy striker's push on
    the chain, measured by the centre of its impulse (the time by which half of it has
    passed), comes at the loading estimate: within 3 % on the straight chain, and on a
    curved chain in rigid guides within 10 % only with the guides' give in the chain's
    spring (without it the estimate is 35 % short)."""
    def centroid(result) -> float:
        t, f = result.histories["t"], result.histories["striker_force"]
        impulse = np.cumsum(f)
        return float(t[np.searchsorted(impulse, 0.5 * impulse[-1])])

    straight = make_scene({"analysis.window": LONG_WINDOW}, mass="10 kg")
    assert centroid(execute(straight)) / loading_time_estimate(straight) == (
        pytest.approx(1.0, abs=0.03))
    bent = make_scene({"beads.count": 10, "guides.rigid": True, "analysis.window":
                       LONG_WINDOW}, mass="2 kg", offset=19.3e-3)
    run = execute(bent)
    assert run.status == "ok", run.error
    assert centroid(run) / loading_time_estimate(bent) == pytest.approx(1.0, abs=0.1)
    as_straight = bent.replace(guides=bent.guides.__class__(
        **{**bent.guides.__dict__, "rigid": False}))  # the same chain without the bend term
    assert loading_time_estimate(as_straight) < 0.65 * centroid(run)


def test_a_sensor_spring_lengthens_the_loading_term_and_the_peak_is_held():
    """issue 22 item 1: a transducer cap on a soft spring (1e7 N/m, near the plausible
    range's softest) loads in series with the chain: the term adds the quarter period of
    the striker on the spring, and the 10 kg striker's peak is held."""
    keys = {"sensor.stiffness": 1e7, "sensor.cap_mass": "5.2 g"}
    scene = make_scene(keys, mass="10 kg")
    spring = 0.5 * math.pi * math.sqrt(10.0 / 1e7)
    assert loading_time_estimate(scene) == pytest.approx(
        loading_time_estimate(make_scene({}, mass="10 kg")) + spring, rel=1e-12)
    run = execute(scene)
    reference = execute(make_scene({**keys, "analysis.window": "30 ms"}, mass="10 kg"))
    assert run.status == "ok" and run.derived["peak_force_N"] == reference.derived[
        "peak_force_N"]


# --- the check after the run ---------------------------------------------------------------


def test_record_cut_tells_a_cut_record_from_a_tail():
    """issue 22 item 1: a record is flagged when its maximum lies in its last samples, or
    when it ends still rising (its last fifth 0.1 of the maximum above the fifth before) at
    the fraction of the maximum or more; a gently rising tail far behind the peak, and an
    oscillation on a plateau, are not."""
    t = np.linspace(0.0, 1.0, 1001)
    peak = np.exp(-((t - 0.3) / 0.05) ** 2)
    assert record_cut(t, peak, 0.5) is None
    rising = np.sin(0.5 * np.pi * t)  # still climbing at the end
    assert record_cut(t, rising, 0.5) == "peaks within the record's last 3 samples"
    assert record_cut(t, rising[:-2], 0.5) == "peaks within the record's last 3 samples"
    push = peak + 0.8 * np.clip(t - 0.5, 0, None) / 0.5 * (1 + 0.1 * np.sin(200 * t))
    assert push[-1] < push.max() == peak.max()  # the wave's peak is the record's maximum
    assert record_cut(t, push, 0.5) == (
        "is still rising at its end, at 0.73 of its maximum (its last 20% 0.32 of the "
        "maximum above the 20% before)")
    tail = peak + 0.3 * t  # the paper's gently rising tails end at 0.39 of the peak at most
    assert record_cut(t, tail, 0.5) is None
    plateau = 0.7 + 0.2 * np.sin(60 * t) * (t > 0.4)
    plateau[300] = 1.0
    assert record_cut(t, plateau, 0.5) is None
    assert record_cut(t, push, 0.5, step_max=2.0, step_time=0.999) == (
        "peaks within the record's last 3 samples")


def test_an_explicit_t_end_that_cuts_the_peak_is_stored_with_a_warning(tmp_path):
    """issue 22 item 1: an explicit solver.t_end past the window (so accepted at load) but
    before a 10 kg striker's push peaks: the run is stored ok with a warning naming
    peak_force_N and the t_end that holds it (t_end: auto's), and that t_end does."""
    cfg = load_config(SMOKE, ["striker.masses=[10 kg]", "solver.t_end=2 ms"])
    outcome = run_sweep(cfg, tmp_path / "cut.h5", SerialExecutor())
    (run_id,) = [r.run_id for r in outcome.done]
    stored = Store(tmp_path / "cut.h5").run(run_id)
    assert stored.status == "ok"
    (warning,) = [w for w in stored.warnings if "cut off" in w]
    auto = make_scene(mass="10 kg")
    assert warning == (
        "peak_force_N may be cut off by the end of the record: the sensor force is still "
        "rising at its end, at 0.66 of its maximum (its last 20% 0.26 of the maximum above "
        "the 20% before) (t = 2 ms); solver.t_end = 4.509 ms (what t_end: auto gives this "
        "scene, with the striker's loading time) would hold it")
    assert f"{base.force_record_end(auto) * 1e3:.4g} ms" in warning
    held = execute(with_solver(auto, t_end=4.509e-3))
    assert not [w for w in held.warnings if "cut off" in w]
    assert held.derived["peak_force_N"] > 1.4 * Store(tmp_path / "cut.h5").run_attrs()[
        run_id]["peak_force_N"]


def test_under_t_end_auto_a_record_the_rule_did_not_hold_fails_the_run(monkeypatch):
    """issue 22 item 1: under t_end: auto a cut record fails the run (the rule should have
    held it): e2f98d4's rule (no loading term) on the 10 kg striker, in one line naming the
    quantity and a t_end to try."""
    monkeypatch.setattr("granchain.scene.LOADING_MARGIN", 0.0)  # loading_end reads it there
    result = execute(make_scene(mass="10 kg"))
    assert result.status == "failed"
    assert result.error == (
        "t_end: auto did not hold the record's maximum: peak_force_N may be cut off by the "
        "end of the record: the sensor force is still rising at its end, at 0.81 of its "
        "maximum (its last 20% 0.37 of the maximum above the 20% before) (t = 1.892 ms); "
        "try a record twice as long, solver.t_end = 3.784 ms")


def test_the_deflection_record_is_checked_too():
    """issue 22 item 1: the same check on the guide deflection (max_deflection_m), a
    warning naming what would hold it: an explicit t_end inside the guides' first swing
    (the t_end one bending period later); t_end: auto over solver.guide_periods bending
    periods (one more period: configs/guide_modulus.yaml's softest guides, whose swing
    beats, peak at the end of the first); never a failure, since the record's length is
    the config's choice of periods and the run's force results stand."""
    # 10 ms of the paper's guides' first swing (its maximum comes at about 30 ms)
    run = execute(make_scene({"solver.t_end": "10 ms"}, mass="113 g", offset=40.5e-3))
    assert run.status == "ok"
    period = 1.0 / run.meta["guide_first_bending_frequency_Hz"]
    (warning,) = [w for w in run.warnings if w.startswith("max_deflection_m")]
    assert warning == (
        "max_deflection_m may be cut off by the end of the record: the guide deflection "
        "peaks within the record's last 3 samples (t = 10 ms); solver.t_end = "
        f"{(10e-3 + period) * 1e3:.4g} ms (one more first bending period) would hold it")
    assert not [w for w in run.warnings if w.startswith("peak_force_N")]
    scene = make_scene({"solver.guide_periods": 0}, mass="113 g", offset=40.5e-3)
    run = execute(scene)
    assert run.status == "ok"
    assert [w for w in run.warnings if "cut off" in w] == [
        "max_deflection_m may be cut off by the end of the record: the guide deflection "
        "peaks within the record's last 3 samples (t = 1.9 ms); solver.guide_periods = 1 "
        f"(one more first bending period, {1e3 / run.meta['guide_first_bending_frequency_Hz']:.4g}"
        " ms) would hold it"]
    # configs/guide_modulus.yaml's softest guides (0.15 GPa), 113 g at 24.1 mm, one step
    # throughout: the swing beats and is chaotic, so whether this record ends rising
    # depends on the machine's floats (it did on the CI machine of 2026-12-24, at 0.95 of
    # its maximum; on an AMD EPYC it does not). What holds on any machine: the run's
    # warning is exactly what its own stored record says, with the guide_periods hint (the
    # rising branch itself: ::test_record_cut_tells_a_cut_record_from_a_tail)
    soft = make_scene({"materials.ptfe.youngs_modulus": "0.15 GPa",
                       "solver.slow_dt_factor": 1}, mass="113 g", offset=24.1e-3)
    run = execute(soft)
    assert run.status == "ok"
    h = run.histories
    why = record_cut(h["t_guide"], np.abs(h["guide_deflection"]), base.DEFLECTION_RISING_FRACTION,
                     float(np.ravel(h["step_max_deflection"])[0]))
    period = 1e3 / run.meta["guide_first_bending_frequency_Hz"]
    assert [w for w in run.warnings if "cut off" in w] == ([] if why is None else [
        f"max_deflection_m may be cut off by the end of the record: the guide deflection {why} "
        f"(t = {h['t_guide'][-1] * 1e3:.4g} ms); solver.guide_periods = 2 (one more first "
        f"bending period, {period:.4g} ms) would hold it"])


PAPER_NEAREST = [  # (mass, offset): the paper's runs nearest the thresholds at e2f98d4
    ("339 g", 40.5e-3),  # its force ends highest (0.39 of the peak, rising 0.02)
    ("226 g", 40.5e-3),  # its deflection ends highest (0.95 of the maximum, falling)
    ("452 g", 0.0),  # the straight chain's highest rising tail
]


@pytest.mark.parametrize("mass, offset", PAPER_NEAREST)
def test_the_paper_runs_nearest_the_thresholds_pass(mass, offset):
    """issue 22 item 1: none of the paper's 52 runs trips the record check (all 52 were
    checked against the baseline store of e2f98d4: docs/reliability.md); these are the
    nearest, run here."""
    scene = make_scene(mass=mass, offset=offset)
    assert RECORD_RULE_KEY not in canonical(scene)
    run = execute(scene)
    assert run.status == "ok", run.error
    assert not [w for w in run.warnings if "cut off" in w]


# --- the failure hint: a tiny impact speed is not a dt problem (issue 22 item 7) -----------


@pytest.mark.parametrize("level", ["chain1d", "dem2d"])
def test_a_tiny_impact_speed_names_the_physics_not_the_step(level):
    """issue 22 item 7: striker.impact_velocity: 1e-9 m/s failed with "try solver.dt_safety
    below 1" (a dem level: "a stable dt ... is at most"): the energy guard's allowance, 0.05
    of an impact energy of 7e-21 J, is below the round-off of the chain's potential energy;
    the hint now says so and names the key (solver.energy_tolerance where that is what is
    set below round-off)."""
    scene = reduced_scene(level, striker__impact_velocity="1e-9 m/s")
    with pytest.raises(SimulationError) as err:
        simulate(scene, LEVELS[level])
    message = str(err.value)
    assert "\n" not in message and "dt_safety" not in message and "stable dt" not in message
    assert re.fullmatch(
        r"unstable run: the energy balance drifted by more than 0\.05 of the impact energy "
        r"at t = [0-9.]+ ms( with dt = [0-9.e-]+ s)?; not a step-size problem: the impact at "
        r"1e-09 m/s brings 2\.83e-20 J, and the guard's 0\.05 of it, 1\.41e-21 J, is lost in "
        r"the round-off of the chain's 0\.119 J of potential energy in gravity \(below "
        r"1e-12 of it\); give a faster impact \(striker\.impact_velocity\)", message), message
    dropped = reduced_scene(level, striker__drop_height="1e-16 m")
    with pytest.raises(SimulationError) as err:
        simulate(dropped, LEVELS[level])
    assert str(err.value).endswith("give a faster impact (striker.drop_height)")
    # a plausible impact is far above the floor: its failures keep the step's hint
    assert base.weak_impact_hint(reduced_scene(level)) is None
    # a guard set finer than round-off is the tolerance's fault, not the impact's
    fine = with_solver(reduced_scene(level), energy_tolerance=1e-12)
    with pytest.raises(SimulationError) as err:
        simulate(fine, LEVELS[level])
    assert str(err.value).endswith(
        "; not a step-size problem: solver.energy_tolerance = 1e-12 of the impact energy, "
        "5.54e-15 J, is lost in the round-off of the chain's 0.119 J of potential energy in "
        "gravity (below 1e-12 of it); raise solver.energy_tolerance")


def test_a_run_too_long_for_the_budget_names_what_makes_t_end_long():
    """issue 22 item 7: a crawling wave makes t_end: auto enormous; the step-budget and
    store-size refusals (at load) and the level's own budget check now say so, with the
    key, instead of only asking for a longer step."""
    with pytest.raises(ConfigError) as err:
        load_config(SMOKE, ["striker.impact_velocity=1e-12 m/s", "solver.max_steps=1000000",
                            "striker.masses=[14.1 g]"])
    assert str(err.value) == (
        "configs/smoke.yaml: solver.dt_safety: expected a value giving at most "
        "solver.max_steps = 1,000,000 steps (scene 0: offset 0 mm, striker 14.1 g needs about "
        "5.48e+06: t_end = 249.1 ms at dt = 4.55e-08 s; t_end: auto = 249.1 ms because the "
        "wave crosses the 21-bead chain at its Nesterenko speed 2.36 m/s (a transit of 165.5 "
        "ms) for an impact at 1e-12 m/s (striker.impact_velocity; the wave speed grows as "
        "v^(1/5)): a faster impact, a shorter chain or an explicit solver.t_end shortens it), "
        "got 1 (the default) (note: striker.impact_velocity = 1e-12 m/s is outside the "
        "plausible range 1 mm/s - 100 m/s for this key)")
    with pytest.raises(ConfigError) as err:
        load_config(SMOKE, ["striker.impact_velocity=1e-20 m/s", "striker.masses=[14.1 g]"])
    assert "; t_end: auto = 9.882 s because the wave crosses the 21-bead chain" in str(
        err.value) and str(err.value).startswith(
        "configs/smoke.yaml: solver.max_output_size: expected at least 2.37 GB")
    # the level's exact count says the same
    scene = with_solver(make_scene(mass="10 kg"), max_steps=10)
    with pytest.raises(SimulationError) as err:
        simulate(scene, LEVELS["chain1d"])
    assert str(err.value).endswith(
        "; t_end: auto = 4.509 ms holds the 10000 g striker's push on the chain (1.5 x its "
        "loading time, docs/model.md section 5.3): a lighter striker (striker.masses) or an "
        "explicit solver.t_end shortens it")
