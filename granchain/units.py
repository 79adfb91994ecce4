"""Quantity parsing: plain numbers are SI, strings carry their unit ("9.53 mm", "14.1 g").

A string is exactly one number followed by one unit expression (unit names joined by ``*``,
``/``, ``**`` or ``^`` with an integer exponent, and parentheses): a decimal comma ("14,1 g"),
a second number ("14.1 g 2") or two units side by side ("14.1 g kg") are refused here, since
pint would read them as something else (141 g, 28.2 g, 14.1 g kg). pint converts what passes;
this module fixes which dimension each kind of config value must have and returns plain SI
floats, so nothing past the config layer ever sees a unit.
"""

from __future__ import annotations

import functools
import math
import re

# kind -> (SI unit, pint dimensionality string)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "length": ("m", "[length]"),
    "mass": ("kg", "[mass]"),
    "time": ("s", "[time]"),
    "frequency": ("Hz", "1 / [time]"),
    "speed": ("m/s", "[length] / [time]"),
    "acceleration": ("m/s**2", "[length] / [time] ** 2"),
    "pressure": ("Pa", "[mass] / [length] / [time] ** 2"),
    "density": ("kg/m**3", "[mass] / [length] ** 3"),
    "force": ("N", "[mass] * [length] / [time] ** 2"),
    "stiffness": ("N/m", "[mass] / [time] ** 2"),
    "rotational_stiffness": ("N*m", "[mass] * [length] ** 2 / [time] ** 2"),  # per radian
    "moment_of_inertia": ("kg*m**2", "[mass] * [length] ** 2"),
    "information": ("B", ""),  # a store size: bytes ("2 GB", "500 MiB"); bare numbers are B
    "dimensionless": ("", ""),
}

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_NAME = r"[^\W\d]\w*|%"
_UNIT_TOKEN = re.compile(rf"\s*(?:(?P<name>{_NAME})|(?P<op>\*\*|\^|\*|/|·)|(?P<int>[+-]?\d+)"
                         r"|(?P<paren>[()]))")
_LEADING_NUMBER = re.compile(rf"\s*({_NUMBER})")


class UnitError(ValueError):
    """A value that is not a number or a quantity of the expected dimension; the message is
    what is wrong with it (without the value, which the caller shows)."""


def a_kind(kind: str) -> str:
    """The kind with its article, for messages: 'a length', 'an acceleration'."""
    if kind == "dimensionless":
        return "a number"
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def excerpt(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters with an ellipsis: no message quotes a whole
    value a user (or a YAML alias) made huge."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def counted(n: int, noun: str, plural: str = "") -> str:
    """``n`` and its noun in the right number, thousands separated: '1 value', '16 rows',
    '1,000,000 runs' (``plural``: where it is not noun + 's')."""
    return f"{n:,} {noun if n == 1 else plural or noun + 's'}"


@functools.lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


def to_si(value: object, kind: str) -> float:
    """Convert ``value`` (number, or string with a unit) to a float in SI units of ``kind``."""
    if kind not in DIMENSIONS:
        raise KeyError(f"unknown quantity kind {kind!r}")
    if isinstance(value, bool):
        raise UnitError("a boolean is not a quantity")
    if isinstance(value, (int, float)):
        try:
            out = float(value)
        except OverflowError:  # an integer beyond float range
            raise UnitError("not a finite value") from None
    elif isinstance(value, str):
        out = _parse(value.strip(), kind)
    else:
        raise UnitError("write a number, or a string with a unit")
    if not math.isfinite(out):
        raise UnitError("not a finite value")
    # Unit conversion leaves binary noise ("565 g" -> 0.5650000000000001 kg); round it off
    # so that equal inputs give equal scenes and run ids however they were written.
    return float(f"{out:.15g}")


def split_quantity(text: str) -> tuple[str, str]:
    """(number, unit expression) of ``text``, or UnitError saying why it is not exactly one
    number followed by one unit expression."""
    if re.match(r"\s*[+-]?\d+,\d", text):
        number = re.match(r"\s*[+-]?[\d,]+", text).group(0).strip()
        whole, _, fraction = number.partition(",")
        # "1,000" may be a thousands separator: no guess then
        fixed = f"{whole}.{fraction}" if "," not in fraction and len(fraction) != 3 else None
        hint = f"; write {text.replace(number, fixed, 1)!r}" if fixed else ""
        raise UnitError(f"a comma in the number (write a decimal point, no thousands "
                        f"separators{hint})")
    m = _LEADING_NUMBER.match(text)
    if m is None:
        raise UnitError("write one number and its unit, e.g. '9.53 mm'")
    number, rest = m.group(1), text[m.end():]
    _check_unit_expression(rest)
    return number, rest.strip()


def _check_unit_expression(rest: str) -> None:
    pos, depth, prev = 0, 0, "start"  # prev: start | name | op | power | int | ( | )
    while pos < len(rest):
        if not rest[pos:].strip():
            break
        m = _UNIT_TOKEN.match(rest, pos)
        if m is None:
            raise UnitError(f"unexpected {rest[pos:].strip()[:1]!r} in the unit")
        pos = m.end()
        if m.group("name"):
            if prev in ("name", "int", ")"):
                raise UnitError("two units side by side (write '*' or '/' between units)")
            prev = "name"
        elif m.group("op"):
            power = m.group("op") in ("**", "^")
            if prev in ("start", "op", "power", "("):
                raise UnitError(f"{m.group('op')!r} without a unit before it")
            if power and prev not in ("name", ")"):
                raise UnitError("an exponent that follows no unit")
            prev = "power" if power else "op"
        elif m.group("int"):
            if prev != "power":
                raise UnitError("a second number after the first (write one number and "
                                "its unit)")
            prev = "int"
        elif m.group("paren") == "(":
            if prev in ("name", "int", ")"):
                raise UnitError("two units side by side (write '*' or '/' between units)")
            depth, prev = depth + 1, "("
        else:
            depth -= 1
            if depth < 0 or prev in ("op", "power", "("):
                raise UnitError("unbalanced parentheses in the unit")
            prev = ")"
    if depth or prev in ("op", "power", "("):
        raise UnitError("an incomplete unit expression")


def _parse(text: str, kind: str) -> float:
    number, unit = split_quantity(text)
    if not unit:
        return float(number)  # "0.01" written as a string: SI by convention
    si_unit, _ = DIMENSIONS[kind]
    ureg = _registry()
    try:
        q = ureg.Quantity(float(number), ureg.parse_units(unit))
    # pint's parser fails on stray punctuation with AssertionError, TokenError ...: whatever
    # it raises, the user's text is not a unit pint knows.
    except Exception:  # noqa: BLE001
        raise UnitError(f"unknown unit {excerpt(unit, 30)!r}") from None
    if kind == "information":
        if not any(word in str(q.units) for word in ("byte", "bit")):
            raise UnitError(f"{excerpt(unit, 30)!r} is not a unit of information (B)")
        return float(q.to(si_unit).magnitude)
    if q.dimensionless:
        if kind == "dimensionless":
            return float(q.to("").magnitude)
        raise UnitError(f"{excerpt(unit, 30)!r} is not a unit of {kind} ({si_unit})")
    want = ureg.Quantity(1, si_unit).dimensionality if si_unit else None
    if want is None or q.dimensionality != want:
        raise UnitError(f"{excerpt(unit, 30)!r} is not a unit of {kind} ({si_unit or '1'})")
    return float(q.to(si_unit).magnitude)


def format_si(value: float, kind: str) -> str:
    """An SI value with its SI unit, as messages show it: '14.1 kg', '0.0095 m'."""
    unit = DIMENSIONS[kind][0] if kind in DIMENSIONS else ""
    return f"{value:g} {unit}".strip()


def si_text(value: float, unit: str, digits: int = 3) -> str:
    """3 (``digits``) significant digits with an SI prefix: '392 kHz', '51.2 us', '1.2 GB'."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g} {unit}"
    exponent = min(max(int(math.floor(math.log10(abs(value)) / 3)), -5), 4)
    prefix = {-5: "f", -4: "p", -3: "n", -2: "u", -1: "m", 0: "", 1: "k", 2: "M", 3: "G",
              4: "T"}[exponent]
    return f"{value / 10 ** (3 * exponent):.{digits}g} {prefix}{unit}"
