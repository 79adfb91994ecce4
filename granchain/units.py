"""Quantity parsing: plain numbers are SI, strings carry their unit ("9.53 mm", "14.1 g").

pint does the parsing; this module only fixes which dimension each kind of
config value must have and returns plain SI floats, so nothing past the config
layer ever sees a unit.
"""

from __future__ import annotations

import functools
import math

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
    "dimensionless": ("", ""),
}


class UnitError(ValueError):
    """A value that is not a number or a quantity of the expected dimension."""


@functools.lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


def to_si(value: object, kind: str) -> float:
    """Convert ``value`` (number, or string with a unit) to a float in SI units of ``kind``."""
    if kind not in DIMENSIONS:
        raise KeyError(f"unknown quantity kind {kind!r}")
    if isinstance(value, bool):
        raise UnitError(f"expected a {kind}, got a boolean {value!r}")
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        out = _parse(value.strip(), kind)
    else:
        raise UnitError(f"expected a {kind} (number or string with unit), got {value!r}")
    if not math.isfinite(out):
        raise UnitError(f"expected a finite {kind}, got {value!r}")
    # Unit conversion leaves binary noise ("565 g" -> 0.5650000000000001 kg); round it off
    # so that equal inputs give equal scenes and run ids however they were written.
    return float(f"{out:.15g}")


def _parse(text: str, kind: str) -> float:
    si_unit, dim = DIMENSIONS[kind]
    ureg = _registry()
    try:
        q = ureg.Quantity(text)
    # pint's parser fails on stray punctuation (")", ":") with AssertionError, TokenError
    # ...: whatever it raises, the user's text is not a quantity.
    except Exception as exc:  # noqa: BLE001
        raise UnitError(f"cannot read {text!r} as a {kind}: {exc}") from None
    if not isinstance(q, ureg.Quantity):  # a bare number in a string
        return float(q)
    if q.dimensionless and kind == "dimensionless":
        return float(q.to("").magnitude)
    if q.dimensionless:
        return float(q.magnitude)  # "0.01" written as a string: SI by convention
    want = ureg.Quantity(1, si_unit).dimensionality if si_unit else None
    if want is None or q.dimensionality != want:
        raise UnitError(f"{text!r} is not a {kind} (expected units of {si_unit or '1'})")
    return float(q.to(si_unit).magnitude)
