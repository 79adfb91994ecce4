"""Every history a run can store, declared once (docs/extending.md, "A history").

A ``History`` names its dataset, its unit, where each kernel records it (the kernel's
output field and column, structs.py's constants; the field gives its time base, the dataset
holding its sample times: itself for a time base, none for a value the kernel finds over
every step), the level capabilities it needs (registry.CAPABILITIES), the condition under
which it is written (``CONDITIONS``), and its part in the energy account and in
``granchain plot``. From ``HISTORIES`` follow the levels' packing into
RunResult (``pack``), the units and time bases the store records, the output-size estimate
(``output_values``), the plot choices (``plot_choices``) and the energy channels
(``energy_terms``, ``channel_totals``).

Importing this module is cheap (no numpy, no numba): the CLI reads the plot choices from it.
The column numbers are structs.py's (the kernels' own ints); tests/test_histories.py checks
that they agree and that each kernel array's columns are declared once each.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from granchain.models.registry import Level
    from granchain.scene import Scene

# the kernels whose output a history is read from: chain1d's Chain1dSamples, the 2-D levels'
# Dem2dHistories (core/structs.py)
CHAIN1D, DEM2D = "chain1d", "dem2d"
# the column of a history no kernel column holds: the packing computes it on the rows of
# the field it names (the time bases, energy_error)
DERIVED = "derived"
# each kernel output field's time base (a field not here holds values found over every
# step: extrema and max_overlap, on no time base)
TIME_BASES: dict[str, dict[str, str]] = {
    CHAIN1D: {"contact_force": "t", "energy": "t", "sensor_signal": "t", "probe_force": "t",
              "dissipated_plastic": "t"},
    DEM2D: {"fast": "t", "slow": "t_guide", "probe_force": "t", "dissipated_plastic": "t_guide"},
}


@dataclass(frozen=True)
class Plot:
    """A ``granchain plot --quantity`` choice: every history that names it is drawn."""

    choice: str
    label: str  # its y axis, with the unit shown
    scale: float  # stored SI value x scale = the value drawn


# (kernel output field, column): None for the whole field, DERIVED for a computed history
Column = tuple[str, "int | str | None"]


@dataclass(frozen=True)
class History:
    """One stored history; see the module docstring."""

    name: str
    unit: str
    kernels: Mapping[str, Column]  # kernel -> where it records it (its time base follows)
    needs: frozenset[str] = frozenset()  # capabilities of the level (registry.CAPABILITIES)
    written_when: str = "always"  # a key of CONDITIONS
    # values per sample; "contacts": one per contact (N + 1); "probes": one per force probe
    # other than the wall (granchain.probes)
    width: int | str = 1
    # what its columns are, a dimension of granchain.simulate's Dataset (DIMENSIONS);
    # "": "<name>_j", numbered from 0
    dimension: str = ""
    # the energy account: "stored" or "dissipated" enter energy_error; "" does not
    energy: str = ""
    splits: str = ""  # the by-contact channel it totals (granchain.energy)
    from_start: bool = False  # stored as its change from the first sample
    plot: Plot | None = None

    def written(self, scene: Scene, level: Level) -> bool:
        """Whether a run of ``scene`` at ``level`` stores this history."""
        return self in written(scene, level)

    def time_base(self, kernel: str) -> str | None:
        """The dataset holding its sample times as ``kernel`` records it (a time base: its
        own name); None for a value found over every step."""
        return TIME_BASES[kernel].get(self.kernels[kernel][0])

    def columns(self, scene: Scene) -> int:
        """Values per sample in a run of ``scene``."""
        if self.width == "contacts":
            return scene.beads.count + 1
        if self.width == "probes":
            return len(_extra_probes(scene))
        return int(self.width)

    def values(self, scene: Scene, kernel: str, rows: Mapping[str, int]) -> int:
        """How many values it holds, ``rows`` the sample count of each time base."""
        base = self.time_base(kernel)
        return self.columns(scene) * (rows[base] if base else 1)


def kernel_of(level: Level) -> str:
    """The kernel whose output a level's histories are read from."""
    return CHAIN1D if level.module == "granchain.models.chain1d" else DEM2D


def _extra_probes(scene: Scene) -> list:
    """The force probes other than the wall (the wall's history is sensor_force)."""
    return [p for p in scene.sensors if p.place != "wall"]


def _guides_integrated(scene: Scene, level: Level) -> bool:
    return "beam_guides" in level.capabilities and not scene.guides.rigid


# name -> (predicate of a scene and its level, what it means): written_when
CONDITIONS: dict[str, tuple[Callable[[Scene, Level], bool], str]] = {
    "always": (lambda scene, level: True, "every run"),
    "sensor_cap": (lambda scene, level: scene.sensor_spring,
                   "the sensor cap is on (sensor.stiffness, sensor.cap_mass)"),
    "guides_integrated": (_guides_integrated, "the guides are elastic FE beams"),
    "plastic": (lambda scene, level: scene.contact.law("steel_steel") != "hertz" or (
        kernel_of(level) == DEM2D and scene.contact.law("steel_guide") != "hertz"),
                "a bead-bead contact, or on the 2-D levels a bead-guide one, runs a law that "
                "yields (contact.normal_law)"),
    "probes": (lambda scene, level: bool(_extra_probes(scene)),
               "a force probe other than the wall is asked for (sensors:)"),
    "viscoelastic_guides": (
        lambda scene, level: _guides_integrated(scene, level)
        and scene.guides.material.viscoelastic, "the integrated guides are viscoelastic"),
    "top_slider": (
        lambda scene, level: _guides_integrated(scene, level)
        and scene.guides.top_slide_force is not None,
        "the integrated guides have a top slider (guides.top_slide_force)"),
}

_ENERGY = Plot("energy", "energy (mJ)", 1e3)

# History.dimension -> what its coordinate numbers or names: a contact j lies between bead j
# and bead j + 1 (bead 0 the striker, bead N + 1 the sensor; docs/store.md); a probe is the
# probe table's row (the config's sensors: other than the wall, in order); a contact type
# is one of assembly.CONTACT_TYPES, in order
DIMENSIONS = {"contact": "contact (0 striker-bead 1, N bead N-sensor)",
              "probe": "force probe: the probe table's row",
              "contact_type": "contact type (assembly.CONTACT_TYPES)"}

# In the order the levels store them (the store's datasets of one run, as before). The
# columns are structs.py's: CHAIN1D_*_CONTACT of contact_force, CHAIN1D_*_ENERGY of energy,
# FAST_* of fast, SLOW_DEFLECTION, SLOW_ENERGY + ENERGY_*, SLOW_DISSIPATED + DISSIPATED_* of
# slow, EXTREMA_* of extrema.
HISTORIES: tuple[History, ...] = (
    History("t", "s", {CHAIN1D: ("energy", DERIVED), DEM2D: ("fast", DERIVED)}),
    History("sensor_force", "N", {CHAIN1D: ("contact_force", -1), DEM2D: ("fast", 0)},
            plot=Plot("sensor_force", "sensor force F (N)", 1.0)),
    History("striker_force", "N", {CHAIN1D: ("contact_force", 0), DEM2D: ("fast", 1)},
            plot=Plot("striker_force", "striker force (N)", 1.0)),
    History("contact_forces", "N", {CHAIN1D: ("contact_force", None)}, width="contacts",
            dimension="contact"),
    History("t_guide", "s", {DEM2D: ("slow", DERIVED)}),
    History("guide_deflection", "m", {DEM2D: ("slow", 0)},
            plot=Plot("guide_deflection", "guide deflection δ at mid-height (mm)", 1e3)),
    History("energy_kinetic", "J", {CHAIN1D: ("energy", 0), DEM2D: ("slow", 1)},
            energy="stored", plot=_ENERGY),
    History("energy_contact", "J", {CHAIN1D: ("energy", 1), DEM2D: ("slow", 2)},
            energy="stored", plot=_ENERGY),
    History("energy_guide_strain", "J", {DEM2D: ("slow", 3)},
            energy="stored", plot=_ENERGY),
    History("energy_gravity", "J", {CHAIN1D: ("energy", 2), DEM2D: ("slow", 4)},
            energy="stored", from_start=True, plot=_ENERGY),
    History("energy_dissipated", "J", {CHAIN1D: ("energy", 3)}, energy="dissipated",
            splits="normal", plot=_ENERGY),
    History("energy_dissipated_normal", "J", {DEM2D: ("slow", 5)},
            energy="dissipated", splits="normal", plot=_ENERGY),
    History("energy_dissipated_tangential", "J", {DEM2D: ("slow", 6)},
            energy="dissipated", splits="tangential", plot=_ENERGY),
    History("energy_dissipated_sliding", "J", {DEM2D: ("slow", 7)},
            energy="dissipated", splits="sliding", plot=_ENERGY),
    History("energy_dissipated_structural", "J", {DEM2D: ("slow", 8)},
            energy="dissipated", plot=_ENERGY),
    # the work of yielding (core/normal_law.py), where a contact runs a law that yields
    History("energy_dissipated_plastic", "J", {CHAIN1D: ("dissipated_plastic", None),
                                               DEM2D: ("dissipated_plastic", None)},
            written_when="plastic", energy="dissipated", plot=_ENERGY),
    History("energy_error", "J",
            {CHAIN1D: ("energy", DERIVED), DEM2D: ("slow", DERIVED)}, plot=_ENERGY),
    # what the transducer reads, k_s x the cap's compression, on the contact force's base
    History("sensor_signal", "N", {CHAIN1D: ("sensor_signal", None), DEM2D: ("fast", 2)},
            needs=frozenset({"sensor_cap"}), written_when="sensor_cap"),
    # the force probes other than the wall, one column each in sensors: order (granchain.probes)
    History("probe_force", "N", {CHAIN1D: ("probe_force", None), DEM2D: ("probe_force", None)},
            written_when="probes", width="probes", dimension="probe"),
    History("energy_dissipated_viscoelastic", "J", {DEM2D: ("slow", 9)},
            needs=frozenset({"beam_guides"}), written_when="viscoelastic_guides",
            energy="dissipated", plot=_ENERGY),
    History("energy_dissipated_top_slider", "J", {DEM2D: ("slow", 10)},
            needs=frozenset({"top_plate"}), written_when="top_slider", energy="dissipated",
            plot=_ENERGY),
    # the kernel's extrema over every step (docs/accuracy.md): one value each; max_overlap
    # one per contact type (assembly.CONTACT_TYPES)
    History("step_peak_force", "N", {CHAIN1D: ("extrema", 0), DEM2D: ("extrema", 0)}),
    History("step_peak_time", "s", {CHAIN1D: ("extrema", 1), DEM2D: ("extrema", 1)}),
    History("max_overlap", "m",
            {CHAIN1D: ("max_overlap", None), DEM2D: ("max_overlap", None)}, width=4,
            dimension="contact_type"),
    History("step_max_deflection", "m", {DEM2D: ("extrema", 2)},
            needs=frozenset({"beam_guides"}), written_when="guides_integrated"),
)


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
    column: int | str | None
    time_base: str | None


# (kernel, capabilities) -> (the HISTORIES it was made from, what such a level can write):
# a run packs in microseconds (chain1d's whole run takes 0.4 ms)
_CANDIDATES: dict[tuple[str, frozenset[str]], tuple[tuple[History, ...], list[Recorded]]] = {}


def _candidates(kernel: str, caps: frozenset[str]) -> list[Recorded]:
    """What a level of this kernel and these capabilities can write, in storing order: the
    sampled histories, then those found over every step (no time base)."""
    cached = _CANDIDATES.get((kernel, caps))
    if cached is None or cached[0] is not HISTORIES:  # a test may extend HISTORIES
        rows = [Recorded(h, *h.kernels[kernel], h.time_base(kernel)) for h in HISTORIES
                if kernel in h.kernels and h.needs <= caps]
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
    return sum(h.values(scene, kernel, rows) for h in written(scene, level))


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
