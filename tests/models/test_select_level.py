"""Which level runs a scene (models/__init__.py): solver.model auto picks the cheapest level
that holds all of the scene's physics; an explicit level is honoured or refused."""

from __future__ import annotations

import pytest

from granchain.models import SimulationError, select_level, simulate
from tests.scenes import REDUCED_OFFSET, make_scene, reduced_scene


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
