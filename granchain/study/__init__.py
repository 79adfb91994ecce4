"""Studies: the points of a config's run matrix (docs/config.md, "Studies").

A config without a study section is the plain matrix offsets x striker.masses, built as it
always was (granchain.config). A config with one (``SECTIONS``) is expanded here, at the raw
config level, into ``Point``s: each point is one scene, the raw config with some keys set
(``Point.overrides``), built through the config's own resolver (units, checks, warnings) by
granchain.config. The expansion is a pipeline: the matrix axes (granchain.study.axes) give
the points, in the order offsets x striker.masses x every matrix: axis x every matrix_zip:
group; then ``with_samples`` multiplies them by the uncertainty samples (the one place that
does); replicas (analysis.replicas) follow the whole study, as in a plain config.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

# The top-level config sections of a study, in the order they are read: a config holding
# none of them is a plain config. (A section added by another study module appends itself.)
SECTIONS: list[str] = ["matrix", "matrix_zip", "uncertainty", "sensitivity"]

OFFSET_KEY = "offsets"
MASS_KEY = "striker.masses"


@functools.cache
def _kinds() -> dict[str, str]:
    from granchain.scene import Material, settings

    out = {OFFSET_KEY: "length", MASS_KEY: "mass"}
    for _, key, spec in settings():
        out[key] = spec.kind
        out.update({f"{key}.{role}": spec.kind for role in spec.roles})
    out.update({f"materials.*.{key}": spec.kind for _, key, spec in settings(Material)})
    return out


def key_unit(key: str) -> str:
    """The SI unit of a dotted config key's values ("Pa" for materials.ptfe.youngs_modulus;
    "" for a number, a count, a name or an unknown key)."""
    from granchain.units import DIMENSIONS

    parts = key.split(".")
    if parts[0] == "materials" and len(parts) == 3:
        key = f"materials.*.{parts[2]}"
    return DIMENSIONS.get(_kinds().get(key, ""), ("",))[0]


@dataclass(frozen=True)
class Point:
    """One scene of a study: the raw config with ``overrides`` set, at one offset and one
    striker mass (``offset_index``, ``mass_index``: their places in offsets and
    striker.masses, for messages)."""

    offset: float  # m
    striker_mass: float  # kg
    offset_index: int = 0
    mass_index: int = 0
    # (dotted config key, value) set on the raw config before it is resolved: the axes'
    # values as the config gave them, then any drawn value (SI numbers)
    overrides: tuple[tuple[str, Any], ...] = ()
    # (dotted config key, what messages call the value): "matrix.beads.count[2]"
    names: tuple[tuple[str, str], ...] = ()
    # (dotted config key, SI value) of the matrix: / matrix_zip: keys, in config order
    axes: tuple[tuple[str, Any], ...] = ()
    # (dotted config key, SI value) of the keys an uncertainty: section drew for this point
    draws: tuple[tuple[str, Any], ...] = ()
    sample: int = -1  # the uncertainty sample index k; -1 outside an ensemble

    def values(self) -> dict[str, Any]:
        """SI value of every key this point sets: offsets and striker.masses (the point's
        own, a float each), then its axes, then its draws (a drawn key's value wins)."""
        return {OFFSET_KEY: self.offset, MASS_KEY: self.striker_mass, **dict(self.axes),
                **dict(self.draws)}

    def with_draws(self, draws: Mapping[str, Any], sample: int) -> Point:
        """This point with ``draws`` (dotted key -> SI value) set on top of its overrides:
        ``offsets`` and ``striker.masses`` change the point's own offset and mass."""
        offset = draws.get(OFFSET_KEY, self.offset)
        mass = draws.get(MASS_KEY, self.striker_mass)
        rest = tuple((k, v) for k, v in draws.items() if k not in (OFFSET_KEY, MASS_KEY))
        return dataclasses.replace(self, offset=offset, striker_mass=mass,
                                   overrides=self.overrides + rest,
                                   draws=tuple(draws.items()), sample=sample)

    def replace(self, **changes: Any) -> Point:
        return dataclasses.replace(self, **changes)


class Base(Protocol):
    """What the config gives the expansion: its resolved offsets and masses, a key's value
    read as the config reads it, and the resolved value of any key at a point."""

    source: str  # the config file, for messages
    offsets: list[float]  # m, SI, in the config's order
    masses: list[float]  # kg

    def origin(self, name: str) -> str:
        """Where the value called ``name`` (a dotted key, "matrix.beads.count[2]") came from:
        the config file, or ``--set ...``."""

    def fail(self, name: str, expected: str, got: Any) -> Exception:
        """The one-line ConfigError "SOURCE: NAME: expected EXPECTED, got GOT" (to raise)."""

    def field(self, name: str, key: str) -> Any:
        """The scene.Field of the dotted config ``key`` (a one-line ConfigError naming
        ``name`` when there is none)."""

    def convert(self, name: str, key: str, value: Any) -> Any:
        """``value`` of ``key`` in SI, checked as the config checks the key; errors and
        warnings name ``name``."""

    def nominal(self, point: Point, key: str) -> Any:
        """The resolved SI value of ``key`` in the scene of ``point`` as it stands (its
        overrides applied): the nominal of a key no axis sets."""


@dataclass(frozen=True)
class Study:
    """A study's axes and design (for listings: ``granchain sweep --dry-run``) and its
    points in order."""

    axes: tuple[Any, ...]  # granchain.study.axes.Axis
    points: tuple[Point, ...]
    # the nominal offsets (m) and striker masses (kg) as configured: the first two axes,
    # about which an uncertainty section may draw
    offsets: tuple[float, ...] = ()
    masses: tuple[float, ...] = ()
    uncertainty: Any = None  # granchain.study.uncertainty.Uncertainty, or None
    sensitivity: Any = None  # granchain.study.sensitivity.Sensitivity, or None

    @property
    def rows(self) -> int:
        """Uncertainty rows per matrix point: samples, Saltelli's rows, 1 without."""
        if self.sensitivity is not None:
            return self.sensitivity.rows(len(self.uncertainty.inputs))
        return self.uncertainty.samples if self.uncertainty is not None else 1


def expand(sections: Mapping[str, Any], base: Base) -> Study:
    """The points of a config's study sections (``SECTIONS``, as given), in order."""
    from granchain.study import axes

    matrix = axes.parse(sections, base)
    points = axes.matrix_points(matrix, base)
    points = with_samples(sections, points, base)
    uncertainty, sensitivity = _design(sections, base)
    return Study(axes=tuple(matrix), points=tuple(points), offsets=tuple(base.offsets),
                 masses=tuple(base.masses), uncertainty=uncertainty, sensitivity=sensitivity)


def _design(sections: Mapping[str, Any], base: Base) -> tuple[Any, Any]:
    """The uncertainty and sensitivity sections read as ``with_samples`` read them (which
    refused any error in them already); (None, None) without an uncertainty section."""
    from granchain.study.sensitivity import parse_sensitivity
    from granchain.study.uncertainty import parse_uncertainty

    if "uncertainty" not in sections:
        return None, None
    sens = (parse_sensitivity(sections["sensitivity"], base.source)
            if "sensitivity" in sections else None)
    uq = parse_uncertainty(sections["uncertainty"], base.source,
                           materials=tuple(getattr(base, "materials", ())),
                           field_of=base.field, saltelli=sens is not None)
    return uq, sens


# --- STUDY HOOK: uncertainty ---------------------------------------------------------------
# The one place where the points of the matrix are multiplied by the uncertainty samples.
# Each matrix point p carries the SI value of each key it sets (p.values(): offsets,
# striker.masses and its axes); base.nominal(p, key) gives the resolved SI value of any
# other key at p. A sample k of p is p.with_draws({key: SI value, ...}, k): its overrides
# gain the drawn values (read in SI), Scene.draws and Scene.sample follow from it.
def with_samples(sections: Mapping[str, Any], points: list[Point], base: Base) -> list[Point]:
    """The matrix points times the samples of an uncertainty section (Saltelli's rows with a
    sensitivity section; granchain.study.uncertainty.sample_points); as given without."""
    from granchain.study.uncertainty import sample_points

    return sample_points(sections, points, base)
