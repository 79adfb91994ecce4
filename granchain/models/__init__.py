"""Model levels: scene -> kernel arrays -> run -> RunResult. Picks the level a scene needs.

The levels and their integrators are registered in ``granchain.models.registry``:
chain1d (the straight chain, one axis, normal contacts), dem2d (2-D discrete elements in
rigid guides: friction, rotation) and dem-fe (2-D discrete elements in finite-element beam
guides).
"""

from __future__ import annotations

from granchain.models import registry
from granchain.models.base import RunResult, SimulationError
from granchain.models.registry import INTEGRATORS, Integrator, Level, level_for

LEVELS = tuple(registry.LEVELS)  # level names, cheapest first


def select_level(scene) -> str:
    """The name of the cheapest level that holds all the physics of the scene
    (solver.model: auto), or the level the scene names."""
    return level_for(scene).name


def simulate(scene) -> RunResult:
    """Run one scene at the level it asks for; raises SimulationError when it cannot."""
    return level_for(scene).simulate(scene)


__all__ = ["INTEGRATORS", "LEVELS", "Integrator", "Level", "RunResult", "SimulationError",
           "level_for", "registry", "select_level", "simulate"]
