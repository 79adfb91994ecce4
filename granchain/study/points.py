"""A study's point and what the config gives its expansion (``Base``), below the study's
modules (granchain.study.axes, uncertainty, sensitivity) and the package that runs them."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

OFFSET_KEY = "offsets"
MASS_KEY = "striker.masses"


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

    def with_draws(self, draws: Mapping[str, Any], sample: int,
                   values: Mapping[str, Any] | None = None) -> Point:
        """This point with ``draws`` (dotted key -> SI value) set on top of its overrides:
        ``offsets`` and ``striker.masses`` change the point's own offset and mass.
        ``values``: what the draws set, by config key, where they are not that (a per-bead
        draw ``beads.radius[k]`` sets bead k of the list ``beads.radius``)."""
        values = draws if values is None else values
        offset = values.get(OFFSET_KEY, self.offset)
        mass = values.get(MASS_KEY, self.striker_mass)
        rest = tuple((k, v) for k, v in values.items() if k not in (OFFSET_KEY, MASS_KEY))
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

    @property
    def bead_count(self) -> int:
        """beads.count of the config (a per_bead input's unit-cube columns)."""

    def nominal(self, point: Point, key: str) -> Any:
        """The resolved SI value of ``key`` in the scene of ``point`` as it stands (its
        overrides applied): the nominal of a key no axis sets."""
