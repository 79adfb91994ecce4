"""Every stored history, declared once: what follows from the declaration (docs/extending.md,
"A history").

The declaration itself, ``HISTORIES``, is core/history_table.py's (name, unit, where each
kernel records it, capabilities, write condition, energy part, plot), kept in core/ because
the kernels' column constants (core/structs.py) are numbered from it. This module adds the
conditions under which a history is written (``CONDITIONS``) and what follows: the levels'
packing into RunResult (``pack``), the units and time bases the store records, the
output-size estimate (``output_values``), the plot choices (``plot_choices``) and the energy
channels (``energy_terms``, ``channel_totals``).

Importing this module is cheap (no numpy, no numba): the CLI reads the plot choices from it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

from granchain.core.history_table import (
    CHAIN1D,
    DEM2D,
    DEM3D,
    DERIVED,
    HISTORIES,
    TIME_BASES,
    History,
    Plot,
    layout,
    named_column,
)

if TYPE_CHECKING:
    from granchain.models.registry import Level
    from granchain.scene import Scene

__all__ = ["CHAIN1D", "DEM2D", "DEM3D", "DERIVED", "HISTORIES", "TIME_BASES", "History", "Plot"]


def columns(h: History, scene: Scene, kernel: str = CHAIN1D) -> int:
    """Values per sample of history ``h`` in a run of ``scene`` as ``kernel`` records it."""
    if h.width == "contacts":
        return scene.beads.count + 1
    if h.width == "probes":
        return len(_extra_probes(scene))
    if h.width == "beads":
        return scene.beads.count
    if h.width == "bead_vectors":  # chain1d: along the chain; 2-D: x and y; dem3d-fe: x, y, z
        return scene.beads.count * {CHAIN1D: 1, DEM3D: len(AXES3)}.get(kernel, len(AXES))
    if h.width == "guide_nodes":  # each guide's nodes, x and y (GUIDES: the levels' guides)
        return len(GUIDES) * (scene.guides.elements + 1) * len(AXES)
    if h.width == "tube_nodes":  # dem3d-fe: each tube's nodes, x, y and z
        return 2 * scene.guides.tubes_per_side * (scene.guides.elements + 1) * len(AXES3)
    return int(h.width)


def values(h: History, scene: Scene, kernel: str, rows: Mapping[str, int]) -> int:
    """How many values history ``h`` holds, ``rows`` the sample count of each time base."""
    base = h.time_base(kernel)
    return columns(h, scene, kernel) * (rows[base] if base else 1)


def kernel_of(level: Level) -> str:
    """The kernel whose output a level's histories are read from."""
    return {"granchain.models.chain1d": CHAIN1D,
            "granchain.models.dem3d": DEM3D}.get(level.module, DEM2D)


def _extra_probes(scene: Scene) -> list:
    """The force probes other than the wall (the wall's history is sensor_force)."""
    return [p for p in scene.sensors if p.place != "wall"]


def _guides_integrated(scene: Scene, level: Level) -> bool:
    return "beam_guides" in level.capabilities and not scene.guides.rigid


# name -> (predicate of a scene and its level, what it means): written_when
# History.dimension -> what its coordinate numbers or names: a contact j lies between bead j
# and bead j + 1 (bead 0 the striker, bead N + 1 the sensor; docs/store.md); a probe is the
# probe table's row (the config's sensors: other than the wall, in order); a contact type
# is one of assembly.CONTACT_TYPES, in order
DIMENSIONS = {"contact": "contact (0 striker-bead 1, N bead N-sensor)",
              "bead": "bead (1 at the striker end to N)",
              "axis": "axis (x, y; dem3d-fe x, y, z)",
              "tube": "tube (geometry3d's order: left +theta, -theta, right +theta, -theta)",
              "guide": "guide (left: x < 0, right)",
              "node": "node along the guide (0 at the bottom; docs/store.md)",
              "probe": "force probe: the probe table's row",
              "contact_type": "contact type (assembly.CONTACT_TYPES)"}

AXES = ("x", "y")  # the 2-D levels' bead_position, bead_velocity, guide_displacement
AXES3 = ("x", "y", "z")  # dem3d-fe's bead_position, bead_velocity, tube_displacement
GUIDES = ("left", "right")  # guide_displacement's guides (geometry.build_geometry's order)

CONDITIONS: dict[str, tuple[Callable[[Scene, Level], bool], str]] = {
    "always": (lambda scene, level: True, "every run"),
    "sensor_cap": (lambda scene, level: scene.sensor_spring,
                   "the sensor cap is on (sensor.stiffness, sensor.cap_mass)"),
    "guides_integrated": (_guides_integrated, "the guides are elastic FE beams"),
    "plastic": (lambda scene, level: scene.contact.law("steel_steel") != "hertz" or (
        kernel_of(level) in (DEM2D, DEM3D) and scene.contact.law("steel_guide") != "hertz"),
                "a bead-bead contact, or on the 2-D and 3-D levels a bead-guide one, runs a "
                "law that yields (contact.normal_law)"),
    "probes": (lambda scene, level: bool(_extra_probes(scene)),
               "a force probe other than the wall is asked for (sensors:)"),
    "viscoelastic_guides": (
        lambda scene, level: _guides_integrated(scene, level)
        and scene.guides.material.viscoelastic, "the integrated guides are viscoelastic"),
    "state": (lambda scene, level: scene.solver.state_sample_rate is not None,
              "state sampling is on (solver.state_sample_rate)"),
    "state_guides": (
        lambda scene, level: scene.solver.state_sample_rate is not None
        and _guides_integrated(scene, level),
        "state sampling is on and the guides are elastic FE beams"),
    "top_slider": (
        lambda scene, level: _guides_integrated(scene, level)
        and scene.guides.top_slide_force is not None,
        "the integrated guides have a top slider (guides.top_slide_force)"),
}

def declared(name: str) -> History:
    """The declaration of history ``name`` (KeyError: none)."""
    for h in HISTORIES:
        if h.name == name:
            return h
    raise KeyError(name)


class Recorded(NamedTuple):
    """A history as one kernel records it."""

    history: History
    field: str
    column: int | str | None  # its column in ``field`` (a named one resolved), None, DERIVED
    time_base: str | None


# (kernel, capabilities) -> (the HISTORIES it was made from, what such a level can write):
# a run packs in microseconds (chain1d's whole run takes 0.4 ms)
_CANDIDATES: dict[tuple[str, frozenset[str]], tuple[tuple[History, ...], list[Recorded]]] = {}


def _candidates(kernel: str, caps: frozenset[str]) -> list[Recorded]:
    """What a level of this kernel and these capabilities can write, in storing order: the
    sampled histories, then those found over every step (no time base)."""
    cached = _CANDIDATES.get((kernel, caps))
    if cached is None or cached[0] is not HISTORIES:  # a test may extend HISTORIES
        number = layout(HISTORIES)[1]
        rows = []
        for h in HISTORIES:
            if kernel in h.kernels and h.needs <= caps:
                field, column = h.kernels[kernel]
                rows.append(Recorded(h, field, number[column] if named_column(column)
                                     else column, h.time_base(kernel)))
        cached = HISTORIES, ([r for r in rows if r.time_base]
                             + [r for r in rows if not r.time_base])
        _CANDIDATES[(kernel, caps)] = cached
    return cached[1]


def recorded(scene: Scene, level: Level) -> list[Recorded]:
    """The histories a run of ``scene`` at ``level`` stores, as its kernel records them,
    in the order it stores them."""
    return [r for r in _candidates(kernel_of(level), level.capabilities)
            if r.history.written_when == "always"
            or CONDITIONS[r.history.written_when][0](scene, level)]


def written(scene: Scene, level: Level) -> list[History]:
    """The histories a run of ``scene`` at ``level`` stores, in the order it stores them:
    the sampled ones, then those found over every step (no time base)."""
    return [r.history for r in recorded(scene, level)]


def units_and_time_bases(histories: list[History], kernel: str
                         ) -> tuple[dict[str, str], dict[str, str]]:
    """RunResult.units and .time_bases of these histories (a time base has none)."""
    bases = {h.name: h.time_base(kernel) for h in histories}
    return ({h.name: h.unit for h in histories},
            {name: base for name, base in bases.items() if base and base != name})


def output_values(scene: Scene, level: Level, rows: Mapping[str, int]) -> int:
    """How many values a run stores: every history it writes, ``rows`` the sample count
    of each time base (``t``; ``t_guide`` on the 2-D levels)."""
    kernel = kernel_of(level)
    return sum(values(h, scene, kernel, rows) for h in written(scene, level))


def energy_terms(kernel: str) -> list[History]:
    """The histories a kernel's energy account sums (energy_error), in declaration order."""
    return [h for h in HISTORIES if h.energy and kernel in h.kernels]


def channel_totals(kernel: str) -> dict[str, str]:
    """By-contact channel -> the energy history it splits (granchain.energy)."""
    return {h.splits: h.name for h in HISTORIES if h.splits and kernel in h.kernels}


def plot_choices() -> dict[str, tuple[Plot, tuple[str, ...]]]:
    """``granchain plot --quantity`` choices: choice -> (how it is drawn, its histories)."""
    out: dict[str, tuple[Plot, tuple[str, ...]]] = {}
    for h in HISTORIES:
        if h.plot is not None:
            plot, names = out.get(h.plot.choice, (h.plot, ()))
            out[h.plot.choice] = (plot, (*names, h.name))
    return out


def pack(scene: Scene, level: Level, output: Mapping[str, Any], times: Mapping[str, Any],
         raw_energy_terms: bool = False
         ) -> tuple[dict[str, Any], dict[str, str], dict[str, str]]:
    """(histories, units, time_bases) of a run: each history it writes read from the
    kernel's ``output`` (field -> array, trimmed to the rows it holds), ``times`` its time
    bases. energy_error sums the written energy terms as stored, or (``raw_energy_terms``,
    chain1d) as the kernel recorded them: the absolute gravitational energy, whose constant
    drops out of the drift; each level keeps its own sum bit for bit."""
    out: dict[str, Any] = {}
    units: dict[str, str] = {}
    bases: dict[str, str] = {}
    terms = []
    for h, field, column, base in recorded(scene, level):
        units[h.name] = h.unit
        if base and base != h.name:
            bases[h.name] = base
        if column == DERIVED:
            out[h.name] = times.get(h.name)  # energy_error: below, in its place
            continue
        if column is None:
            out[h.name] = output[field]
            if h.energy:  # a whole-field energy term (one column)
                terms.append(output[field])
        else:
            out[h.name] = column_of(output[field], int(column), base is not None, h.from_start)
            if h.energy:
                terms.append(output[field][:, column] if raw_energy_terms else out[h.name])
    if "energy_error" in out:
        out["energy_error"] = energy_error(terms)
    return out, units, bases


def column_of(array: Any, column: int, sampled: bool, from_start: bool = False) -> Any:
    """One column of a kernel array as a history: a sampled column (its change from the
    first sample where ``from_start``), or a one-value history of a vector's entry."""
    if not sampled:
        return array[column:column + 1].copy()
    value = array[:, column]
    return value - value[0] if from_start else value.copy()


def energy_error(terms: list[Any]) -> Any:
    """The energy account's drift from its start: the sum of ``terms`` (energy_terms'
    values, left to right) minus its first value."""
    total = terms[0] + terms[1]
    for term in terms[2:]:
        total += term
    total -= total[0]
    return total
