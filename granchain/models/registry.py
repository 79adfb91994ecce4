"""Model levels and integrators, each registered once: name -> implementation.

The config's choices (``solver.model``, ``solver.integrator``), its check of which integrator
runs on which level, the converge ladder's axes and the failure messages that name allowed
values are all derived from ``LEVELS`` and ``INTEGRATORS``. Registering a level or an
integrator here is what makes it appear in all of them.

This module is the level table, data below the scene (which names its level) and imports
nothing of granchain: a level's module (and numba with it) is imported only when the level
runs (models.base.simulate); what depends on a scene (scene.level_for, the level's numerics)
lives above.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Integrator:
    name: str
    description: str
    adaptive: bool  # step size chosen by an error estimate (solver.rtol, solver.atol)


@dataclass(frozen=True)
class Level:
    """One model level, cheapest first in ``LEVELS``.

    ``module`` defines ``simulate(scene)``; a module that runs several levels takes the level's
    name as well: ``simulate(scene, level)``.
    """

    name: str
    module: str
    integrators: tuple[str, ...]  # names in INTEGRATORS
    description: str
    straight_only: bool = False  # the chain's axis is the level's only axis
    beam_guides: bool = False  # the guides of a curved chain bend (FE beams), else rigid

    def covers(self, straight: bool, rigid_guides: bool) -> bool:
        """Whether the level models all the physics of such a chain, and no more: a straight
        chain stays on its axis in rigid or flexible guides; a curved one needs a 2-D level
        with guides of its kind."""
        if straight:
            return True
        return not self.straight_only and self.beam_guides != rigid_guides


def _register(*items):
    return {item.name: item for item in items}


# In the order of the config's "one of" message; the ladder puts fixed-step ones first.
INTEGRATORS: dict[str, Integrator] = _register(
    Integrator("verlet", "fixed-step velocity Verlet", adaptive=False),
    Integrator("dopri5", "adaptive Dormand-Prince 5(4), the accuracy reference", adaptive=True),
    Integrator("takahashi_imada", "Verlet with a modified force and processed samples "
               "(needs the chain's stiffness matrix)", adaptive=False),
)

LEVELS: dict[str, Level] = _register(
    Level("chain1d", "granchain.models.chain1d", ("verlet", "takahashi_imada", "dopri5"),
          "the straight chain", straight_only=True),
    Level("dem2d", "granchain.models.dem", ("verlet", "dopri5"),
          "2-D discrete elements in rigid guides"),
    Level("dem-fe", "granchain.models.dem", ("verlet", "dopri5"),
          "2-D discrete elements in finite-element beam guides", beam_guides=True),
)


def either(names: tuple[str, ...] | list[str]) -> str:
    """'a', 'a or b', 'a, b or c': allowed values in a message."""
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def level_named(model: str, straight: bool, rigid_guides: bool) -> Level:
    """The level a scene of this layout runs at: ``model`` itself, or for ``auto`` the
    cheapest level that holds the scene."""
    if model != "auto":
        return LEVELS[model]
    return next(level for level in LEVELS.values() if level.covers(straight, rigid_guides))


def level_integrator_pairs() -> list[tuple[str, str]]:
    """Every registered (level, integrator) combination, in registration order."""
    return [(level.name, name) for level in LEVELS.values() for name in level.integrators]


def integrators_covering(straight: bool, rigid_guides: bool) -> list[str]:
    """Integrators some level that holds such a chain runs, in INTEGRATORS order."""
    names = {name for level in LEVELS.values() if level.covers(straight, rigid_guides)
             for name in level.integrators}
    return [name for name in INTEGRATORS if name in names]


def _runs_only_on(integrator: str) -> tuple[list[Level], str]:
    runs_on = [level for level in LEVELS.values() if integrator in level.integrators]
    where = " and ".join(f"{level.name}, {level.description}," for level in runs_on)
    return runs_on, f"({integrator} runs on {where} only)"


def refusal_at_level(integrator: str, model: str) -> str | None:
    """What ``solver.integrator`` should have been when solver.model ``model`` does not run
    ``integrator`` (None when it does, or when the model is auto)."""
    runs_on, note = _runs_only_on(integrator)
    if model == "auto" or LEVELS[model] in runs_on:
        return None
    return f"{either(LEVELS[model].integrators)} {note} with solver.model {model}"


def refusal_for_layout(integrator: str, straight: bool, rigid_guides: bool) -> str | None:
    """What ``solver.integrator`` should have been when no level that runs ``integrator``
    holds a chain of this layout (None when one does)."""
    runs_on, note = _runs_only_on(integrator)
    if any(level.covers(straight, rigid_guides) for level in runs_on):
        return None
    return f"{either(integrators_covering(straight, rigid_guides))} {note}"
