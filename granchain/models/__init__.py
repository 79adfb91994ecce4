"""Model levels: scene -> kernel arrays -> run -> RunResult. Picks the level a scene needs.

chain1d: straight chain in rigid guides (one axis, normal contacts).
dem2d:   2-D discrete elements in rigid guides (friction, rotation).
dem-fe:  2-D discrete elements coupled to finite-element beam guides.
"""

from __future__ import annotations

import importlib

from granchain.models.base import RunResult, SimulationError

LEVELS = ("chain1d", "dem2d", "dem-fe")
_MODULES = {"chain1d": "granchain.models.chain1d", "dem2d": "granchain.models.dem",
            "dem-fe": "granchain.models.dem"}


def select_level(scene) -> str:
    """The cheapest level that holds all the physics of the scene (solver.model: auto)."""
    if scene.solver.model != "auto":
        return scene.solver.model
    if scene.is_straight:
        return "chain1d"  # a straight chain in guides stays on its axis: rigid or not
    return "dem2d" if scene.guides.rigid else "dem-fe"


def simulate(scene) -> RunResult:
    """Run one scene at the level it asks for; raises SimulationError when it cannot."""
    level = select_level(scene)
    module = importlib.import_module(_MODULES[level])
    if level == "chain1d":
        if not scene.is_straight:
            raise SimulationError("solver.model: chain1d needs a straight chain (offset 0)")
        return module.simulate(scene)
    return module.simulate(scene, level)


__all__ = ["LEVELS", "RunResult", "SimulationError", "select_level", "simulate"]
