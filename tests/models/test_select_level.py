"""Which level runs a scene (models/__init__.py): solver.model auto picks the cheapest level
that holds all of the scene's physics; an explicit level is honoured or refused."""

from __future__ import annotations

import pytest

from granchain.models.base import SimulationError, select_level, simulate
from tests.scenes import REDUCED_OFFSET, make_scene, reduced_scene, with_solver


@pytest.mark.parametrize("offset, rigid, level", [
    (0.0, True, "chain1d"), (0.0, False, "chain1d"),  # a straight chain stays on its axis
    (40.5e-3, True, "dem2d"), (40.5e-3, False, "dem-fe"),
])
def test_auto_picks_the_cheapest_level_with_all_the_physics(offset, rigid, level):
    scene = make_scene({"guides.rigid": rigid}, mass=28.2e-3, offset=offset)
    assert scene.solver.model == "auto"
    assert select_level(scene) == level


@pytest.mark.parametrize("level", ["chain1d", "dem2d", "dem-fe"])
def test_an_explicit_level_is_the_one_that_runs(level):
    scene = reduced_scene(level, offset=0.0)
    assert select_level(scene) == level
    assert simulate(scene).model == level


def test_chain1d_refuses_a_curved_chain():
    scene = reduced_scene("chain1d", offset=REDUCED_OFFSET)
    with pytest.raises(SimulationError, match=r"^solver.model: chain1d needs a straight chain"):
        simulate(scene)


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_a_level_refuses_an_integrator_it_does_not_run(level):
    # the config refuses this combination at load; a scene built past it reaches the
    # registry's check, the one check of which integrators a level runs
    scene = with_solver(reduced_scene(level, "verlet"), integrator="takahashi_imada")
    with pytest.raises(SimulationError) as err:
        simulate(scene)
    assert str(err.value) == f"{level}: solver.integrator must be verlet or dopri5"
