"""Every history a run can store, declared once (docs/extending.md, "A history").

A ``History`` names its dataset, its unit, where each kernel records it (the kernel output's
field and its column; the field gives its time base, the dataset holding its sample times:
itself for a time base, none for a value the kernel finds over every step), the level
capabilities it needs (registry.CAPABILITIES), the condition under which it is written (a key
of granchain.histories.CONDITIONS), and its part in the energy account and in
``granchain plot``.

The declaration lives in core/ because the kernels' columns are derived from it: a column
named by a constant (``("fast", "FAST_SIGNAL")``) is numbered here (``layout``), and
core/structs.py defines the constant, and each packed array's width, from that numbering.
The kernels read those constants as plain ints (numba freezes them at compile time), and an
edit here recompiles every kernel (the cache is keyed by every file of core/). Pure Python,
importing nothing: the CLI reads the plot choices from it. granchain/histories.py builds on
it what follows: what a run writes, the packing, the units and time bases, the output size,
the plot choices and the energy channels.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

# the kernels whose output a history is read from: chain1d's Chain1dSamples, the 2-D levels'
# Dem2dHistories (core/structs.py); both record every contact's normal force at each sample
# (``contact_force``, c = 0 the striker on bead 1 .. N bead N on the sensor)
CHAIN1D, DEM2D = "chain1d", "dem2d"
# the 3-D holder's kernel (core/dem3d.py): models/dem3d.py packs its output into one field
# per history, named as the history, on the time bases t (contact_force) and t_guide
DEM3D = "dem3d"
# the column of a history no kernel column holds: the packing computes it on the rows of
# the field it names (the time bases, energy_error)
DERIVED = "derived"
# each kernel output field's time base (a field not here holds values found over every
# step: extrema and max_overlap, on no time base)
TIME_BASES: dict[str, dict[str, str]] = {
    CHAIN1D: {"contact_force": "t", "energy": "t", "sensor_signal": "t", "probe_force": "t",
              "dissipated_plastic": "t"},
    DEM2D: {"fast": "t", "contact_force": "t", "slow": "t_guide", "probe_force": "t",
            "dissipated_plastic": "t_guide"},
    DEM3D: {"contact_force": "t", "sensor_signal": "t", "probe_force": "t",
            **dict.fromkeys(("guide_deflection", "guide_deflection_out_of_plane",
                             "bead_out_of_plane", "energy_kinetic", "energy_contact",
                             "energy_guide_strain", "energy_gravity",
                             "energy_dissipated_normal", "energy_dissipated_tangential",
                             "energy_dissipated_sliding", "energy_dissipated_structural",
                             "energy_dissipated_plastic",
                             "energy_dissipated_viscoelastic",
                             "energy_guide_axial", "energy_guide_torsion",
                             "energy_guide_bending_in_plane",
                             "energy_guide_bending_out_of_plane",
                             "energy_dissipated_top_slider"), "t_guide")},
}
# the state histories' fields (solver.state_sample_rate; structs.Chain1dStates and
# Dem2dStates), each a whole array on the time base t_state, on every kernel that has it
STATE_FIELDS = ("bead_position", "bead_velocity", "bead_spin", "contact_normal_force",
                "contact_tangential_force", "guide_displacement", "tube_displacement")
for _bases in TIME_BASES.values():
    _bases.update(dict.fromkeys(STATE_FIELDS, "t_state"))
# The kernel arrays whose columns are histories, numbered from the declaration: field ->
# (the constant of its width, its blocks in column order). A block holds the columns whose
# constants start with its prefix, in declaration order (the first history naming a constant
# places it; a later one reads the same column). A block after the first is a kernel vector
# copied in whole (dem2d's energies ENERGY_*, its dissipated totals DISSIPATED_*): its
# constants count from its start, SLOW_ENERGY, and its width is ENERGY_ENTRIES. A field
# name has one layout on every kernel (extrema).
ARRAYS: dict[str, tuple[str, tuple[str, ...]]] = {
    "fast": ("FAST_ENTRIES", ("FAST",)),
    "slow": ("SLOW_ENTRIES", ("SLOW", "ENERGY", "DISSIPATED")),
    "energy": ("CHAIN1D_ENERGY_ENTRIES", ("CHAIN1D",)),
    "extrema": ("EXTREMA_ENTRIES", ("EXTREMA",)),
}
# the contact types' names, defined once (assembly.CONTACT_TYPES is this), in the order of
# the kernels' ints (structs.OVERLAP_*, assembly's kinds): max_overlap and the by-contact
# energy split store one value of each
CONTACT_TYPES = ("striker_bead", "bead_bead", "bead_sensor", "bead_guide")


@dataclass(frozen=True)
class Plot:
    """A ``granchain plot --quantity`` choice: every history that names it is drawn."""

    choice: str
    label: str  # its y axis, with the unit shown
    scale: float  # stored SI value x scale = the value drawn


# (kernel output field, column): the column is a constant's name (a field of ARRAYS: its
# column, numbered by ``layout``), an int (a column the field's own layout fixes:
# contact_force's contact c, -1 the last), None (the whole field) or DERIVED (computed)
Column = tuple[str, "int | str | None"]


@dataclass(frozen=True)
class History:
    """One stored history; see the module docstring."""

    name: str
    unit: str
    kernels: Mapping[str, Column]  # kernel -> where it records it (its time base follows)
    needs: frozenset[str] = frozenset()  # capabilities of the level (registry.CAPABILITIES)
    written_when: str = "always"  # a key of granchain.histories.CONDITIONS
    # values per sample; "contacts": one per contact (N + 1); "probes": one per force probe
    # other than the wall (granchain.probes); "beads": one per bead (N); "bead_vectors": one
    # per bead and axis (chain1d N, the 2-D levels N x 2); "guide_nodes": one per guide,
    # node and axis (granchain.histories.columns)
    width: int | str = 1
    # what its columns are, a dimension of granchain.simulate's Dataset
    # (granchain.histories.DIMENSIONS); "": "<name>_j", numbered from 0; two names apart by
    # a space: a history of two axes after its time base (the second on the 2-D levels only
    # where chain1d stores one: "bead axis")
    dimension: str = ""
    # the energy account: "stored" or "dissipated" enter energy_error; "" does not
    energy: str = ""
    splits: str = ""  # the by-contact channel it totals (granchain.energy)
    from_start: bool = False  # stored as its change from the first sample
    plot: Plot | None = None

    def time_base(self, kernel: str) -> str | None:
        """The dataset holding its sample times as ``kernel`` records it (a time base: its
        own name); None for a value found over every step."""
        return TIME_BASES[kernel].get(self.kernels[kernel][0])


def named_column(column: int | str | None) -> bool:
    """Whether a declared column is a constant's name (numbered by ``layout``)."""
    return isinstance(column, str) and column != DERIVED


def layout(histories: Iterable[History]) -> tuple[dict[str, int], dict[str, int]]:
    """The kernels' columns from the declaration: (every constant core/structs.py defines
    -> its int: the named columns, counted from their block's start, each later block's
    start and width, each array's width; each named column -> its column in its array)."""
    blocks = {field: {prefix: [] for prefix in prefixes}
              for field, (_width, prefixes) in ARRAYS.items()}
    field_of: dict[str, str] = {}
    for h in histories:
        for field, column in h.kernels.values():
            if isinstance(column, int) and field in ARRAYS:
                raise ValueError(f"history {h.name!r}: column {column} of {field!r}: name its "
                                 f"constant (columns of {field!r} are numbered here)")
            if not named_column(column):
                continue
            if field not in ARRAYS:
                raise ValueError(f"history {h.name!r}: column {column!r} of {field!r}, an "
                                 f"array with no layout (expected one of {', '.join(ARRAYS)})")
            if field_of.setdefault(column, field) != field:
                raise ValueError(f"history {h.name!r}: column {column!r} of {field!r} is "
                                 f"already a column of {field_of[column]!r}")
            prefix = next((p for p in ARRAYS[field][1] if column.startswith(p + "_")), None)
            if prefix is None:
                raise ValueError(f"history {h.name!r}: column {column!r} of {field!r} starts "
                                 f"with none of {', '.join(p + '_' for p in ARRAYS[field][1])}")
            if column not in blocks[field][prefix]:
                blocks[field][prefix].append(column)
    constants: dict[str, int] = {}
    columns: dict[str, int] = {}

    def define(name: str, value: int) -> None:
        if name in constants:
            raise ValueError(f"column constant {name!r} defined twice")
        constants[name] = value

    for field, (width, prefixes) in ARRAYS.items():
        start = 0
        for i, prefix in enumerate(prefixes):
            names = blocks[field][prefix]
            if i:
                define(f"{prefixes[0]}_{prefix}", start)
                define(f"{prefix}_ENTRIES", len(names))
            for k, name in enumerate(names):
                define(name, k if i else start + k)
                columns[name] = start + k
            start += len(names)
        define(width, start)
    return constants, columns


_ENERGY = Plot("energy", "energy (mJ)", 1e3)

# In the order the levels store them (the store's datasets of one run, as before). The
# named columns give core/structs.py's constants: FAST_* of fast, SLOW_DEFLECTION, ENERGY_*
# and DISSIPATED_* of slow, CHAIN1D_*_ENERGY of chain1d's energy, EXTREMA_* of extrema.
HISTORIES: tuple[History, ...] = (
    History("t", "s", {CHAIN1D: ("energy", DERIVED), DEM2D: ("fast", DERIVED),
                       DEM3D: ("contact_force", DERIVED)}),
    # contact -1, the last bead on the sensor
    History("sensor_force", "N", {CHAIN1D: ("contact_force", -1), DEM2D: ("contact_force", -1),
                                  DEM3D: ("contact_force", -1)},
            plot=Plot("sensor_force", "sensor force F (N)", 1.0)),
    # contact 0, the striker on the first bead
    History("striker_force", "N",
            {CHAIN1D: ("contact_force", 0), DEM2D: ("contact_force", 0),
             DEM3D: ("contact_force", 0)},
            plot=Plot("striker_force", "striker force (N)", 1.0)),
    # every contact's normal force at solver.sample_rate, every level (the wave analysis,
    # the space-time diagram and the probes read it)
    History("contact_forces", "N", {CHAIN1D: ("contact_force", None),
                                    DEM2D: ("contact_force", None),
                                    DEM3D: ("contact_force", None)},
            width="contacts", dimension="contact"),
    History("t_guide", "s", {DEM2D: ("slow", DERIVED), DEM3D: ("guide_deflection", DERIVED)}),
    # dem3d-fe: the mean of the right side's tubes at their mid-height nodes, in the plane (x)
    History("guide_deflection", "m", {DEM2D: ("slow", "SLOW_DEFLECTION"),
                                      DEM3D: ("guide_deflection", None)},
            plot=Plot("guide_deflection", "guide deflection δ at mid-height (mm)", 1e3)),
    # ... and out of it (z)
    History("guide_deflection_out_of_plane", "m",
            {DEM3D: ("guide_deflection_out_of_plane", None)}, needs=frozenset({"out_of_plane"}),
            plot=Plot("guide_deflection_out_of_plane",
                      "out-of-plane deflection at mid-height (µm)", 1e6)),
    # each bead centre's z: the growth of an out-of-plane imperfection
    History("bead_out_of_plane", "m", {DEM3D: ("bead_out_of_plane", None)},
            needs=frozenset({"out_of_plane"}), width="beads", dimension="bead"),
    History("energy_kinetic", "J", {CHAIN1D: ("energy", "CHAIN1D_KINETIC_ENERGY"),
                                    DEM2D: ("slow", "ENERGY_KINETIC"),
                                    DEM3D: ("energy_kinetic", None)},
            energy="stored", plot=_ENERGY),
    History("energy_contact", "J", {CHAIN1D: ("energy", "CHAIN1D_CONTACT_ENERGY"),
                                    DEM2D: ("slow", "ENERGY_CONTACT"),
                                    DEM3D: ("energy_contact", None)},
            energy="stored", plot=_ENERGY),
    History("energy_guide_strain", "J", {DEM2D: ("slow", "ENERGY_STRAIN"),
                                         DEM3D: ("energy_guide_strain", None)},
            energy="stored", plot=_ENERGY),
    # from its first sample (dem3d-fe: as packed, a whole field)
    History("energy_gravity", "J", {CHAIN1D: ("energy", "CHAIN1D_GRAVITY_ENERGY"),
                                    DEM2D: ("slow", "ENERGY_GRAVITY"),
                                    DEM3D: ("energy_gravity", None)},
            energy="stored", from_start=True, plot=_ENERGY),
    History("energy_dissipated", "J", {CHAIN1D: ("energy", "CHAIN1D_DISSIPATED_ENERGY")},
            energy="dissipated", splits="normal", plot=_ENERGY),
    History("energy_dissipated_normal", "J", {DEM2D: ("slow", "DISSIPATED_NORMAL"),
                                               DEM3D: ("energy_dissipated_normal", None)},
            energy="dissipated", splits="normal", plot=_ENERGY),
    History("energy_dissipated_tangential", "J", {DEM2D: ("slow", "DISSIPATED_TANGENTIAL"),
                                               DEM3D: ("energy_dissipated_tangential", None)},
            energy="dissipated", splits="tangential", plot=_ENERGY),
    History("energy_dissipated_sliding", "J", {DEM2D: ("slow", "DISSIPATED_SLIDING"),
                                               DEM3D: ("energy_dissipated_sliding", None)},
            energy="dissipated", splits="sliding", plot=_ENERGY),
    History("energy_dissipated_structural", "J", {DEM2D: ("slow", "DISSIPATED_STRUCTURAL"),
                                               DEM3D: ("energy_dissipated_structural", None)},
            energy="dissipated", plot=_ENERGY),
    # the work of yielding (core/normal_law.py), where a contact runs a law that yields
    History("energy_dissipated_plastic", "J", {CHAIN1D: ("dissipated_plastic", None),
                                               DEM2D: ("dissipated_plastic", None),
                                               DEM3D: ("energy_dissipated_plastic", None)},
            written_when="plastic", energy="dissipated", plot=_ENERGY),
    History("energy_error", "J",
            {CHAIN1D: ("energy", DERIVED), DEM2D: ("slow", DERIVED),
             DEM3D: ("guide_deflection", DERIVED)}, plot=_ENERGY),
    # dem3d-fe: energy_guide_strain by mechanism (core.beam3d.strain_energy_by_mechanism),
    # parts of it, outside the account
    *(History(f"energy_guide_{part}", "J", {DEM3D: (f"energy_guide_{part}", None)},
              needs=frozenset({"out_of_plane"}), plot=_ENERGY)
      for part in ("axial", "torsion", "bending_in_plane", "bending_out_of_plane")),
    # what the transducer reads, k_s x the cap's compression, on the contact force's base
    History("sensor_signal", "N",
            {CHAIN1D: ("sensor_signal", None), DEM2D: ("fast", "FAST_SIGNAL"),
             DEM3D: ("sensor_signal", None)},
            needs=frozenset({"sensor_cap"}), written_when="sensor_cap"),
    # the force probes other than the wall, one column each in sensors: order (granchain.probes)
    History("probe_force", "N", {CHAIN1D: ("probe_force", None), DEM2D: ("probe_force", None),
                                 DEM3D: ("probe_force", None)},
            written_when="probes", width="probes", dimension="probe"),
    # the guides' Maxwell arms (core/prony.py)
    History("energy_dissipated_viscoelastic", "J", {DEM2D: ("slow", "DISSIPATED_VISCOELASTIC"),
                                                    DEM3D: ("energy_dissipated_viscoelastic",
                                                            None)},
            needs=frozenset({"beam_guides"}), written_when="viscoelastic_guides",
            energy="dissipated", plot=_ENERGY),
    # the top slider's Coulomb work (threshold x slip)
    History("energy_dissipated_top_slider", "J", {DEM2D: ("slow", "DISSIPATED_TOP_SLIDER"),
                                                  DEM3D: ("energy_dissipated_top_slider",
                                                          None)},
            needs=frozenset({"beam_guides"}), written_when="top_slider", energy="dissipated",
            plot=_ENERGY),
    # the kernel's extrema over every step (docs/accuracy.md): one value each; max_overlap
    # one per contact type (CONTACT_TYPES); chain1d writes 0 in
    # EXTREMA_MAX_DEFLECTION (the field's one layout), not stored
    History("step_peak_force", "N", {CHAIN1D: ("extrema", "EXTREMA_PEAK_FORCE"),
                                     DEM2D: ("extrema", "EXTREMA_PEAK_FORCE"),
                                     DEM3D: ("extrema", "EXTREMA_PEAK_FORCE")}),
    History("step_peak_time", "s", {CHAIN1D: ("extrema", "EXTREMA_PEAK_TIME"),
                                    DEM2D: ("extrema", "EXTREMA_PEAK_TIME"),
                                    DEM3D: ("extrema", "EXTREMA_PEAK_TIME")}),
    # dem3d-fe's bead_guide: one tube's own overlap (the 2-D levels': the in-plane one)
    History("max_overlap", "m",
            {CHAIN1D: ("max_overlap", None), DEM2D: ("max_overlap", None),
             DEM3D: ("max_overlap", None)},
            width=len(CONTACT_TYPES), dimension="contact_type"),
    History("step_max_deflection", "m", {DEM2D: ("extrema", "EXTREMA_MAX_DEFLECTION"),
                                         DEM3D: ("extrema", "EXTREMA_MAX_DEFLECTION")},
            needs=frozenset({"beam_guides"}), written_when="guides_integrated"),
    # the state at solver.state_sample_rate (docs/store.md, "State histories"): beads 1..N,
    # chain1d the coordinate along the chain (its height), the 2-D levels x and y
    History("t_state", "s", {CHAIN1D: ("bead_position", DERIVED),
                             DEM2D: ("bead_position", DERIVED),
                             DEM3D: ("bead_position", DERIVED)}, written_when="state"),
    # dem3d-fe: x, y and z
    History("bead_position", "m", {CHAIN1D: ("bead_position", None),
                                   DEM2D: ("bead_position", None),
                                   DEM3D: ("bead_position", None)},
            written_when="state", width="bead_vectors", dimension="bead axis"),
    History("bead_velocity", "m/s", {CHAIN1D: ("bead_velocity", None),
                                     DEM2D: ("bead_velocity", None),
                                     DEM3D: ("bead_velocity", None)},
            written_when="state", width="bead_vectors", dimension="bead axis"),
    History("bead_spin", "rad/s", {DEM2D: ("bead_spin", None)}, written_when="state",
            width="beads", dimension="bead"),
    # dem3d-fe: the spin vector, global x, y, z
    History("bead_spin_vector", "rad/s", {DEM3D: ("bead_spin", None)}, written_when="state",
            needs=frozenset({"out_of_plane"}), width="bead_vectors", dimension="bead axis"),
    History("contact_normal_force", "N", {CHAIN1D: ("contact_normal_force", None),
                                          DEM2D: ("contact_normal_force", None),
                                          DEM3D: ("contact_normal_force", None)},
            written_when="state", width="contacts", dimension="contact"),
    History("contact_tangential_force", "N", {DEM2D: ("contact_tangential_force", None)},
            written_when="state", width="contacts", dimension="contact"),
    History("guide_displacement", "m", {DEM2D: ("guide_displacement", None)},
            needs=frozenset({"beam_guides"}), written_when="state_guides",
            width="guide_nodes", dimension="guide node axis"),
    # dem3d-fe: each tube node's displacement in global x, y, z (tubes in geometry3d's order)
    History("tube_displacement", "m", {DEM3D: ("tube_displacement", None)},
            needs=frozenset({"out_of_plane"}), written_when="state_guides",
            width="tube_nodes", dimension="tube node axis"),
)
