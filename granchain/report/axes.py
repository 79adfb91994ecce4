"""Which key a per-run figure draws along x, as series (colours) and as panels (facets).

A key is ``offset`` or ``striker.mass`` (the summary columns offset_mm, striker_mass_g) or
a dotted config key that is a column of the summary table: a ``matrix:`` axis, or a key in
which the store's parameter variants differ (report.variants). Values are SI in the table
except offset and striker mass (mm and g); a figure shows every key in a unit with an SI
prefix that suits its values (GPa for a modulus of 1e9 Pa, mm for lengths below 1 m).
Every other key that takes several values among a figure's rows splits its series further
(a line style and marker each), so no line joins runs of different parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from granchain.errors import GranchainError
from granchain.keys import unit_of
from granchain.report.variants import format_value

# The two classic axes: key -> (table column, factor from the column to SI, SI unit).
CLASSIC = {"offset": ("offset_mm", 1e-3, "m"), "striker.mass": ("striker_mass_g", 1e-3, "kg")}
# Their config spellings, accepted as well.
ALIASES = {"offsets": "offset", "striker.masses": "striker.mass"}
DEFAULT_X, DEFAULT_SERIES = "striker.mass", "offset"
# Names of the classic axes on a figure: (axis label, symbol).
CLASSIC_NAMES = {"offset": ("offset Δ", "Δ"), "striker.mass": ("striker mass M", "M")}
PREFIXES = {-9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G"}
# Units an SI prefix goes on: the SI unit and the unit the prefix is put on (kg: on g).
PREFIXED = {"m": ("m", 1.0), "kg": ("g", 1e3), "s": ("s", 1.0), "Pa": ("Pa", 1.0),
            "N": ("N", 1.0), "Hz": ("Hz", 1.0), "N/m": ("N/m", 1.0), "J": ("J", 1.0)}


@dataclass(frozen=True)
class Key:
    """One key a figure can be drawn over: its table column, how to turn the column into
    the unit it is shown in, and that unit."""

    key: str
    column: str
    scale: float  # displayed value = column value * scale
    unit: str  # the displayed unit ("" for a ratio or text)
    numeric: bool = True

    @property
    def label(self) -> str:
        """The axis label: "striker mass M (g)", "materials.ptfe.youngs_modulus (GPa)"."""
        name = CLASSIC_NAMES.get(self.key, (self.key, ""))[0]
        return f"{name} ({self.unit})" if self.unit else name

    def value_label(self, value: Any) -> str:
        """A value in a legend or a panel title: "Δ = 40.5 mm", "... = 1 GPa"."""
        if self.key == "offset" and value == 0:
            return "straight (Δ = 0)"
        name = CLASSIC_NAMES.get(self.key, ("", self.key))[1]
        if not self.numeric:
            return f"{name} = {format_value(value)}"
        if not math.isfinite(float(value)):
            return f"{name}: not set"
        shown = float(value) * self.scale
        return f"{name} = {shown:.4g}" + (f" {self.unit}" if self.unit else "")

    def shown(self, values) -> np.ndarray:
        return np.asarray(values, dtype=float) * self.scale


def display_unit(si_unit: str, values) -> tuple[float, str]:
    """(factor from SI, unit) that shows ``values`` (SI) with an SI prefix, the largest
    magnitude between 1 and 1000 (kg shown in g, kg or t never)."""
    if si_unit not in PREFIXED:
        return 1.0, si_unit
    base, factor = PREFIXED[si_unit]
    finite = np.abs(np.asarray(values, dtype=float) * factor)
    finite = finite[np.isfinite(finite) & (finite > 0)]
    if finite.size == 0:
        return factor, base
    exponent = int(math.floor(math.log10(finite.max()) / 3.0)) * 3
    exponent = min(max(exponent, min(PREFIXES)), max(PREFIXES))
    if si_unit == "kg":
        exponent = min(exponent, 0)  # g, not kg: as the striker masses are shown
    return factor * 10.0 ** -exponent, PREFIXES[exponent] + base


def value_text(key: str, value: Any, among) -> str:
    """"key = value unit" with the unit prefix that suits ``among`` (the key's values):
    "materials.ptfe.youngs_modulus = 474.3 MPa"; a text value as it is."""
    if not _is_number(value):
        return f"{key} = {format_value(value)}"
    scale, unit = display_unit(unit_of(key), among)
    return f"{key} = {float(value) * scale:.4g}" + (f" {unit}" if unit else "")


def available(table: pd.DataFrame, keys: tuple[str, ...]) -> list[str]:
    """The keys a figure can be drawn over: offset, striker.mass, then ``keys`` (the
    table's study columns) that the table has."""
    return [*CLASSIC, *(k for k in keys if k in table.columns)]


def resolve(key: str, table: pd.DataFrame, keys: tuple[str, ...], option: str,
            where: str) -> Key:
    """The Key named ``key`` (an alias of a classic axis accepted); a GranchainError of one
    line listing the available keys when the table has no such column."""
    key = ALIASES.get(key.strip(), key.strip())
    if key in CLASSIC:
        column, _, _ = CLASSIC[key]
        return Key(key, column, 1.0, "mm" if key == "offset" else "g")
    if key not in keys or key not in table.columns:
        raise GranchainError(f"{where}: {option} {key!r} is not a key of this store's runs; "
                             f"available: {', '.join(available(table, keys))}")
    values = table[key]
    numeric = pd.api.types.is_numeric_dtype(values)
    if not numeric:
        return Key(key, key, 1.0, "", numeric=False)
    scale, unit = display_unit(unit_of(key), values)
    return Key(key, key, scale, unit)


@dataclass(frozen=True)
class View:
    """What the per-run figures draw along x, as series and as panels (facet may be None).
    ``others``: the study keys left, each of which splits the series further."""

    x: Key
    series: Key
    facet: Key | None
    others: tuple[Key, ...] = ()

    def used(self) -> set[str]:
        return {k.key for k in (self.x, self.series, self.facet) if k is not None}


def make_view(table: pd.DataFrame, keys: tuple[str, ...], where: str, x: str | None = None,
              series: str | None = None, facet: str | None = None) -> View:
    """The View of ``table`` (its study columns ``keys``) for the options given (None: the
    default, striker mass along x and one series per offset). A key named twice is an
    error of one line."""
    canonical = {o: ALIASES.get(k.strip(), k.strip()) for o, k in
                 (("--x", x), ("--series", series), ("--facet", facet)) if k is not None}
    for opt, default in (("--x", DEFAULT_X), ("--series", DEFAULT_SERIES)):
        if opt not in canonical:  # the default, or the other classic axis when it is taken
            free = [k for k in (default, *CLASSIC, *keys) if k not in canonical.values()]
            if not free:  # e.g. --facet striker.mass on runs differing in offset and mass
                taken = ", ".join(f"{o} {k}" for o, k in canonical.items())
                raise GranchainError(f"{where}: {opt}: expected a key the other options "
                                     f"leave, got none ({taken}; the runs' keys are only "
                                     f"{', '.join(available(table, keys))}): leave out "
                                     "--facet")
            canonical[opt] = free[0]
    resolved = {opt: resolve(k, table, keys, opt, where) for opt, k in canonical.items()}
    names = [k.key for k in resolved.values()]
    for k in resolved.values():
        if names.count(k.key) > 1:
            given = " and ".join(o for o, kk in resolved.items() if kk.key == k.key)
            raise GranchainError(f"{where}: {given} name the same key {k.key!r}; give each "
                                 "option another key")
    used = set(names)
    others = tuple(resolve(k, table, keys, "key", where) for k in available(table, keys)
                   if k not in used)
    return View(resolved["--x"], resolved["--series"], resolved.get("--facet"), others)


def ordered(values) -> list:
    """Distinct values in order: numbers ascending, then texts, then NaN (no such key)."""
    distinct = list(dict.fromkeys(_same_nan(v) for v in values))
    return sorted(distinct, key=_rank_of)


# One NaN object for "no such key": equal to itself by identity, so it can be a dict key.
NAN = float("nan")


def _same_nan(v: Any) -> Any:
    return NAN if _missing(v) else v


def _rank_of(v: Any) -> tuple:
    if _missing(v):
        return (2, 0.0, "")
    return (0, float(v), "") if _is_number(v) else (1, 0.0, str(v))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _missing(v: Any) -> bool:
    return _is_number(v) and not math.isfinite(float(v))


@dataclass
class Series:
    """One line of a figure: its panel, its series value, the other keys that vary with
    their values here and the rank of those values (its line style), and its rows."""

    facet: Any
    value: Any
    keys: tuple[Key, ...]
    rest: tuple
    rank: int
    rows: pd.DataFrame  # sorted by x


def split(view: View, rows: pd.DataFrame, reference: pd.DataFrame | None = None
          ) -> tuple[list, list[Series]]:
    """(panel values, series) of ``rows``: by panel, series value, then the values of the
    other keys that vary among ``rows``, their line style ranked over ``reference``
    (default: ``rows``; the whole report, so a style means the same in every figure);
    each series' rows in order of x."""
    reference = rows if reference is None else reference
    varying = tuple(k for k in view.others if len(ordered(rows[k.column])) > 1)
    ranks = {t: i for i, t in enumerate(ordered_tuples(reference, varying))}
    facets = ordered(rows[view.facet.column]) if view.facet else [None]
    out = []
    for f in facets:
        in_panel = rows if view.facet is None else rows[_equal(rows[view.facet.column], f)]
        for value in ordered(in_panel[view.series.column]):
            group = in_panel[_equal(in_panel[view.series.column], value)]
            for rest in ordered_tuples(group, varying):
                sub = group
                for k, v in zip(varying, rest, strict=True):
                    sub = sub[_equal(sub[k.column], v)]
                out.append(Series(f, value, varying, rest, ranks.get(rest, 0),
                                  sub.sort_values(view.x.column, kind="stable")))
    return facets, out


def ordered_tuples(rows: pd.DataFrame, keys: list[Key]) -> list[tuple]:
    """The distinct value tuples of ``keys`` among ``rows``, in order of their values."""
    if not keys:
        return [()]
    tuples = dict.fromkeys(tuple(_same_nan(v) for v in t)
                           for t in zip(*(rows[k.column] for k in keys), strict=True))
    return sorted(tuples, key=lambda t: tuple(_rank_of(v) for v in t))


def _equal(column: pd.Series, value: Any) -> np.ndarray:
    if _missing(value):
        return pd.isna(column).to_numpy()
    if _is_number(value):
        return np.isclose(column.to_numpy(dtype=float), float(value), rtol=1e-12, atol=0.0)
    return (column == value).to_numpy()
