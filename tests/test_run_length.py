"""How long a run lasts: t_end from the scene (solver.guide_periods) and the step budget."""

from __future__ import annotations

import time

import pytest

from granchain.models import dem
from granchain.models.base import force_window_end
from granchain.sweep import execute
from tests.conftest import make_scene


@pytest.mark.parametrize("periods", [0.0, 0.5, 1.0, 2.0])
def test_dem_fe_auto_t_end_covers_the_requested_guide_periods(periods):
    scene = make_scene({"solver.guide_periods": periods}, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, "dem-fe")
    period = dem.guide_bending_period(s)
    assert 0.05 < period < 0.1  # the PTFE guides' first bending mode: ~14 Hz
    expected = max(force_window_end(scene), periods * period)
    assert dem.run_end(scene, s) == pytest.approx(expected, rel=1e-12)


def test_rigid_guides_stop_at_the_force_window():
    scene = make_scene({"solver.guide_periods": 3.0}, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, "dem2d")
    assert dem.run_end(scene, s) == pytest.approx(force_window_end(scene), rel=1e-12)


def test_a_run_over_the_step_budget_fails_before_it_starts():
    scene = make_scene({"solver.max_steps": 1000}, mass=28.2e-3, offset=40.5e-3)
    start = time.perf_counter()
    result = execute(scene)
    assert time.perf_counter() - start < 30  # refused before the settle, not run
    assert result.status == "failed" and result.n_steps == 0
    assert "solver.max_steps" in result.error and "solver.guide_periods" in result.error
    assert "\n" not in result.error


def test_the_step_budget_does_not_change_run_ids():
    a = make_scene({}, mass=28.2e-3, offset=40.5e-3)
    assert make_scene({"solver.max_steps": 10}, mass=28.2e-3, offset=40.5e-3).run_id == a.run_id
    assert make_scene({"solver.guide_periods": 2}, mass=28.2e-3, offset=40.5e-3).run_id != a.run_id


def test_chain1d_over_the_step_budget_fails_cleanly():
    result = execute(make_scene({"solver.max_steps": 100}, mass=28.2e-3))
    assert result.status == "failed" and "solver.max_steps = 100" in result.error
