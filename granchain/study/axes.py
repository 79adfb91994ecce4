"""Any config key as an axis: the ``matrix:`` and ``matrix_zip:`` sections (docs/config.md).

``matrix:`` maps dotted config keys to the values they take: a list (values as the key
accepts them, units included) or a range, ``{linspace: [lo, hi, n]}`` (n values evenly
spaced from lo to hi) or ``{logspace: [lo, hi, n]}`` (n values from lo to hi evenly spaced
in log: the values themselves, not exponents as numpy's logspace takes). ``matrix_zip:`` is
a list of groups ``{key: values, key: values}`` whose lists (of one length) vary together.
The run matrix is offsets x striker.masses x every matrix axis (config order) x every zip
group. Each value is read by the config's own resolver under the name
``matrix.<key>[i]`` (``matrix_zip[g].<key>[i]``), so a bad one is a one-line error naming
it; ranges are computed in SI from lo and hi as the key reads them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from granchain.schema import ConfigError, shown
from granchain.study.points import MASS_KEY, OFFSET_KEY, Base, Point
from granchain.units import DIMENSIONS, counted, excerpt, si_text

RANGES = ("linspace", "logspace")
MAX_AXIS_VALUES = 10_000  # values of one axis
MAX_POINTS = 1_000_000  # scenes of one study (before replicas); with them: refuse_replicas
SHOWN_VALUES = 8  # values an axis listing shows before "..."


@dataclass(frozen=True)
class Axis:
    """One axis of the matrix: one key (``matrix:``) or a zip group's keys, varying together."""

    section: str  # "matrix" or "matrix_zip[g]": where the keys are given
    keys: tuple[str, ...]
    kinds: tuple[str, ...]  # each key's Field kind (its SI unit: units.DIMENSIONS)
    typed: tuple[tuple[Any, ...], ...]  # per position, each key's value as the config gives it
    si: tuple[tuple[Any, ...], ...]  # per position, each key's SI value

    def __len__(self) -> int:
        return len(self.si)

    def name(self, key: str, i: int) -> str:
        """What messages call value ``i`` of ``key``: "matrix.beads.count[2]"."""
        return f"{self.section}.{key}[{i}]"

    def lines(self) -> list[str]:
        """Each key with its values in SI units, for listings (``sweep --dry-run``)."""
        out = []
        for j, (key, kind) in enumerate(zip(self.keys, self.kinds, strict=True)):
            values = cut(values_text([pos[j] for pos in self.si], kind))
            zipped = f" (zipped: {self.section})" if self.section != "matrix" else ""
            out.append(f"{key}: {', '.join(values)} ({counted(len(self), 'value')}){zipped}")
        return out


def cut(values: list[str], longest: int = SHOWN_VALUES) -> list[str]:
    """A listing's values: all of them up to ``longest``, else the first SHOWN_VALUES - 1,
    "..." and the last."""
    return values if len(values) <= longest else values[:SHOWN_VALUES - 1] + ["...", values[-1]]


def format_value(value: Any, kind: str, digits: int = 3) -> str:
    """A value for listings as a config would write it: an SI value to 3 (``digits``)
    significant digits with an SI prefix ("150 MPa"), a name as written, true / false,
    auto; never a Python repr."""
    if value is None:
        return "auto"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return excerpt(value if isinstance(value, str) else shown(value), 40)
    unit = DIMENSIONS.get(kind, ("",))[0]
    if unit == "kg":  # prefixed as grams: "14.1 g", not "14.1 mkg"
        return si_text(float(value) * 1e3, "g", digits)
    if unit:
        return si_text(float(value), unit, digits)
    return f"{value:.{digits + 1}g}" if isinstance(value, float) else str(value)


def values_text(values: Sequence[Any], kind: str) -> list[str]:
    """The values of one axis for listings (``format_value``), with as many digits as keep
    distinct values distinct (up to 9), a zero in the unit of the others ("0 mm, 11.4 mm",
    as a config gives offsets), not "0 m"."""
    values = list(values)
    distinct = len({_hashable(v) for v in values})
    for digits in range(3, 10):
        texts = [format_value(v, kind, digits) for v in values]
        if len(set(texts)) >= distinct:
            break
    units = [t.split(" ", 1)[1] for v, t in zip(values, texts, strict=True)
             if v and " " in t]
    if units:
        texts = [f"0 {units[0]}" if v == 0 and " " in t else t
                 for v, t in zip(values, texts, strict=True)]
    return texts


def parse(sections: Mapping[str, Any], base: Base) -> list[Axis]:
    """The axes of ``matrix:`` (one per key, in order) and of ``matrix_zip:`` (one per
    group), every value read and checked as its key is; a key on two axes is refused."""
    axes: list[Axis] = []
    matrix = sections.get("matrix")
    if matrix is not None:
        if not isinstance(matrix, Mapping):
            raise base.fail("matrix", "a mapping of dotted config keys to lists of values or "
                            "{linspace: [lo, hi, n]} / {logspace: [lo, hi, n]}", matrix)
        for key, spec in matrix.items():
            if spec is None:  # "--set matrix.KEY=null" drops the axis
                continue
            axes.append(_axis(base, "matrix", {key: spec}))
    groups = sections.get("matrix_zip")
    if groups is not None:
        if not isinstance(groups, list):
            raise base.fail("matrix_zip", "a list of groups {key: values, key: values} whose "
                            "lists vary together", groups)
        for g, group in enumerate(groups):
            if not isinstance(group, Mapping) or not group:
                raise base.fail(f"matrix_zip[{g}]", "a mapping {key: values, key: values} of "
                                "lists of one length", group)
            axes.append(_axis(base, f"matrix_zip[{g}]", group))
    seen: dict[str, str] = {}
    for axis in axes:
        for key in axis.keys:
            if key in seen:
                raise ConfigError(f"{base.origin(f'{axis.section}.{key}')}: {axis.section}."
                                  f"{excerpt(key, 60)}: {key} is an axis already "
                                  f"({seen[key]}.{key}); give each key one place")
            seen[key] = axis.section
    return axes


def _axis(base: Base, section: str, spec: Mapping[Any, Any]) -> Axis:
    keys, kinds, columns = [], [], []
    for key, values in spec.items():
        name = f"{section}.{key}"
        if not isinstance(key, str):
            raise base.fail(name, "a dotted config key", key)
        if key in (OFFSET_KEY, MASS_KEY):
            raise ConfigError(f"{base.origin(name)}: {name}: {key} is an axis already: give "
                              f"its values under {key}, not under {section}")
        field = base.field(name, key)
        keys.append(key)
        kinds.append(field.kind)
        columns.append(_values(base, name, key, field, values))
    lengths = [len(typed) for typed, _ in columns]
    if len(set(lengths)) > 1:
        given = ", ".join(f"{k}: {n} value{'s' * (n != 1)}"
                          for k, n in zip(keys, lengths, strict=True))
        raise ConfigError(f"{base.origin(section)}: {section}: expected lists of one length "
                          f"(they vary together), got {excerpt(given, 200)}")
    typed = tuple(zip(*(t for t, _ in columns), strict=True))
    si = tuple(zip(*(s for _, s in columns), strict=True))
    first: dict[Any, int] = {}
    for i, pos in enumerate(si):
        j = first.setdefault(_hashable(pos), i)
        if j != i:
            what = keys[0] if len(keys) == 1 else "(" + ", ".join(keys) + ")"
            raise ConfigError(f"{base.origin(section)}: {section}.{excerpt(what, 60)}[{i}]: "
                              f"expected values different from each other, got "
                              f"{shown(list(typed[i]) if len(keys) > 1 else typed[i][0])}, the "
                              f"same as [{j}]")
    return Axis(section=section, keys=tuple(keys), kinds=tuple(kinds), typed=typed, si=si)


def _hashable(value: Any) -> Any:
    try:
        hash(value)
        return value
    except TypeError:
        return repr(value)


def _values(base: Base, name: str, key: str, field: Any,
            values: Any) -> tuple[list[Any], list[Any]]:
    """(values as given, SI values) of one key of an axis."""
    if isinstance(values, Mapping) and len(values) == 1 and next(iter(values)) in RANGES:
        typed = _range(base, name, key, field, values)
    elif isinstance(values, list):
        typed = values
    else:
        raise base.fail(name, "a list of values or {linspace: [lo, hi, n]} / "
                        "{logspace: [lo, hi, n]}", values)
    if not typed:
        raise base.fail(name, "a non-empty list of values", values)
    if len(typed) > MAX_AXIS_VALUES:
        raise base.fail(name, f"at most {MAX_AXIS_VALUES:,} values", f"{len(typed):,} values")
    si = []
    for i, value in enumerate(typed):
        if field.roles and isinstance(value, Mapping):
            _refuse_composite(base, f"{name}[{i}]", value,
                              f"a per-role map cannot be an axis value yet: give each role "
                              f"its own axis, e.g. {section_of(name)}.{key}.{field.roles[0]}")
        si.append(base.convert(f"{name}[{i}]", key, value))
        if isinstance(si[-1], (tuple, list)):
            _refuse_composite(base, f"{name}[{i}]", value,
                              f"a value made of several numbers cannot be an axis value yet "
                              f"({key} is {field.kind})")
    return typed, si


def section_of(name: str) -> str:
    """The section of an axis value's name: "matrix" of "matrix.KEY[2]", "matrix_zip[0]"."""
    return name.split(".", 1)[0]


def _refuse_composite(base: Base, name: str, value: Any, why: str) -> None:
    """An axis value the study's columns cannot hold (every reader groups runs by their axis
    values, one number or name each): refused, saying what works."""
    raise base.fail(name, f"one value ({why})", value)


def _range(base: Base, name: str, key: str, field: Any, spec: Mapping[str, Any]) -> list[Any]:
    """The n SI values of ``{linspace|logspace: [lo, hi, n]}``, lo and hi exact."""
    (how, args), = spec.items()
    form = f"{{{how}: [lo, hi, n]}} (lo and hi as {key} reads them, n values)"
    numeric = field.kind in DIMENSIONS or field.kind == "int"
    if not numeric or field.roles and not isinstance(args, list):
        raise base.fail(name, f"a list of values (a range needs a numeric key; {key} is "
                        f"{field.kind})", spec)
    if not isinstance(args, list) or len(args) != 3:
        raise base.fail(name, form, spec)
    lo_typed, hi_typed, n = args
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_AXIS_VALUES:
        raise base.fail(f"{name}.{how}[2]", f"a count of values from 1 to {MAX_AXIS_VALUES:,}",
                        n)
    lo = base.convert(f"{name}.{how}[0]", key, lo_typed)
    hi = base.convert(f"{name}.{how}[1]", key, hi_typed)
    if how == "logspace" and not (lo > 0 and hi > 0):
        raise base.fail(name, "lo and hi above 0 for a logspace (evenly spaced in log)", spec)
    if n == 1:
        values = [lo]
    elif how == "linspace":
        values = [lo + (hi - lo) * i / (n - 1) for i in range(n - 1)] + [hi]
    else:
        ratio = hi / lo
        values = [lo * ratio ** (i / (n - 1)) for i in range(n - 1)] + [hi]
    if field.kind == "int":
        values = [round(v) for v in values]
    elif not all(math.isfinite(v) for v in values):
        raise base.fail(name, "a range of finite values", spec)
    return values


def matrix_size(axes: list[Axis], base: Base) -> int:
    """Points of offsets x striker.masses x the axes."""
    return len(base.offsets) * len(base.masses) * math.prod(len(a) for a in axes)


def refuse_size(axes: list[Axis], base: Base, rows: int = 1, what: str = "samples",
                saltelli: bool = False) -> None:
    """A study of more than MAX_POINTS scenes (matrix points x uncertainty rows) is refused
    from the sizes alone, before any point is made."""
    count = matrix_size(axes, base) * rows
    if count <= MAX_POINTS:
        return
    sizes = " x ".join([str(n) for n in (len(base.offsets), len(base.masses),
                                         *(len(a) for a in axes))]
                       + ([f"{rows} {what}"] if rows > 1 else []))
    if axes:
        section, fewer = "matrix", "values" if rows == 1 else "values or samples"
    elif rows > 1:
        section = "sensitivity.samples" if saltelli else "uncertainty.samples"
        fewer = "samples"
    else:
        section, fewer = "offsets, striker.masses", "values"
    raise ConfigError(f"{base.source}: {section}: {sizes} = {count:,} runs, more than a study "
                      f"can hold ({MAX_POINTS:,}); use fewer {fewer}")


def refuse_replicas(origin: str, scenes: int, replicas: int) -> None:
    """``scenes`` (the matrix or study, before replicas) x (1 + analysis.replicas) past
    MAX_POINTS is refused from the counts alone: every replica is a scene built and held at
    load, so 1e8 replicas took GBs and never returned."""
    runs = scenes * (1 + replicas)
    if runs <= MAX_POINTS:
        return
    raise ConfigError(f"{origin}: analysis.replicas: {scenes:,} scenes x (1 + {replicas:,} "
                      f"replicas) = {runs:,} runs, more than a study can hold "
                      f"({MAX_POINTS:,}); use fewer replicas")


def matrix_index(positions: Sequence[int], sizes: Sequence[int]) -> int:
    """The index in the matrix of the point at ``positions`` (offset, mass, each axis) along
    axes of ``sizes``: the offset slowest, the last axis fastest."""
    index = 0
    for i, n in zip(positions, sizes, strict=True):
        index = index * n + i
    return index


def matrix_point(axes: list[Axis], base: Base, index: int) -> Point:
    """Point ``index`` of offsets x striker.masses x the axes, in that order (the offset
    slowest), each axis value set as the config gave it."""
    combo = []
    for axis in reversed(axes):
        index, i = divmod(index, len(axis))
        combo.append(i)
    combo.reverse()
    oi, mi = divmod(index, len(base.masses))
    overrides, names, si = [], [], []
    for axis, i in zip(axes, combo, strict=True):
        for j, key in enumerate(axis.keys):
            overrides.append((key, axis.typed[i][j]))
            names.append((key, axis.name(key, i)))
            si.append((key, axis.si[i][j]))
    return Point(offset=base.offsets[oi], striker_mass=base.masses[mi], offset_index=oi,
                 mass_index=mi, overrides=tuple(overrides), names=tuple(names), axes=tuple(si))


def extreme_positions(axis: Axis) -> list[int]:
    """The positions of an axis that hold some key's smallest or largest number, and every
    position of a value that is not a number (a name, a choice, ``auto``)."""
    keep: set[int] = set()
    for j in range(len(axis.keys)):
        numbers = []
        for i, pos in enumerate(axis.si):
            value = pos[j]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                numbers.append((value, i))
            else:
                keep.add(i)
        if numbers:
            keep |= {min(numbers)[1], max(numbers)[1]}
    return sorted(keep)
