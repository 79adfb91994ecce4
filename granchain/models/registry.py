"""Model levels and integrators, each registered once: name -> implementation.

The config's choices (``solver.model``, ``solver.integrator``), its check of which integrator
runs on which level, the converge ladder's axes and the failure messages that name allowed
values are all derived from ``LEVELS`` and ``INTEGRATORS``. Registering a level or an
integrator here is what makes it appear in all of them. A level brings its own numerics
(``Level.plan``: dt rule, t_end, samples, histories) and its capabilities, which ``auto``,
the config's checks, the quantities and converge ask instead of naming levels.

This module is the level table, data below the scene (which names its level) and imports
nothing of granchain: a level's module (and numba with it) is imported only when the level
runs (models.base.simulate); what depends on a scene (scene.level_for, the level's numerics)
lives above.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Integrator:
    name: str
    description: str
    adaptive: bool  # step size chosen by an error estimate (solver.rtol, solver.atol)
    # why its kernels do not carry the sensor cap on its spring (docs/model.md section 2.6),
    # or None where they do
    refuses_sensor_cap: str | None = None


# What a level can model, named in ``Level.capabilities``. A scene needs some of them
# (``needs``); the levels' plans and the config ask for the others:
# curved: a chain off its axis (2-D); rigid_guides, beam_guides: a curved chain's guides,
# rigid or bending (FE beams); sensor_cap: the sensor cap on its spring; top_plate: the
# plate clamping the guides' tops; reports_deflection: the guides' deflection
# (quantities.max_deflection_m); force_record_to_t_end: the force record runs to t_end
# (else to models.base.force_record_end only); out_of_plane: beads and tubes leave the
# bending plane (scene.leaves_plane: the 3-D holder).
CAPABILITIES = frozenset({"curved", "rigid_guides", "beam_guides", "sensor_cap", "top_plate",
                          "reports_deflection", "force_record_to_t_end", "out_of_plane"})


def needs(straight: bool, rigid_guides: bool, sensor_cap: bool = False,
          top_plate: bool = False, out_of_plane: bool = False) -> frozenset[str]:
    """The capabilities a chain of this layout needs of the level that models all its
    physics: a straight chain stays on its axis in rigid or bending guides (it loads no
    guide); a curved one needs a 2-D level with guides of its kind (and, in bending guides,
    the plate clamping them where there is one); one that leaves the bending plane, the 3-D
    level (straight or curved)."""
    out = {"sensor_cap"} if sensor_cap else set()
    if out_of_plane:
        out.add("out_of_plane")
    if not straight:
        out |= {"curved", "rigid_guides"} if rigid_guides else {"curved", "beam_guides"}
        if top_plate and not rigid_guides:
            out.add("top_plate")
    return frozenset(out)


@dataclass(frozen=True)
class Level:
    """One model level, cheapest first in ``LEVELS``.

    ``module`` defines ``simulate(scene)``; a module that runs several levels takes the level's
    name as well: ``simulate(scene, level)``. ``numerics`` (a module that imports no numba)
    defines ``plan(scene, level) -> models.plan.RunPlan``: the level's dt rule, t_end, steps,
    samples and histories, which the config checks at load and the level runs by.
    """

    name: str
    module: str
    numerics: str
    integrators: tuple[str, ...]  # names in INTEGRATORS
    description: str
    capabilities: frozenset[str]  # of CAPABILITIES
    # s per step of one run of the paper's chain (21 beads; dem-fe: 60 elements per guide):
    # the medians of wall_time_s / n_steps of configs/paper.yaml swept with two workers on
    # the project's 2-core machine while it ran other work (a quiet machine is about twice
    # as fast: docs/performance.md); dem2d from dem-fe's by their per-step ratio there
    # (2.78 / 3.27 us). A run's cost is taken linear in its bead count (sweep.run_cost).
    step_cost_s: float
    # a module (no numba) whose refusals(scene) lists (key, expected, given) for each key of
    # a scene the level does not model yet; None: it models every scene it holds
    scope: str | None = None

    def __post_init__(self) -> None:
        unknown = sorted(self.capabilities - CAPABILITIES)
        if unknown:
            raise ValueError(f"level {self.name}: unknown capabilities {unknown}")

    def covers(self, straight: bool, rigid_guides: bool, sensor_cap: bool = False,
               top_plate: bool = False, out_of_plane: bool = False) -> bool:
        """Whether the level models all the physics of such a chain: it has every capability
        the layout needs (``needs``; auto takes the first, the cheapest, that does)."""
        return (needs(straight, rigid_guides, sensor_cap, top_plate, out_of_plane)
                <= self.capabilities)

    def refusals(self, scene: Any) -> list[tuple[str, str, Any]]:
        """(key, what the level expects, the value given) for each key of ``scene`` (a
        scene.Scene) the level does not model yet (``scope``); empty: it runs the scene."""
        return [] if self.scope is None else importlib.import_module(self.scope).refusals(scene)

    def plan(self, scene: Any) -> Any:
        """How this level would step, sample and store ``scene`` (a scene.Scene), from the
        scene alone: ``numerics``' plan (a models.plan.RunPlan); nothing is built, no numba
        is loaded."""
        return importlib.import_module(self.numerics).plan(scene, self)


def _register(*items):
    return {item.name: item for item in items}


# In the order of the config's "one of" message; the ladder puts fixed-step ones first.
INTEGRATORS: dict[str, Integrator] = _register(
    Integrator("verlet", "fixed-step velocity Verlet", adaptive=False),
    Integrator("dopri5", "adaptive Dormand-Prince 5(4), the accuracy reference", adaptive=True),
    Integrator("takahashi_imada", "Verlet with a modified force and processed samples "
               "(needs the chain's stiffness matrix)", adaptive=False,
               refuses_sensor_cap="its stiffness product K M^-1 F has no row for the cap"),
)

LEVELS: dict[str, Level] = _register(
    Level("chain1d", "granchain.models.chain1d", "granchain.models.chain1d_plan",
          ("verlet", "takahashi_imada", "dopri5"), "the straight chain",
          frozenset({"sensor_cap", "force_record_to_t_end"}), step_cost_s=0.19e-6),
    Level("dem2d", "granchain.models.dem", "granchain.models.dem_plan", ("verlet", "dopri5"),
          "2-D discrete elements in rigid guides",
          frozenset({"curved", "rigid_guides", "sensor_cap"}), step_cost_s=5.8e-6),
    Level("dem-fe", "granchain.models.dem", "granchain.models.dem_plan", ("verlet", "dopri5"),
          "2-D discrete elements in finite-element beam guides",
          frozenset({"curved", "beam_guides", "sensor_cap", "top_plate",
                     "reports_deflection"}), step_cost_s=6.8e-6),
    # 3-D: its tubes rigid or bending, so it holds rigid_guides too (auto reaches it only
    # for a scene that leaves the plane: dem2d and dem-fe come first); step cost: dem-fe's x
    # the 4.6 of docs/performance.md ("Issue 26: the dem3d-fe step")
    Level("dem3d-fe", "granchain.models.dem3d", "granchain.models.dem_plan", ("verlet",),
          "3-D discrete elements in a four-tube holder of 3-D finite-element beams",
          frozenset({"curved", "rigid_guides", "beam_guides", "sensor_cap", "top_plate",
                     "reports_deflection", "out_of_plane"}), step_cost_s=31e-6,
          scope="granchain.models.dem3d_scope"),
)


def either(names: tuple[str, ...] | list[str]) -> str:
    """'a', 'a or b', 'a, b or c': allowed values in a message."""
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def level_named(model: str, straight: bool, rigid_guides: bool,
                out_of_plane: bool = False) -> Level:
    """The level a scene of this layout runs at: ``model`` itself, or for ``auto`` the
    cheapest level that holds the scene."""
    if model != "auto":
        return LEVELS[model]
    return next(level for level in LEVELS.values()
                if level.covers(straight, rigid_guides, out_of_plane=out_of_plane))


def has(level: str, capability: str) -> bool:
    """Whether the registered level named ``level`` (a run's ``model``) has ``capability``."""
    found = LEVELS.get(level)
    return found is not None and capability in found.capabilities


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


def sensor_cap_refusal(integrator: str) -> str | None:
    """What solver.integrator must be when the sensor cap is on, and why ``integrator``
    cannot carry it; None when it can."""
    why = INTEGRATORS[integrator].refuses_sensor_cap
    if why is None:
        return None
    carrying = [name for name, i in INTEGRATORS.items() if i.refuses_sensor_cap is None]
    return (f"{either(carrying)} with sensor.stiffness and sensor.cap_mass set "
            f"({integrator}: {why})")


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
