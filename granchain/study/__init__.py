"""Studies: the points of a config's run matrix (docs/config.md, "Studies").

A config without a study section is the plain matrix offsets x striker.masses, built as it
always was (granchain.config). A config with one (``SECTIONS``) is expanded here, at the raw
config level, into ``Point``s: each point is one scene, the raw config with some keys set
(``Point.overrides``), built through the config's own resolver (units, checks, warnings) by
granchain.config. The expansion is a pipeline: the matrix axes (granchain.study.axes) give
the points, in the order offsets x striker.masses x every matrix: axis x every matrix_zip:
group; then ``Points`` multiplies them by the uncertainty samples (the one place that
does); replicas (analysis.replicas) follow the whole study, as in a plain config. Each point
is computed from its index alone, so a study of up to MAX_POINTS scenes is read, counted and
bounded without making them all (``FULL_CHECK_POINTS``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, overload

from granchain.study.points import MASS_KEY as MASS_KEY
from granchain.study.points import OFFSET_KEY as OFFSET_KEY
from granchain.study.points import Base, Point

# The top-level config sections of a study, in the order they are read: a config holding
# none of them is a plain config. (A section added by another study module appends itself.)
SECTIONS: list[str] = ["matrix", "matrix_zip", "uncertainty", "sensitivity"]





# A study of more scenes than this is not expanded at load: its points are computed on
# demand (``Points``), its scenes built in chunks (granchain.config), and the checks that need
# every run id (distinct runs, runs already stored, two points giving one run, the store's
# exact size) are done by the sweep before it runs anything; the dry run and the load check
# the points at the axes' extremes (``Study.corners``) and bound the rest from them
# (docs/config.md, section 5). The dry run of 10,000 scenes builds and checks them in 26 s
# on the project's 2-core machine (benchmarks/bench_dry_run.py): within a minute.
FULL_CHECK_POINTS = 10_000
# points at the axes' extremes a study builds and checks at load (about 3 ms each): beyond
# this the dry run bounds nothing and says so
MAX_CORNERS = 2_048


@dataclass(frozen=True)
class Study:
    """A study's axes and design (for listings: ``granchain sweep --dry-run``) and its
    points in order: a tuple, or for a study of more than FULL_CHECK_POINTS scenes a
    ``Points`` sequence that computes each on demand."""

    axes: tuple[Any, ...]  # granchain.study.axes.Axis
    points: Sequence[Point]
    # the nominal offsets (m) and striker masses (kg) as configured: the first two axes,
    # about which an uncertainty section may draw
    offsets: tuple[float, ...] = ()
    masses: tuple[float, ...] = ()
    uncertainty: Any = None  # granchain.study.uncertainty.Uncertainty, or None
    sensitivity: Any = None  # granchain.study.sensitivity.Sensitivity, or None
    # the places in ``points`` of the points at the axes' extremes (``extreme_points``), in
    # order; () when they are more than MAX_CORNERS (``corner_count`` says how many)
    corner_indices: tuple[int, ...] = ()
    corner_count: int = 0

    @property
    def corners(self) -> tuple[Point, ...]:
        """The points at the axes' extremes (made when asked: an ensemble's need their
        nominal values, so builds)."""
        return tuple(self.points[i] for i in self.corner_indices)

    @property
    def rows(self) -> int:
        """Uncertainty rows per matrix point: samples, Saltelli's rows, 1 without."""
        return design_rows(self.uncertainty, self.sensitivity)

    @property
    def count(self) -> int:
        """The study's scenes (before replicas)."""
        return len(self.points)

    @property
    def deferred(self) -> bool:
        """More scenes than FULL_CHECK_POINTS: built on demand, checked in full by the sweep."""
        return self.count > FULL_CHECK_POINTS


def design_rows(uncertainty: Any, sensitivity: Any) -> int:
    """Rows per matrix point of an uncertainty section: its samples, or Saltelli's N (D + 2)
    or N (2D + 2) with a sensitivity section; 1 without."""
    if uncertainty is None:
        return 1
    if sensitivity is not None:
        return sensitivity.rows(uncertainty.dimensions)
    return uncertainty.samples


def expand(sections: Mapping[str, Any], base: Base) -> Study:
    """The points of a config's study sections (``SECTIONS``, as given), in order. Every
    section is read and the study's size refused (more than MAX_POINTS scenes) before any
    point is made; a study of at most FULL_CHECK_POINTS scenes holds its points in a tuple."""
    from granchain.study import axes

    matrix = axes.parse(sections, base)
    uncertainty, sensitivity = _design(sections, base)
    if uncertainty is not None:
        _refuse_drawn_axes(matrix, uncertainty, base)
    rows = design_rows(uncertainty, sensitivity)
    axes.refuse_size(matrix, base, rows, "rows" if sensitivity is not None else "samples",
                     sensitivity is not None)
    points: Sequence[Point] = Points(matrix, base, uncertainty, sensitivity)
    corners, corner_count = extreme_points(points)
    if len(points) <= FULL_CHECK_POINTS:
        points = tuple(points)
    return Study(axes=tuple(matrix), points=points, offsets=tuple(base.offsets),
                 masses=tuple(base.masses), uncertainty=uncertainty, sensitivity=sensitivity,
                 corner_indices=corners, corner_count=corner_count)


def _design(sections: Mapping[str, Any], base: Base) -> tuple[Any, Any]:
    """The uncertainty and sensitivity sections read (errors name the file or the --set
    that gave them); (None, None) without an uncertainty section."""
    if "uncertainty" not in sections:
        if "sensitivity" in sections:
            raise base.fail("sensitivity", "an uncertainty: section beside it, whose inputs "
                            "the indices are of", sections["sensitivity"])
        return None, None
    from granchain.study.sensitivity import parse_sensitivity  # scipy: only for an ensemble
    from granchain.study.uncertainty import BaseOrigins, parse_uncertainty

    origins = BaseOrigins(base)
    sens = (parse_sensitivity(sections["sensitivity"], origins)
            if "sensitivity" in sections else None)
    uq = parse_uncertainty(sections["uncertainty"], origins,
                           materials=tuple(getattr(base, "materials", ())),
                           field_of=base.field, saltelli=sens is not None,
                           bead_count=base.bead_count)
    return uq, sens


def _refuse_drawn_axes(matrix: list[Any], uncertainty: Any, base: Base) -> None:
    """A key both drawn and on an axis (or one a role of the other): each draw would replace
    the axis value (or the axis a drawn value), and every sample of a point would become a
    point of its own; refused. offsets and striker.masses are drawn about each of their
    values, as docs/uncertainty.md says."""
    from granchain.schema import ConfigError

    for inp in uncertainty.inputs:
        for axis in matrix:
            for key in axis.keys:
                if inp.per_bead and key == "beads.count":
                    raise ConfigError(
                        f"{base.origin(inp.where)}: {inp.where}: expected per_bead on a "
                        f"chain of one beads.count (one unit-cube column per bead), got "
                        f"beads.count swept by {axis.section}.beads.count: draw each "
                        f"chain length in a config of its own")
                if key == inp.key or key.startswith(inp.key + ".") or \
                        inp.key.startswith(key + "."):
                    raise ConfigError(
                        f"{base.origin(inp.where)}: {inp.where}: expected a key no axis "
                        f"varies, got {inp.key}, which {axis.section}.{key} sweeps (each draw "
                        f"would replace the axis value): draw it about one value, or sweep "
                        f"it, not both")


# --- STUDY HOOK: uncertainty ---------------------------------------------------------------
# The one place where the points of the matrix are multiplied by the uncertainty samples:
# ``Points.__getitem__``. Each matrix point p carries the SI value of each key it sets
# (p.values(): offsets, striker.masses and its axes); base.nominal(p, key) gives the
# resolved SI value of any other key at p. A sample k of p is p.with_draws({key: SI value,
# ...}, k) (granchain.study.uncertainty.sample_point): its overrides gain the drawn values
# (read in SI), Scene.draws and Scene.sample follow from it.
class Points(Sequence[Point]):
    """The points of a study in order, each computed from its index alone: offsets x
    striker.masses x every matrix axis (``granchain.study.axes.matrix_point``), the offset
    slowest, then times the rows of an uncertainty section, sample-major (every point's
    sample 0, then every point's sample 1, ...: a stopped sweep holds whole samples of every
    point). Row k is the same for every point (common random numbers)."""

    def __init__(self, matrix: list[Any], base: Base, uncertainty: Any = None,
                 sensitivity: Any = None) -> None:
        from granchain.study.axes import matrix_size

        self.matrix = matrix
        self.base = base
        self.uncertainty = uncertainty
        self.size = matrix_size(matrix, base)  # matrix points
        self.rows = design_rows(uncertainty, sensitivity)
        self.design = None
        if uncertainty is not None:
            from granchain.study.sensitivity import design

            self.design = design(uncertainty, sensitivity)  # (rows, inputs) of the unit cube
        self._nominals: dict[int, dict[str, float]] = {}

    def __len__(self) -> int:
        return self.size * self.rows

    @overload
    def __getitem__(self, i: int) -> Point: ...

    @overload
    def __getitem__(self, i: slice) -> list[Point]: ...

    def __getitem__(self, i: int | slice) -> Point | list[Point]:
        from granchain.study.axes import matrix_point
        from granchain.study.uncertainty import point_nominals, sample_point

        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        k, p = divmod(i, self.size)
        point = matrix_point(self.matrix, self.base, p)
        if self.uncertainty is None:
            return point
        nominal = self._nominals.get(p)
        if nominal is None:
            if len(self._nominals) >= NOMINALS_KEPT:
                self._nominals.clear()
            nominal = self._nominals[p] = point_nominals(self.uncertainty, point, self.base)
        return sample_point(self.uncertainty, self.design[k], k, point, nominal, self.base)

    def __iter__(self) -> Iterator[Point]:
        return (self[i] for i in range(len(self)))


NOMINALS_KEPT = 65_536  # matrix points whose nominal values Points remembers


def extreme_points(points: Points) -> tuple[tuple[int, ...], int]:
    """(the places of the points at the axes' extremes, in order; how many they are): every
    combination
    of the smallest and the largest offset (and the smallest curved one: the model level
    follows the offset), striker mass and numeric axis value, every value of an axis of
    names, choices or ``auto``, and, in an ensemble, the rows that hold some input's
    smallest or largest draw. What a run's steps, output and cost change monotonically in
    lies between its values at these points. () when they are more than MAX_CORNERS."""
    from granchain.study.axes import extreme_positions, matrix_index

    base = points.base
    offsets = base.offsets
    curved = [i for i, v in enumerate(offsets) if v > 0]
    choices = [sorted({offsets.index(min(offsets)), offsets.index(max(offsets)),
                       *([min(curved, key=offsets.__getitem__)] if curved else [])}),
               sorted({base.masses.index(min(base.masses)), base.masses.index(max(base.masses))}),
               *(extreme_positions(axis) for axis in points.matrix)]
    rows = [0]
    if points.design is not None and points.design.size:
        rows = sorted({int(r) for r in points.design.argmin(axis=0)} |
                      {int(r) for r in points.design.argmax(axis=0)})
    count = len(rows) * math.prod(len(c) for c in choices)
    if count > MAX_CORNERS:
        return (), count
    sizes = [len(offsets), len(base.masses), *(len(axis) for axis in points.matrix)]
    indices = sorted(k * points.size + matrix_index(combo, sizes) for k in rows
                     for combo in itertools.product(*choices))
    return tuple(indices), count
