"""Levels that plan themselves (issue 23 item 3): each registered level's numerics (dt rule,
t_end, steps, samples, histories, cost per step) live in its own module behind
``Level.plan``, and its capabilities are a set the config, the dry run, the quantities and
converge ask. A toy level (tests/toy_level.py) registered here is chosen and planned by the
same code, and its 40-character name is stored whole."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from granchain.config import load_config, si_text
from granchain.histories import declared
from granchain.models import registry
from granchain.models.base import run_plan, simulate
from granchain.models.plan import History, RunPlan, output_size
from granchain.scene import level_for, levels_holding
from granchain.store import Store
from granchain_cli.main import cli
from granchain_cli.sweep import clock_text
from tests import toy_level
from tests.scenes import MECHANISMS, SENSOR, SLIDER, VISCO, make_scene, reduced_scene

PAPER = "configs/paper.yaml"
CURVED = 11.4e-3  # m, the paper's first offset
LIGHT = 14.1e-3  # kg, the paper's lightest striker
# The step extrema every level writes (step_peak_force, step_peak_time, max_overlap per
# contact type), which the estimate before issue 23 left out; dem-fe adds its deflection's.
EXTREMA_BYTES = 8 * (2 + 4)
DEFLECTION_BYTES = 8


# TODAY's step counts are one step throughout: numerics version 5's slow phase
# (solver.slow_dt_factor, tests/test_slow_step.py) off
ONE_STEP = {"solver.slow_dt_factor": 1}


def _plan_of(name: str):
    if name.startswith("paper["):
        return run_plan(load_config(PAPER, ["solver.slow_dt_factor=1"]).scenes[int(name[6:-1])])
    if name == "elements 600":
        return run_plan(make_scene({"guides.elements": 600, **ONE_STEP}, offset=CURVED,
                                   mass=LIGHT))
    if name.startswith("reduced "):
        return run_plan(reduced_scene(name[8:], solver__slow_dt_factor=1))
    return run_plan(make_scene({**MECHANISMS[name], **ONE_STEP}, offset=CURVED, mass=LIGHT))


def contact_forces_bytes(samples: int, beads: int) -> int:
    """What the 2-D levels store since issue 24 item 2: contact_forces, samples x contacts."""
    return 8 * samples * (beads + 1)


# the 2-D scenes' contact_forces: the paper's 21 beads (2013 samples of t; the 565 g striker
# 1897), the reduced scenes' 5 (601)
PAPER_FORCES, PAPER_51_FORCES = contact_forces_bytes(2013, 21), contact_forces_bytes(1897, 21)
REDUCED_FORCES = contact_forces_bytes(601, 5)
# (level, dt, dt rule, t_end, steps, output bytes) computed on main at ba3f7a9 by
# config.run_plan, before the plans moved into the levels: dt and t_end as float.hex; the
# output size as it was, plus what it did not count (the step extrema) and what the 2-D
# levels store since (contact_forces).
TODAY = {
    "paper[0]": ("chain1d", "0x1.65e9f80f29211p-25", "solver.dt_safety",
                 "0x1.07d5bb48ada69p-9", 48288, 483120 + EXTREMA_BYTES),
    "paper[12]": ("chain1d", "0x1.65e9f80f29211p-25", "solver.dt_safety",
                  "0x1.f1117bfa535c3p-10", 45504, 455280 + EXTREMA_BYTES),
    "paper[13]": ("dem-fe", "0x1.ad7f29abcaf48p-23", "solver.dt_safety",
                  "0x1.0193286e901e1p-4", 314423,
                  159016 + EXTREMA_BYTES + DEFLECTION_BYTES + PAPER_FORCES),
    "paper[51]": ("dem-fe", "0x1.ad7f29abcaf48p-23", "solver.dt_safety",
                  "0x1.0193286e901e1p-4", 314423,
                  156232 + EXTREMA_BYTES + DEFLECTION_BYTES + PAPER_51_FORCES),
    "elements 600": ("dem-fe", "0x1.86739a3f15987p-26", "guides.elements",
                     "0x1.0193286e901e1p-4", 2766918,
                     159016 + EXTREMA_BYTES + DEFLECTION_BYTES + PAPER_FORCES),
    "top plate": ("dem-fe", "0x1.ad7f29abcaf48p-23", "solver.dt_safety",
                  "0x1.1a60467053e25p-2", 1378790,
                  533720 + EXTREMA_BYTES + DEFLECTION_BYTES + PAPER_FORCES),
    "all on (plate, slider)": ("dem-fe", "0x1.1e54c672874dbp-24", "solver.dt_safety",
                               "0x1.1a60467053e25p-2", 4136369, None),
    "reduced chain1d": ("chain1d", "0x1.c41a10eabab08p-25", "solver.dt_safety",
                        "0x1.3a92a30553261p-11", 11400, 67312 + EXTREMA_BYTES),
    "reduced dem2d": ("dem2d", "0x1.0c6f7a0b5ed8dp-22", "solver.dt_safety",
                      "0x1.3a92a30553261p-11", 2400, 15568 + EXTREMA_BYTES + REDUCED_FORCES),
    "reduced dem-fe": ("dem-fe", "0x1.0c6f7a0b5ed8dp-22", "solver.dt_safety",
                       "0x1.3a92a30553261p-11", 2400,
                       15568 + EXTREMA_BYTES + DEFLECTION_BYTES + REDUCED_FORCES),
}


@pytest.mark.parametrize("name", TODAY)
def test_each_levels_plan_is_todays_numbers(name):
    """issue 23 item 3: the plan each level returns is the step, end and steps the config
    estimated before the rules moved into the levels, bit for bit, for the paper's scenes
    and dem-fe scenes whose mesh, plate or sliders set the step or the end; the output size
    is the old one plus the step extrema it did not count (where the old estimate had no
    other drift: no sensor cap, no viscoelastic guide, no slider) and, on the 2-D levels,
    every contact's force (contact_forces, issue 24 item 2)."""
    level, dt, rule, t_end, steps, size = TODAY[name]
    plan = _plan_of(name)
    assert (plan.level, plan.dt.hex(), plan.dt_rule) == (level, dt, rule)
    assert (plan.t_end.hex(), plan.steps) == (t_end, steps)
    if size is not None:
        assert plan.output_bytes == size
    assert plan.step_cost_s == registry.LEVELS[level].step_cost_s


def test_max_overlap_has_one_column_per_contact_type():
    """issue 23 item 3: the plans count max_overlap's columns (from the histories'
    declaration) without importing numba."""
    from granchain.assembly import CONTACT_TYPES
    from granchain.core.structs import OVERLAP_ENTRIES

    assert declared("max_overlap").width == OVERLAP_ENTRIES == len(CONTACT_TYPES)


def test_output_size_counts_each_history_by_its_time_base():
    """issue 23 item 3: rows of its base (one without a base) x columns x 8 bytes."""
    histories = (History("t", "t"), History("contact_forces", "t", 22),
                 History("t_guide", "t_guide"), History("max_overlap", None, 4))
    assert output_size(histories, {"t": 100, "t_guide": 7}) == 8 * (100 + 2200 + 7 + 4)


def _bytes(result) -> int:
    return sum(np.asarray(v).nbytes for v in result.histories.values())


def _keys(overrides: dict) -> dict:
    return {key.replace(".", "__"): value for key, value in overrides.items()}


RUNS = {  # a reduced scene on each level with every optional history it can write
    "chain1d + sensor cap": ("chain1d", _keys(SENSOR)),
    "dem2d + sensor cap": ("dem2d", _keys(SENSOR)),
    "dem-fe + viscoelastic, slider, sensor cap": (
        "dem-fe", {**_keys(VISCO), **_keys(SLIDER), **_keys(SENSOR)}),
    "dem-fe + viscoelastic, slider, sensor cap, t_end auto": (
        "dem-fe", {**_keys(VISCO), **_keys(SLIDER), **_keys(SENSOR), "solver__t_end": "auto"}),
}
# Under t_end: auto on bending guides the plan takes the closed-form first bending period
# (models.dem_plan.guide_bending_period) where the run takes the FE frame's: its end, steps
# and slow samples fall short by that estimate's error, 3.8 % of the steps and 0.75 % of the
# bytes on this scene (the paper's curved dem-fe scenes: 314,423 estimated steps of 317,337,
# 0.9 %). Everywhere else the plan is the run's, exactly.
AUTO_END_STEPS_BOUND = 0.05
AUTO_END_BYTES_BOUND = 0.02


@pytest.mark.parametrize("name", RUNS)
def test_the_plan_is_what_the_level_runs_and_writes(name):
    """issue 23 item 3: a run steps, samples and writes what its level's plan says: the same
    dt, steps, histories by name and time base, and the estimated output size is the bytes
    of the run's histories: exactly, or under t_end: auto on bending guides within
    AUTO_END_BYTES_BOUND below them (the estimate counted 11 slow histories where dem-fe wrote 13
    and left out sensor_signal on every level)."""
    level, overrides = RUNS[name]
    scene = reduced_scene(level, **overrides)
    plan = run_plan(scene)
    result = simulate(scene)
    assert {h.name for h in plan.histories} == set(result.histories)
    assert "sensor_signal" in result.histories
    for h in plan.histories:
        assert result.time_bases.get(h.name, h.name if h.name in ("t", "t_guide") else None) \
            == h.base, h.name
    assert result.dt == plan.dt
    if scene.solver.t_end is not None or level != "dem-fe":
        assert result.n_steps == plan.steps
        assert _bytes(result) == plan.output_bytes
        for h in plan.histories:
            rows = plan.samples[h.base] if h.base is not None else 1
            assert np.shape(result.histories[h.name]) in ((rows, h.columns), (rows * h.columns,))
    else:
        assert 0 < 1 - plan.output_bytes / _bytes(result) < AUTO_END_BYTES_BOUND
        assert 0 < 1 - plan.steps / result.n_steps < AUTO_END_STEPS_BOUND


def test_a_level_with_an_unknown_capability_is_refused():
    """issue 23 item 3: capabilities are named from registry.CAPABILITIES."""
    with pytest.raises(ValueError, match=r"level toy: unknown capabilities \['curvd'\]"):
        registry.Level("toy", "m", "m", ("verlet",), "", frozenset({"curvd"}), 1e-6)


@pytest.fixture
def toy(monkeypatch):
    """The registry with the toy level first (the cheapest)."""
    monkeypatch.setattr(registry, "LEVELS", toy_level.registered())
    return toy_level.LEVEL


def test_auto_chooses_a_registered_toy_level_only_for_the_scenes_it_covers(toy):
    """issue 23 item 3: a level registered with {curved, rigid_guides} and no sensor cap,
    cheapest first, is auto's choice for the straight and rigid curved chains without a
    sensor cap; with the cap, or in bending guides, the next level that covers the scene."""
    chosen = {
        "straight": make_scene(mass=LIGHT),
        "curved, rigid": make_scene({"guides.rigid": True}, offset=CURVED, mass=LIGHT),
        "straight, sensor cap": make_scene(SENSOR, mass=LIGHT),
        "curved, rigid, sensor cap": make_scene({**SENSOR, "guides.rigid": True},
                                                offset=CURVED, mass=LIGHT),
        "curved, bending": make_scene(offset=CURVED, mass=LIGHT),
    }
    assert {k: level_for(s).name for k, s in chosen.items()} == {
        "straight": toy.name, "curved, rigid": toy.name, "straight, sensor cap": "chain1d",
        "curved, rigid, sensor cap": "dem2d", "curved, bending": "dem-fe"}
    assert [lv.name for lv in levels_holding(chosen["curved, rigid"])] == [
        toy.name, "dem2d"]
    plan = run_plan(chosen["curved, rigid"])
    assert isinstance(plan, RunPlan) and plan.level == toy.name and plan.step_cost_s == 1e-3
    # its plan is its own module's (dem2d's numerics, as it runs dem2d), not a copy
    assert plan.dt == registry.LEVELS["dem2d"].plan(chosen["curved, rigid"]).dt


def _toy_config(tmp_path) -> str:
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump({
        "name": "toy", "offsets": ["4 mm"], "striker": {"masses": ["56.5 g"]},
        "beads": {"count": 5}, "guides": {"rigid": True}}))
    return str(path)


def test_the_dry_run_shows_the_toy_levels_plan(toy, tmp_path):
    """issue 23 item 3: the dry run's line for the toy level: its run, its plan's steps and
    the time at its own cost per step (1 ms a step, 5 of the cost's 21 beads)."""
    config = _toy_config(tmp_path)
    plan = run_plan(load_config(config).scenes[0])
    assert plan.level == toy.name and plan.dt_rule == "solver.dt_safety"
    r = CliRunner().invoke(cli, ["sweep", config, "-o", str(tmp_path / "toy.h5"), "--dry-run"])
    assert r.exit_code == 0, r.output
    seconds = plan.steps * 1e-3 * 5 / 21
    assert f"  {toy.name}: 1 run, 1 to do: {plan.steps:.3g} steps, " \
        f"{si_text(plan.output_bytes, 'B')} of histories, about " \
        f"{clock_text(seconds)} on one worker" in r.stdout.splitlines()


def test_a_level_name_of_any_length_is_stored_intact(toy, tmp_path):
    """issue 23 item 3: /summary held the model level as 8 bytes: a 40-character level name
    came back cut to 'toy-rigi'. Its text fields are as wide as their longest value."""
    store = tmp_path / "toy.h5"
    r = CliRunner().invoke(cli, ["sweep", _toy_config(tmp_path), "-o", str(store),
                                 "--executor", "serial"])  # in this process: the toy registered
    assert r.exit_code == 0, r.output
    with h5py.File(store, "r") as f:
        assert [m.decode() for m in f["summary"]["model"]] == [toy.name]
    table = Store(store).summary
    assert list(table["model"]) == [toy.name] and list(table["status"]) == ["ok"]
