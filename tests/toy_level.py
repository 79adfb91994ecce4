"""A toy model level that tests/test_level_plans.py registers (issue 23 item 3): the whole of
a new level is this module and its registry entry. It runs dem2d's physics under its own
name, 40 characters long, plans with dem2d's numerics (models.dem_plan: it declares no
bending guides) at its own cost per step, and declares fewer capabilities than dem2d (no
sensor cap), so that ``auto`` chooses it only for the scenes it covers.
"""

from __future__ import annotations

import dataclasses

from granchain.models import dem, dem_plan, registry
from granchain.models.base import RunResult
from granchain.models.plan import RunPlan
from granchain.scene import Scene

NAME = "toy-rigid-guides-level-named-forty-chars"
assert len(NAME) == 40
LEVEL = registry.Level(NAME, __name__, __name__, ("verlet",), "a toy in rigid guides",
                       frozenset({"curved", "rigid_guides"}), step_cost_s=1e-3)


def plan(scene: Scene, level: registry.Level) -> RunPlan:
    return dem_plan.plan(scene, level)


def simulate(scene: Scene) -> RunResult:
    return dataclasses.replace(dem.simulate(scene, "dem2d"), model=NAME)


def registered() -> dict[str, registry.Level]:
    """The registry with the toy first (the cheapest): what a test monkeypatches LEVELS to."""
    return {NAME: LEVEL, **registry.LEVELS}
