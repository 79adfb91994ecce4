"""Measured data: a CSV of measurements and its optional YAML sidecar, checked once, here,
into typed objects in SI (docs/validation.md, "The data format").

The CSV has one row per measurement: ``quantity`` (a name of ``QUANTITY_NAMES``, mapped
onto the derived-quantity registry, granchain/quantities.py), the scene keys it was measured
at (``offset_<unit>``, ``striker_mass_<unit>``, or any dotted config key whose values carry
their unit), ``value``, ``std`` (one standard uncertainty, in the row's unit; empty: the
sidecar's default), ``unit`` and ``source``. The sidecar (the CSV's stem with .yaml) states
the analysis conventions the quantities were measured under and the default uncertainties.
Every error is one line naming the file, the row (and its line) and the column.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granchain import keys
from granchain.config import SCHEMA, ConfigError, parse_yaml, shown, text_si
from granchain.errors import GranchainError
from granchain.keys import KeyPath
from granchain.scene import Field
from granchain.text_files import TextFile, read_text_file
from granchain.units import DIMENSIONS, UnitError, _registry, a_kind, excerpt, to_si


class DataError(GranchainError, ValueError):
    """A measured-data file (CSV or sidecar) that cannot be read as it is; the message names
    the file, the row and the column (or the sidecar's key)."""


@dataclass(frozen=True)
class QuantitySpec:
    """A measurable quantity: its registry name, SI unit (pint spelling) and what it is."""

    registry: str  # granchain.quantities name
    si_unit: str  # "" for a ratio
    dimension: str  # for messages: 'a force (N)'


# The data's quantity names -> the registry's. The registry's own names are accepted too.
QUANTITY_NAMES: dict[str, QuantitySpec] = {
    "peak_force": QuantitySpec("peak_force_N", "N", "a force (N)"),
    "impulse": QuantitySpec("impulse_Ns", "N*s", "a momentum (N s)"),
    "energy": QuantitySpec("energy_J", "J", "an energy (J)"),
    "energy_ratio": QuantitySpec("energy_ratio", "", "a ratio (1)"),
    "max_deflection": QuantitySpec("max_deflection_m", "m", "a length (m)"),
    "arrival": QuantitySpec("arrival_s", "s", "a time (s)"),
    "peak_time": QuantitySpec("peak_time_s", "s", "a time (s)"),
    "preload": QuantitySpec("preload_N", "N", "a force (N)"),
}
BY_REGISTRY = {spec.registry: name for name, spec in QUANTITY_NAMES.items()}

FIXED_COLUMNS = ("quantity", "value", "std", "unit", "source")
REQUIRED_COLUMNS = ("quantity", "value", "unit")
# column stems that carry their unit in the column's name: offset_mm, striker_mass_g
UNIT_COLUMNS = {"offset": ("offsets", "length"), "striker_mass": ("striker.masses", "mass")}
MAX_DATA_BYTES = 10_000_000
# The largest |value| and std, and the smallest std, in SI that a row may give: the residual
# z = (model - data) / u and the cost 1/2 sum z^2 are then finite floats (|z| < ~1e150, so
# z^2 < 1e300 even summed over millions of rows); beyond, u's squares or z^2 overflow (1e308
# raised OverflowError) or a tiny u's square underflows to 0. No measurement is near them.
MAGNITUDE = 1e75
DATA_FILE = TextFile("measured-data file", MAX_DATA_BYTES)
SIDECAR_FILE = TextFile("data sidecar", MAX_DATA_BYTES)

# The sidecar's keys: free text describing the measurement, and the conventions
DESCRIPTION_KEYS = ("source", "sensor", "deflection", "notes")
ANALYSIS_KEYS = ("window", "arrival_at", "arrival_fraction", "preload", "signal",
                 "sensor_bandwidth")
IMPULSE_WINDOWS = ("analysis", "run")  # over the analysis window, or over the whole record
SIDECAR_KEYS = (*DESCRIPTION_KEYS, "analysis", "impulse_window", "default_uncertainty")
UNCERTAINTY_KEYS = ("relative", "absolute")


# --- scene keys ------------------------------------------------------------------------------


# the kinds a measurement's scene can be matched on
MATCHABLE = (*DIMENSIONS, "int", "bool", "choice")


def scene_key(key: str) -> KeyPath | None:
    """The KeyPath of dotted config ``key`` (a column's scene key); None when no config key
    is called so."""
    return keys.resolve(key, indexed=False)


def known_scene_keys() -> list[str]:
    return [*keys.KEYS, *keys.role_keys(), *keys.material_keys(["<name>"])]


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def same_value(a: Any, b: Any) -> bool:
    """Scene values equal as a measurement matches them: numbers to 1e-9 (the data gives
    14.1 g, the config 14.1 g: one SI float, but written differently they may differ in the
    last bit), anything else exactly."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15)
    return a == b


# --- the typed objects ----------------------------------------------------------------------


@dataclass(frozen=True)
class Uncertainty:
    """A default standard uncertainty: relative x |value| and absolute (SI), combined in
    quadrature (independent: a proportional error and a resolution floor)."""

    relative: float = 0.0
    absolute: float = 0.0

    def of(self, value: float) -> float:
        return math.hypot(self.relative * abs(value), self.absolute)


@dataclass(frozen=True)
class Conventions:
    """How the data's quantities were analysed: the analysis keys it fixes (SI; a key left
    out keeps each run's own), and the window its impulse is integrated over."""

    analysis: tuple[tuple[str, Any], ...] = ()
    impulse_window: str = "analysis"  # IMPULSE_WINDOWS

    def as_dict(self) -> dict[str, Any]:
        return dict(self.analysis)


@dataclass(frozen=True)
class Measurement:
    """One row of the CSV, in SI."""

    name: str  # the data's quantity name (QUANTITY_NAMES)
    quantity: str  # the registry's name
    scene: tuple[tuple[str, Any], ...]  # (dotted config key, SI value) of each given key
    value: float  # SI
    std: float  # one standard uncertainty, SI
    std_from: str  # "row" | "default" (the sidecar's default_uncertainty)
    unit: str  # the row's unit as written, for display
    scale: float  # SI per unit of the row: value = value in the row's unit x scale
    source: str
    row: int  # 1-based data row
    line: int  # line of the file

    @property
    def keys(self) -> dict[str, Any]:
        return dict(self.scene)

    def key(self, name: str) -> Any:
        """The value this measurement gives ``name`` (a dotted config key), None if none."""
        for k, v in self.scene:
            if k == name:
                return v
        return None

    @property
    def offset(self) -> float | None:
        return self.key("offsets")

    @property
    def striker_mass(self) -> float | None:
        return self.key("striker.masses")

    def label(self) -> str:
        """The scene as a short text: 'Δ 40.5 mm, M 14.1 g, contact.alpha_n 0.02'."""
        parts = []
        for key, value in self.scene:
            if key == "offsets":
                parts.append(f"Δ {value * 1e3:g} mm")
            elif key == "striker.masses":
                parts.append(f"M {value * 1e3:g} g")
            else:
                parts.append(f"{key} {value:g}" if isinstance(value, float) else
                             f"{key} {value}")
        return ", ".join(parts) or "every scene"

    def where(self) -> str:
        return f"row {self.row} (line {self.line})"


@dataclass(frozen=True)
class MeasuredData:
    path: str
    sidecar: str | None
    measurements: tuple[Measurement, ...]
    conventions: Conventions
    description: tuple[tuple[str, str], ...] = ()  # the sidecar's free-text keys
    scene_columns: tuple[str, ...] = ()  # the dotted config keys of the CSV's scene columns

    def independent(self) -> int:
        """Distinct (quantity, scene) pairs: repeats of one measurement count once."""
        return len({(m.quantity, m.scene) for m in self.measurements})


# --- loading -------------------------------------------------------------------------------


def sidecar_path(path: str | Path) -> Path:
    return Path(path).with_suffix(".yaml")


def load_data(path: str | Path, sidecar: str | Path | None = None) -> MeasuredData:
    """The CSV at ``path`` and its sidecar (default: the CSV's stem with .yaml, if present),
    validated; DataError (one line) on the first problem."""
    p = Path(path)
    text = read_text_file(p, DATA_FILE, DataError)
    side = Path(sidecar) if sidecar is not None else sidecar_path(p)
    if sidecar is not None or side.exists():  # present but not a file: refused by name
        conventions, defaults, description = _load_sidecar(side)
        side_name: str | None = str(side)
    else:
        conventions, defaults, description, side_name = Conventions(), {}, (), None
    header, columns, rows = _read_csv(p, text)
    scales: dict[tuple[str, str], float] = {}  # (unit, quantity) -> SI per unit, once each
    measurements = tuple(_row(p, header, columns, cells, row, line, defaults, side_name,
                              scales) for row, (line, cells) in enumerate(rows, start=1))
    if not measurements:
        raise DataError(f"{p}: no measurements (a header and no rows)")
    return MeasuredData(str(p), side_name, measurements, conventions, description,
                        tuple(c.key for c in columns.values() if c is not None))


@dataclass(frozen=True)
class _Column:
    key: str  # dotted config key
    scene_key: KeyPath
    unit: str | None  # from the column's name (offset_mm: mm); None: the values carry it
    scale: float = 1.0  # SI per one ``unit`` (parsed once, at the header)


def _read_csv(p: Path, text: str) -> tuple[list[str], dict[int, _Column | None],
                                           list[tuple[int, list[str]]]]:
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise DataError(f"{p}: empty (expected a header row: "
                        f"{', '.join(REQUIRED_COLUMNS)}, scene keys, std, source)")
    parsed = []
    for n, line in lines:
        if '"' in line or "\0" in line:  # quoting: the csv module's reading of the line
            try:
                cells = next(csv.reader(io.StringIO(line), skipinitialspace=True))
            except csv.Error as exc:
                raise DataError(f"{p}: line {n}: not a CSV row ({exc})") from None
        else:  # no quote: the csv module's cells are the comma-separated pieces
            cells = line.split(",")
        parsed.append((n, [c.strip() for c in cells]))
    (header_line, header), rows = parsed[0], parsed[1:]
    other = next((sep for sep in (";", "\t", "|") if len(header) == 1 and sep in header[0]),
                 None)
    if other is not None:  # a spreadsheet's export in another locale
        raise DataError(f"{p}: line {header_line}: one column {header[0]!r}, its names "
                        f"separated by {other!r}: expected a comma-separated file (export it "
                        "as CSV with ',' between cells)")
    seen: set[str] = set()
    columns: dict[int, _Column | None] = {}
    for i, name in enumerate(header):
        if not name:
            raise DataError(f"{p}: line {header_line}: column {i + 1} has no name")
        if name in seen:
            raise DataError(f"{p}: line {header_line}: column {name!r} appears twice")
        seen.add(name)
        columns[i] = None if name in FIXED_COLUMNS else _scene_column(p, header_line, name)
    for name in REQUIRED_COLUMNS:
        if name not in seen:
            raise DataError(f"{p}: line {header_line}: no column {name!r} (the columns are "
                            f"{', '.join(REQUIRED_COLUMNS)}, the scene keys, std and source)")
    for row, (n, cells) in enumerate(rows, start=1):
        if len(cells) != len(header):
            raise DataError(f"{p}: row {row} (line {n}): {len(cells)} cells, the header has "
                            f"{len(header)}")
    return header, columns, rows


def _scene_column(p: Path, line: int, name: str) -> _Column:
    """A scene column: offset_<unit>, striker_mass_<unit>, or a dotted config key."""
    for stem, (key, kind) in UNIT_COLUMNS.items():
        if name.startswith(stem + "_") and name != stem:
            unit = name[len(stem) + 1:]
            try:
                scale = to_si(f"1 {unit}", kind)
            except UnitError as exc:
                raise DataError(f"{p}: line {line}: column {name!r}: the unit after "
                                f"{stem}_ must be a unit of {kind} ({exc})") from None
            return _Column(key, scene_key(key), unit, scale)
    key = {"offset": "offsets", "striker_mass": "striker.masses"}.get(name, name)
    sk = scene_key(key)
    if sk is None:
        known = [*FIXED_COLUMNS, *(f"{stem}_<unit>" for stem in UNIT_COLUMNS),
                 *known_scene_keys()]
        raise DataError(f"{p}: line {line}: column {name!r}: unknown column, expected "
                        f"{', '.join(FIXED_COLUMNS)}, offset_<unit>, striker_mass_<unit> or a "
                        f"dotted config key{_suggest(name, known)}")
    if sk.kind not in MATCHABLE:
        raise DataError(f"{p}: line {line}: column {name!r}: {a_kind(sk.kind)} key, which a "
                        "measurement cannot be matched on (give a number, a choice or a flag)")
    return _Column(key, sk, None)


def _row(p: Path, header: list[str], columns: dict[int, _Column | None], cells: list[str],
         row: int, line: int, defaults: dict[str, Uncertainty],
         side_name: str | None, scales: dict[tuple[str, str], float]) -> Measurement:
    where = f"{p}: row {row} (line {line})"
    cell = dict(zip(header, cells, strict=True))

    def fail(column: str, expected: str, got: str) -> DataError:
        return DataError(f"{where}, column {column}: expected {expected}, got "
                         f"{shown(got) if got else 'an empty cell'}")

    name = cell["quantity"]
    spec_name = name if name in QUANTITY_NAMES else BY_REGISTRY.get(name)
    if spec_name is None:
        raise DataError(f"{where}, column quantity: unknown quantity {shown(name)}, expected "
                        f"one of {', '.join(QUANTITY_NAMES)}"
                        f"{_suggest(name, [*QUANTITY_NAMES, *BY_REGISTRY])}")
    spec = QUANTITY_NAMES[spec_name]
    unit = cell["unit"]
    if (unit, spec_name) not in scales:  # pint parses each distinct unit once per file
        scales[unit, spec_name] = _unit_scale(unit, spec, lambda expected: fail(
            "unit", expected, unit))
    scale = scales[unit, spec_name]
    value = _number(cell["value"], lambda: fail("value", f"a number (in {unit})",
                                                cell["value"]))
    value_si = value * scale
    if not abs(value_si) <= MAGNITUDE:
        raise fail("value", f"a number (in {unit}) of magnitude at most {MAGNITUDE:g} in SI "
                   "units (beyond, the uncertainty arithmetic overflows)", cell["value"])
    std_text = cell.get("std", "")
    if std_text:
        std = _number(std_text, lambda: fail("std", f"a number (in {unit})", std_text))
        if not std > 0:
            raise fail("std", f"a positive standard uncertainty (in {unit})", std_text)
        std_si, std_from = std * scale, "row"
        if not 1 / MAGNITUDE <= std_si <= MAGNITUDE:
            raise fail("std", f"a standard uncertainty (in {unit}) between {1 / MAGNITUDE:g} "
                       f"and {MAGNITUDE:g} in SI units (beyond, the uncertainty arithmetic "
                       "overflows)", std_text)
    elif spec_name in defaults:
        std_si, std_from = defaults[spec_name].of(value_si), "default"
        if not std_si > 0:
            raise fail("std", "a standard uncertainty: the sidecar's default gives 0 for this "
                       "value", std_text)
        if not 1 / MAGNITUDE <= std_si <= MAGNITUDE:
            raise fail("std", f"a standard uncertainty: the sidecar's default gives "
                       f"{std_si:g} in SI units for this value, outside {1 / MAGNITUDE:g} to "
                       f"{MAGNITUDE:g} (beyond, the uncertainty arithmetic overflows)",
                       std_text)
    else:
        whose = (f"{side_name} has no default_uncertainty for {spec_name}" if side_name
                 else "no sidecar .yaml gives a default_uncertainty")
        raise fail("std", f"a standard uncertainty ({whose})", std_text)
    scene = []
    for i, col in columns.items():
        if col is None or not cells[i]:
            continue  # an empty scene cell: the measurement does not pin that key
        scene.append((col.key, _scene_value(col, cells[i], lambda expected, c=header[i],
                                            t=cells[i]: fail(c, expected, t))))
    return Measurement(spec_name, spec.registry, tuple(scene), value_si, std_si, std_from,
                       unit, scale, cell.get("source", ""), row, line)


def _number(text: str, fail) -> float:
    try:
        value = float(text)
    except ValueError:
        raise fail() from None
    if not math.isfinite(value):
        raise fail()
    return value


def _unit_scale(unit: str, spec: QuantitySpec, fail) -> float:
    """SI per one ``unit`` of the quantity; ``fail(expected)`` builds the error."""
    expected = f"a unit of {spec.dimension}"
    if not unit:
        raise fail(expected + (" (1 for a ratio)" if not spec.si_unit else ""))
    if unit == "1":
        if spec.si_unit:
            raise fail(expected)
        return 1.0
    ureg = _registry()
    try:
        q = ureg.Quantity(1.0, ureg.parse_units(unit))
    except Exception:  # noqa: BLE001 - pint's parser raises many kinds: not a unit it knows
        raise fail(f"{expected}; {excerpt(unit, 30)!r} is not a unit") from None
    want = ureg.Quantity(1.0, spec.si_unit) if spec.si_unit else ureg.Quantity(1.0)
    if q.dimensionality != want.dimensionality:
        raise fail(expected)
    return float(f"{q.to(want.units).magnitude:.15g}")


def _scene_value(col: _Column, text: str, fail) -> Any:
    sk = col.scene_key
    kind = sk.kind
    if kind in DIMENSIONS:
        try:
            out = text_si(text, kind) if col.unit is None else to_si(
                _number(text, UnitError) * col.scale, kind)
        except UnitError as exc:
            raise fail(f"a number (in {col.unit}, the column's unit)" if col.unit else
                       f"{a_kind(kind)} ({exc})") from None
    elif kind == "int":
        try:
            out = int(text)
        except ValueError:
            raise fail("an integer") from None
    elif kind == "bool":
        if text.lower() not in ("true", "false"):
            raise fail("true or false")
        out = text.lower() == "true"
    else:  # choice
        choices = sk.field.choices() if callable(sk.field.choices) else sk.field.choices
        if text not in choices:
            raise fail("one of " + " | ".join(choices))
        out = text
    if sk.field.check is not None and not isinstance(out, str):
        expected = sk.field.check(out)
        if expected is not None:
            raise fail(expected)
    return out


# --- the sidecar ----------------------------------------------------------------------------


def _load_sidecar(p: Path) -> tuple[Conventions, dict[str, Uncertainty],
                                    tuple[tuple[str, str], ...]]:
    text = read_text_file(p, SIDECAR_FILE, DataError)
    try:
        raw = parse_yaml(text, str(p))
    except ConfigError as exc:
        raise DataError(str(exc)) from None
    raw = {} if raw is None else raw
    if not isinstance(raw, dict):
        raise DataError(f"{p}: expected a mapping of keys ({', '.join(SIDECAR_KEYS)}), got "
                        f"{shown(raw)}")
    for key in raw:
        if key not in SIDECAR_KEYS:
            raise DataError(f"{p}: {excerpt(str(key), 60)}: unknown key, expected one of "
                            f"{', '.join(SIDECAR_KEYS)}{_suggest(str(key), SIDECAR_KEYS)}")
    description = []
    for key in DESCRIPTION_KEYS:
        if key in raw:
            if not isinstance(raw[key], str):
                raise DataError(f"{p}: {key}: expected a text, got {shown(raw[key])}")
            description.append((key, raw[key]))
    analysis = _sidecar_analysis(p, raw.get("analysis") or {})
    window = raw.get("impulse_window", "analysis")
    if window not in IMPULSE_WINDOWS:
        raise DataError(f"{p}: impulse_window: expected one of {' | '.join(IMPULSE_WINDOWS)}, "
                        f"got {shown(window)}")
    defaults = _sidecar_defaults(p, raw.get("default_uncertainty") or {})
    return Conventions(tuple(analysis.items()), window), defaults, tuple(description)


def _sidecar_analysis(p: Path, raw: Any) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise DataError(f"{p}: analysis: expected a mapping of analysis keys, got {shown(raw)}")
    out = {}
    for key, value in raw.items():
        if key not in ANALYSIS_KEYS:
            raise DataError(f"{p}: analysis.{excerpt(str(key), 60)}: unknown key, expected "
                            f"one of {', '.join(ANALYSIS_KEYS)}{_suggest(str(key), ANALYSIS_KEYS)}")
        out[key] = _convention(p, key, SCHEMA["analysis"][key], value)
    window = out.get("window", SCHEMA["analysis"]["window"].default)
    if out.get("arrival_at", 0.0) >= window:
        raise DataError(f"{p}: analysis.arrival_at: expected a time shorter than the window "
                        f"({window * 1e3:g} ms), got {shown(raw['arrival_at'])}")
    return out


def _convention(p: Path, key: str, field: Field, value: Any) -> Any:
    def fail(expected: str) -> DataError:
        return DataError(f"{p}: analysis.{key}: expected {expected}, got {shown(value)}")

    if field.kind == "choice":
        if value not in field.choices:
            raise fail("one of " + " | ".join(field.choices))
        return value
    if value is None and field.optional:
        return None
    try:
        out = to_si(value, field.kind)
    except UnitError as exc:
        raise DataError(f"{fail(a_kind(field.kind))}: {exc}") from None
    expected = field.check(out) if field.check is not None else None
    if expected is not None:
        raise fail(expected)
    return out


def _sidecar_defaults(p: Path, raw: Any) -> dict[str, Uncertainty]:
    """default_uncertainty: {quantity: spec}. A spec is a number or '5 %' (relative; for a
    ratio a bare number is absolute, as its std column would be), a quantity with its unit
    ('0.015 mm', absolute), or {relative: ..., absolute: ...} (in quadrature)."""
    if not isinstance(raw, dict):
        raise DataError(f"{p}: default_uncertainty: expected a mapping of quantity names, "
                        f"got {shown(raw)}")
    out = {}
    for name, spec_raw in raw.items():
        name_text = str(name)
        spec_name = name_text if name_text in QUANTITY_NAMES else BY_REGISTRY.get(name_text)
        where = f"{p}: default_uncertainty.{excerpt(name_text, 60)}"
        if spec_name is None:
            raise DataError(f"{where}: unknown quantity, expected one of "
                            f"{', '.join(QUANTITY_NAMES)}{_suggest(name_text, QUANTITY_NAMES)}")
        spec = QUANTITY_NAMES[spec_name]
        if isinstance(spec_raw, dict):
            for key in spec_raw:
                if key not in UNCERTAINTY_KEYS:
                    raise DataError(f"{where}.{excerpt(str(key), 40)}: unknown key, expected "
                                    f"relative or absolute{_suggest(str(key), UNCERTAINTY_KEYS)}")
            u = Uncertainty(
                _relative(f"{where}.relative", spec_raw.get("relative", 0.0)),
                _absolute(f"{where}.absolute", spec, spec_raw.get("absolute", 0.0)))
        else:
            u = _bare_uncertainty(where, spec, spec_raw)
        if not (u.relative > 0 or u.absolute > 0):
            raise DataError(f"{where}: expected a positive uncertainty, got {shown(spec_raw)}")
        out[spec_name] = u
    return out


def _bare_uncertainty(where: str, spec: QuantitySpec, value: Any) -> Uncertainty:
    if isinstance(value, str) and value.strip().endswith("%"):
        return Uncertainty(relative=_relative(where, value))
    if isinstance(value, str) and not _is_bare_number(value):
        return Uncertainty(absolute=_absolute(where, spec, value))
    if not spec.si_unit:  # a ratio: a bare number is in the ratio's own unit
        return Uncertainty(absolute=_absolute(where, spec, value))
    return Uncertainty(relative=_relative(where, value))


def _is_bare_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _relative(where: str, value: Any) -> float:
    expected = "a relative uncertainty >= 0 (a fraction such as 0.05, or '5 %')"
    try:
        out = to_si(value, "dimensionless")
    except UnitError as exc:
        raise DataError(f"{where}: expected {expected}, got {shown(value)} ({exc})") from None
    if not out >= 0:
        raise DataError(f"{where}: expected {expected}, got {shown(value)}")
    return out


def _absolute(where: str, spec: QuantitySpec, value: Any) -> float:
    expected = f"an absolute uncertainty >= 0, {spec.dimension.split(' (')[0]} with its unit"
    if isinstance(value, (int, float)) and not isinstance(value, bool) and (
            value == 0 or not spec.si_unit):
        out = float(value)
    elif isinstance(value, str):
        try:
            number, _, unit = value.strip().partition(" ")
            out = float(number) * _unit_scale(unit.strip() or "1", spec, lambda e: DataError(e))
        except (ValueError, DataError):
            raise DataError(f"{where}: expected {expected}, got {shown(value)}") from None
    else:
        raise DataError(f"{where}: expected {expected}, got {shown(value)}")
    if not (math.isfinite(out) and out >= 0):
        raise DataError(f"{where}: expected {expected}, got {shown(value)}")
    return out


def with_conventions(inputs, conventions: Conventions):
    """quantities.AnalysisInputs with the data's analysis keys in place of the run's own."""
    return dataclasses.replace(inputs, **conventions.as_dict())
