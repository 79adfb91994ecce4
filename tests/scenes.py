"""The one scene builder of the tests and the benchmarks: the paper's defaults (config.SCHEMA)
with small, explicit changes, and a reduced scene for every model level.

No pytest here: the benchmarks import this module too (with the repository root on
sys.path), so that a test and the benchmark that times the same thing build one scene.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from granchain.config import build_config
from granchain.scene import Scene
from granchain.schema import ConfigError


def make_scene(overrides: dict[str, Any] | None = None, mass: float | None = None,
               offset: float = 0.0, name: str = "test") -> Scene:
    """One scene of the default (paper) config with ``overrides`` (dotted keys, config
    values: ``{"solver.t_end": "3 ms"}``) merged into the raw YAML."""
    raw: dict[str, Any] = {"name": name, "offsets": [offset]}
    if mass is not None:
        raw["striker"] = {"masses": [mass]}
    for key, value in (overrides or {}).items():
        node = raw
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    scenes = build_config(raw).scenes
    if len(scenes) != 1:
        raise ValueError(f"make_scene builds one scene, the overrides give {len(scenes)}")
    return scenes[0]


def refusal(overrides: dict[str, Any], mass: float | None = None, offset: float = 0.0) -> str:
    """The one-line ConfigError ``make_scene(overrides, mass, offset)`` raises (the config's
    refusal of a key, in the refusal tests); a scene that loads fails the test."""
    try:
        make_scene(overrides, mass=mass, offset=offset)
    except ConfigError as caught:
        return str(caught)
    raise AssertionError(f"{overrides}: expected a ConfigError, the scene loaded")


def with_solver(scene: Scene, **changes: Any) -> Scene:
    """``scene`` with solver fields replaced (resolved values: SI seconds, not "3 ms")."""
    return scene.replace(solver=dataclasses.replace(scene.solver, **changes))


# Damping, friction and gravity off, the paper's impact speed: the energy stays in the chain.
CONSERVATIVE = {"contact.alpha_n": 0.0, "gravity": 0.0, "striker.impact_velocity": 0.443}

# Friction off on every role (the 3-D holder's reductions and energy checks), and the
# light striker (kg) they use.
FRICTIONLESS = {"contact__friction__steel_steel": 0.0, "contact__friction__steel_guide": 0.0}
LIGHT = 14.1e-3

# The reduced scenes: five beads (a 76 mm chain), a short run, a coarse guide mesh. Each is
# the cheapest scene on which its level does everything it does on the paper's scenes:
# chain1d settles and carries a wave to the sensor; dem2d settles a curved chain in rigid
# guides; dem-fe settles it in soft guides (a Newton continuation), so that the beam
# integrates, deflects and stores strain energy. The run ends at REDUCED_T_END, when the
# wave has crossed the chain and reflected from the sensor (the transit takes about 0.2 ms).
REDUCED_BEADS = 5
REDUCED_STRIKER_MASS = 56.5e-3  # kg: twice the bead mass, a wave that rattles the chain
REDUCED_OFFSET = 4e-3  # m: curved, well inside the fold (offsets up to ~26 mm are accepted)
REDUCED_GUIDE_ELEMENTS = 8  # per guide: two elements per bead (the default 3 (N - 1) = 12)
REDUCED_T_END = "0.6 ms"
REDUCED_LEVELS = {
    "chain1d": {"offset": 0.0, "overrides": {}},
    "dem2d": {"offset": REDUCED_OFFSET, "overrides": {"guides.rigid": True}},
    "dem-fe": {"offset": REDUCED_OFFSET,
               "overrides": {"guides.rigid": False,
                             "guides.elements": REDUCED_GUIDE_ELEMENTS}},
    # the four-tube holder, free out of the plane
    "dem3d-fe": {"offset": REDUCED_OFFSET,
                 "overrides": {"guides.rigid": False, "guides.elements": REDUCED_GUIDE_ELEMENTS,
                               "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
                               "guides.out_of_plane": "free"}},
}


def reduced_scene(level: str, integrator: str = "verlet", offset: float | None = None,
                  mass: float = REDUCED_STRIKER_MASS, **overrides: Any) -> Scene:
    """A few beads, a short run and a coarse guide mesh at ``level`` (chain1d: straight;
    dem2d: curved in rigid guides; dem-fe: curved in soft guides; dem3d-fe: curved in the
    four-tube holder, free out of the plane), run with ``integrator``.

    ``overrides`` are config keys with dots written as double underscores
    (``solver__t_end="1 ms"``); ``offset`` replaces the level's own."""
    spec = REDUCED_LEVELS[level]
    raw = {"beads.count": REDUCED_BEADS, "solver.t_end": REDUCED_T_END,
           "solver.model": level, "solver.integrator": integrator, **spec["overrides"],
           **{key.replace("__", "."): value for key, value in overrides.items()}}
    return make_scene(raw, mass=mass, offset=spec["offset"] if offset is None else offset,
                      name=f"reduced-{level}")


# --- issue 15's mechanisms on the paper's curved scene, each alone and all together ----------
# (benchmarks/bench_mechanisms.py times them; tests/test_all_mechanisms.py checks the energy
# account of the all-on ones)

TUBES = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
VISCO = {"guides.material": "ptfe_viscoelastic"}
PLATE = {"guides.top_fixed": [], "guides.top_plate.mass": "200 g",
         "guides.top_plate.inertia": 1e-4, "guides.top_plate.lateral_stiffness": 1e4,
         "guides.top_plate.rotational_stiffness": 10.0}
SLIDER = {"guides.top_fixed": ["lateral"], "guides.top_slide_force": "5 N"}
ROLES = {"contact.alpha_n": {"steel_steel": 0.01, "steel_guide": 0.1}}
SENSOR = {"sensor.stiffness": 1e9, "sensor.cap_mass": "5.2 g"}
MECHANISMS = {"paper's model": {}, "tubes 2 x 45 deg": TUBES, "ptfe_viscoelastic": VISCO,
              "top plate": PLATE, "top slider": SLIDER, "damping per role": ROLES,
              "sensor (PCB 208C class)": SENSOR,
              # the config refuses a top plate with viscoelastic guides (not yet together)
              "all on (viscoelastic, slider)": {**TUBES, **VISCO, **SLIDER, **ROLES, **SENSOR},
              "all on (plate, slider)": {**TUBES, **PLATE, **ROLES, **SENSOR,
                                         "guides.top_slide_force": "5 N"}}
