"""The model against measured data (docs/validation.md, "Comparing a store with data").

Each measurement is matched to the runs whose scene agrees on every scene key the row
gives; its quantity is computed again from the matched runs' stored histories under the
data's conventions (the analysis functions are pure functions of the histories: nothing is
re-run), and set against the measurement in standard uncertainties. A measurement with no
run, or with several distinct scenes, is listed with the reason, not dropped.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granchain import analysis
from granchain.keys import flat_stored, stored_key
from granchain.output_files import named, refuse_replacing_inputs, replaced_folder
from granchain.quantities import BY_NAME, AnalysisInputs, RunSignals, stored_scene
from granchain.scene import Scene, is_hashed
from granchain.validation.data import (
    BY_REGISTRY,
    Conventions,
    MeasuredData,
    Measurement,
    load_data,
    same_value,
    scene_key,
    with_conventions,
)

NAN = math.nan
OK, NO_RUN, AMBIGUOUS, FAILED, NOT_COMPUTABLE = ("ok", "no run", "ambiguous", "failed",
                                                  "not computable")
TABLE_CSV = "data_comparison.csv"
TABLE_MD = "data_comparison.md"
RESIDUALS_PNG = "data_residuals.png"
PRINTED_ROWS = 50  # the printed table's rows at most (the written tables hold every row)
PRINTED_UNCOMPARED = 20  # the measurements not compared listed when printed, at most


# --- the runs a measurement can be matched to ---------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """A run (stored, or a scene about to run) as matching sees it."""

    run_id: str
    scene: dict  # Scene.to_dict(), or the stored scene JSON read back
    status: str = "ok"
    match_key: str = ""  # the straight partner's run id (sweep.match_key)
    replica: int = 0
    replica_of: str = ""
    sample: int = -1  # an uncertainty ensemble's sample index, -1 outside one
    axes: str = ""  # JSON of the scene's matrix axes (empty without)

    @property
    def group(self) -> tuple:
        """Runs of one group are one scene: its replicas, or the samples of one ensemble."""
        if self.sample >= 0:
            return ("ensemble", self.axes, self.scene["offset"],
                    self.scene["striker"]["mass"])
        return ("scene", self.replica_of or self.run_id)


def stored_candidates(attrs: Mapping[str, Mapping]) -> list[Candidate]:
    """Candidates of a store's runs (Store.run_attrs)."""
    out = []
    for rid, a in attrs.items():
        try:
            scene = json.loads(a["scene"])
        except (KeyError, TypeError, ValueError):
            continue  # a run without its scene cannot be matched
        axes = a.get("axes", "")
        out.append(Candidate(rid, scene, str(a.get("status", "")), str(a.get("match_key", "")),
                             int(a.get("replica", 0) or 0), str(a.get("replica_of", "") or ""),
                             int(a.get("sample", -1)),
                             axes if isinstance(axes, str) else json.dumps(axes,
                                                                            sort_keys=True)))
    return sorted(out, key=lambda c: c.run_id)


@dataclass
class Match:
    status: str  # OK | NO_RUN | AMBIGUOUS | FAILED
    why: str = ""
    runs: list[Candidate] = field(default_factory=list)


def _shown(key: str, value: Any) -> str:
    if key == "offsets":
        return f"offset {value * 1e3:g} mm"
    if key == "striker.masses":
        return f"striker {value * 1e3:g} g"
    return f"{key} = {value:g}" if isinstance(value, float) else f"{key} = {value}"


class CandidateIndex:
    """The candidates by the value each scene key has in them, built once per key: matching
    a measurement then looks its values up (a number by bisection within same_value's
    tolerance, anything else in a dict) instead of filtering every run once per row, so
    matching N rows against R runs costs O(N log R), not O(N x R)."""

    def __init__(self, candidates: Sequence[Candidate]):
        self.candidates = list(candidates)
        self._by_key: dict[str, _KeyValues] = {}

    def values(self, key: str) -> _KeyValues:
        if key not in self._by_key:
            sk = scene_key(key)
            self._by_key[key] = _KeyValues([sk.get_stored(c.scene, missing=None)
                                              for c in self.candidates])
        return self._by_key[key]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _KeyValues:
    """One scene key's value in each candidate (by position), as an inverted index: each
    distinct value with the set of candidates that hold it (numbers sorted, for bisection)."""

    def __init__(self, values: list[Any]):
        self.of = values
        numbers: dict[float, set[int]] = {}
        other: dict[tuple[type, Any], set[int]] = {}
        for i, v in enumerate(values):
            if _is_number(v):
                numbers.setdefault(v, set()).add(i)
            elif v is not None and isinstance(v, Hashable):
                other.setdefault((type(v), v), set()).add(i)
        self._numbers = sorted(numbers)
        self._sorted = np.array(self._numbers, dtype=float)
        self._number_sets = [frozenset(numbers[v]) for v in self._numbers]
        self._other = {k: frozenset(ids) for k, ids in other.items()}

    def distinct(self) -> list[Any]:
        """Every value the candidates hold (not None, hashable)."""
        return [*self._numbers, *(v for _, v in self._other)]

    def at(self, value: Any) -> frozenset[int]:
        """The positions of the candidates whose value is same_value as ``value``."""
        if not _is_number(value):
            key = (type(value), value) if isinstance(value, Hashable) else None
            return self._other.get(key, frozenset()) if key is not None else frozenset()
        # same_value is math.isclose(rel_tol=1e-9, abs_tol=1e-15): every match lies within
        # this window (widened a little), and each distinct value in it is checked exactly
        tol = max(1e-9 * abs(value) / (1.0 - 1e-9), 1e-15) * (1.0 + 1e-6)
        lo = int(np.searchsorted(self._sorted, value - tol, side="left"))
        hi = int(np.searchsorted(self._sorted, value + tol, side="right"))
        hits = [self._number_sets[j] for j in range(lo, hi)
                if same_value(self._numbers[j], value)]
        return hits[0] if len(hits) == 1 else frozenset().union(*hits)


def match(measurement: Measurement, candidates: Sequence[Candidate] | CandidateIndex
          ) -> Match:
    """The runs of ``candidates`` whose scene agrees with every key ``measurement`` gives,
    all of one scene (replicas and ensemble samples of it count as one)."""
    index = candidates if isinstance(candidates, CandidateIndex) else \
        CandidateIndex(candidates)
    everyone = index.candidates
    runs: frozenset[int] | None = None  # None: every candidate
    pinned: list[str] = []
    for key, value in measurement.scene:
        values = index.values(key)
        at = values.at(value)
        kept = at if runs is None else runs & at  # a set intersection walks the smaller
        if not kept:
            held_by = values.distinct() if runs is None else [values.of[i] for i in runs]
            held = sorted({v for v in held_by if isinstance(v, Hashable)} - {None},
                          key=lambda v: (str(type(v)), v))
            whose = f"those at {', '.join(pinned)}" if pinned else "the runs"
            have = "; ".join(_shown(key, v) for v in held[:8])
            return Match(NO_RUN, f"no run at {_shown(key, value)}"
                         + (f" ({whose} have {have})" if held else ""))
        runs = kept
        pinned.append(_shown(key, value))
    found = everyone if runs is None else [everyone[i] for i in sorted(runs)]
    if not found:
        return Match(NO_RUN, "the store holds no runs")
    ok = [c for c in found if c.status == "ok"]
    if not ok:
        return Match(FAILED, f"the matching run(s) failed: {', '.join(c.run_id for c in found)}")
    groups: dict[tuple, list[Candidate]] = {}
    for c in ok:
        groups.setdefault(c.group, []).append(c)
    if len(groups) > 1:
        first, second = (g[0] for g in list(groups.values())[:2])
        differ = scene_differences(first.scene, second.scene,
                                   skip={k for k, _ in measurement.scene})
        hint = f" (they differ in {', '.join(differ[:3])}: add a column for it)" if differ \
            else ""
        return Match(AMBIGUOUS, f"{len(groups)} different scenes match{hint}")
    return Match(OK, runs=next(iter(groups.values())))


def match_all(measurements: Sequence[Measurement], candidates: Sequence[Candidate]
              ) -> list[Match]:
    """``match`` of each measurement, each distinct scene matched once (a match depends on
    the measurement's scene only) against one CandidateIndex."""
    index = CandidateIndex(candidates)
    by_scene: dict[tuple, Match] = {}
    out = []
    for m in measurements:
        if m.scene not in by_scene:
            by_scene[m.scene] = match(m, index)
        out.append(by_scene[m.scene])
    return out


# the scene's fields that are not its physics (name, warnings, study tags), and the replica
_UNHASHED = {f.name for f in dataclasses.fields(Scene) if not is_hashed(f)} | {"replica"}


def scene_differences(a: Mapping, b: Mapping, skip: Iterable[str] = ()) -> list[str]:
    """The config keys in which two scene dicts differ (a material's property as
    materials.<name>.<property>), leaving out those of ``skip``."""
    flat_a, flat_b = flat_stored(a), flat_stored(b)
    out = []
    for path in sorted(set(flat_a) | set(flat_b)):
        if path in flat_a and path in flat_b and json.dumps(flat_a[path], sort_keys=True) \
                == json.dumps(flat_b[path], sort_keys=True):
            continue
        key = stored_key(path, flat_a if path in flat_a else flat_b)
        if key not in skip and key.split(".")[0] not in _UNHASHED and key not in out:
            out.append(key)
    return out


# --- the model's value of a measurement -----------------------------------------------------------


@dataclass(frozen=True)
class RunHistories:
    """What the recomputation reads of one run: its histories, scene JSON and level."""

    arrays: Mapping[str, np.ndarray]
    scene_json: str
    model: str | None


Reader = Callable[[str], RunHistories]


class Evaluator:
    """A measured quantity from runs' histories under the data's conventions, each run's
    signals computed once."""

    def __init__(self, read: Reader, conventions: Conventions):
        self.read = read
        self.conventions = conventions
        self._signals: dict[str, tuple[RunSignals, str | None]] = {}

    def signals(self, run_id: str) -> tuple[RunSignals, str | None]:
        if run_id not in self._signals:
            run = self.read(run_id)
            inputs = with_conventions(AnalysisInputs.of_scene(stored_scene(run.scene_json)),
                                      self.conventions)
            self._signals[run_id] = (RunSignals(dict(run.arrays), inputs), run.model)
        return self._signals[run_id]

    def run_value(self, quantity: str, run_id: str) -> tuple[float, str]:
        """(value in SI, why it is NaN: '' when it is not) of one run."""
        s, model = self.signals(run_id)
        q = BY_NAME[quantity]
        if not q.applies_to(model):
            return NAN, f"{model} runs have no {BY_REGISTRY.get(quantity, quantity)}"
        if quantity == "impulse_Ns" and self.conventions.impulse_window == "run":
            value = analysis.window_integral(s.t, s.force, float(s.t[0]), float(s.t[-1])) \
                if s.t.size else NAN
        else:
            value = float(q.compute(s))
        if math.isnan(value):
            return NAN, (f"{quantity} of run {run_id} is NaN (a window past the run's end: "
                         "a longer solver.t_end)" if quantity in ("impulse_Ns", "energy_J")
                         else f"{quantity} of run {run_id} is NaN")
        return value, ""

    def value(self, measurement: Measurement, runs: Sequence[Candidate],
              partners: Mapping[str, str]) -> tuple[float, float, str]:
        """(model value, spread over the runs (sample standard deviation; 0 for one run),
        why NaN) of ``measurement`` from its matched ``runs``; ``partners`` maps a curved
        run's id to its straight partner's (for the energy ratio)."""
        values = []
        for run in runs:
            if measurement.quantity == "energy_ratio":
                if run.scene["offset"] == 0.0:
                    values.append(1.0)
                    continue
                partner = partners.get(run.run_id)
                if partner is None:
                    return NAN, NAN, (f"no straight partner (run {run.match_key or '?'}, "
                                      f"offset 0) of run {run.run_id} for the energy ratio")
                curved, why = self.run_value("energy_J", run.run_id)
                straight, why_straight = self.run_value("energy_J", partner)
                if why or why_straight:
                    return NAN, NAN, why or why_straight
                values.append(curved / straight)
            else:
                value, why = self.run_value(measurement.quantity, run.run_id)
                if why:
                    return NAN, NAN, why
                values.append(value)
        mean = float(np.mean(values))
        spread = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        return mean, spread, ""


def partners_of(candidates: Sequence[Candidate]) -> dict[str, str]:
    """Curved run id -> the id of its straight partner among ``candidates`` (ok runs)."""
    ok = {c.run_id for c in candidates if c.status == "ok" and c.scene["offset"] == 0.0}
    return {c.run_id: c.match_key for c in candidates
            if c.scene["offset"] != 0.0 and c.match_key in ok}


# --- the comparison -----------------------------------------------------------------------------


@dataclass
class ComparedRow:
    """One measurement against the model."""

    measurement: Measurement
    status: str
    why: str = ""
    run_ids: tuple[str, ...] = ()
    model: float = NAN  # SI
    model_spread: float = NAN  # SI: standard deviation over the matched runs (0: one run)
    extra_std: float = 0.0  # SI: an uncertainty of the model added to the residual's
    fixed_uncertainty: float | None = None  # SI: the residual's u, when set (calibrate's)

    @property
    def difference(self) -> float:
        return self.model - self.measurement.value

    @property
    def relative(self) -> float:
        v = self.measurement.value
        return self.difference / v if v else NAN

    @property
    def uncertainty(self) -> float:
        """The residual's standard uncertainty: the measurement's, the matched runs' spread
        and ``extra_std`` in quadrature (or ``fixed_uncertainty`` where set)."""
        if self.fixed_uncertainty is not None:
            return self.fixed_uncertainty
        spread = self.model_spread if math.isfinite(self.model_spread) else 0.0
        return math.sqrt(self.measurement.std**2 + spread**2 + self.extra_std**2)

    @property
    def residual(self) -> float:
        """(model - data) / its standard uncertainty."""
        return self.difference / self.uncertainty if self.status == OK else NAN


def model_rows(measurements: Sequence[Measurement], matches: Sequence[Match],
               evaluator: Evaluator, partners: Mapping[str, str]) -> list[ComparedRow]:
    """A ComparedRow of each measurement and its match, the model's value computed once per
    quantity and set of matched runs (the rows that repeat one measurement share it)."""
    values: dict[tuple[str, tuple[str, ...]], tuple[float, float, str]] = {}
    out = []
    for m, found in zip(measurements, matches, strict=True):
        if found.status != OK:
            out.append(ComparedRow(m, found.status, found.why))
            continue
        ids = tuple(c.run_id for c in found.runs)
        if (m.quantity, ids) not in values:
            values[m.quantity, ids] = evaluator.value(m, found.runs, partners)
        value, spread, why = values[m.quantity, ids]
        out.append(ComparedRow(m, NOT_COMPUTABLE if why else OK, why, ids, value, spread))
    return out


def compare_rows(data: MeasuredData, candidates: Sequence[Candidate], read: Reader,
                 extra_std: Callable[[Measurement], float] | None = None) -> list[ComparedRow]:
    """Every measurement of ``data`` against ``candidates``, in the data's order."""
    rows = model_rows(data.measurements, match_all(data.measurements, candidates),
                      Evaluator(read, data.conventions), partners_of(candidates))
    if extra_std is not None:
        for r in rows:
            if r.status == OK:
                r.extra_std = extra_std(r.measurement)
    return rows


@dataclass
class DataComparison:
    """What ``compare_with_data`` found and wrote: ``lines`` to print, ``files`` written."""

    store: str
    data: MeasuredData
    rows: list[ComparedRow]
    lines: list[str]
    files: list[Path]

    @property
    def unmatched(self) -> list[ComparedRow]:
        return [r for r in self.rows if r.status != OK]


def store_reader(store) -> Reader:
    def read(run_id: str) -> RunHistories:
        run = store.run(run_id)
        return RunHistories(run.arrays, run.attrs["scene"], run.attrs.get("model"))

    return read


def compare_with_data(store_path: str | Path, data_path: str | Path,
                      out_dir: str | Path) -> DataComparison:
    """The runs of the store at ``store_path`` against the measurements of ``data_path``
    (a CSV, its sidecar beside it): the table (DIR/data_comparison.csv and .md) and the
    figures (DIR/data_<quantity>.png, DIR/data_residuals.png) written to ``out_dir``;
    ``lines`` is the short table to print. Bad data or an unreadable store: a
    GranchainError (one line)."""
    from granchain.store import Store

    refuse_replacing_inputs("-o", out_dir, (TABLE_CSV, TABLE_MD),
                            {"OTHER": data_path,
                             "OTHER's sidecar": Path(data_path).with_suffix(".yaml")})
    data = load_data(data_path)
    with Store(store_path) as store:
        candidates = stored_candidates(store.run_attrs())
        rows = compare_rows(data, candidates, store_reader(store))
    out = Path(out_dir)
    with replaced_folder(out) as stage:  # whole or not at all (output_files)
        staged = [write_csv(rows, data, stage / TABLE_CSV),
                  write_markdown(rows, data, stage / TABLE_MD, title=f"{store_path} against "
                                                                     f"{data_path}")]
        staged += write_figures(rows, stage, f"{Path(store_path).name} against "
                                             f"{Path(data_path).name}")
    files = [out / f.name for f in staged]
    lines = table_lines(rows) + [f"wrote {', '.join(str(f) for f in files)}"]
    return DataComparison(str(store_path), data, rows, lines, files)


# --- the table ----------------------------------------------------------------------------------


def _in_unit(row: ComparedRow, value: float) -> float:
    return value / row.measurement.scale


def _fmt(value: float, digits: int = 4) -> str:
    return "" if not math.isfinite(value) else f"{value:.{digits}g}"


def _signed(value: float, fmt: str) -> str:
    return "" if not math.isfinite(value) else f"{value:+{fmt}}"


def table_lines(rows: Sequence[ComparedRow]) -> list[str]:
    """The short table: quantity, scene, data ± u, model, (model - data) / data, residual
    (the first PRINTED_ROWS rows); then the measurements with no comparison, with why (the
    first PRINTED_UNCOMPARED). Every row is in the written table."""
    head = f"{'quantity':<15} {'scene':<22} {'data ± u':>22} {'model':>11} {'Δ/data':>8} " \
           f"{'z':>6}"
    lines = [head]
    for r in rows[:PRINTED_ROWS]:
        m = r.measurement
        data = f"{_fmt(m.value / m.scale)} ± {_fmt(m.std / m.scale, 2)} {m.unit}"
        if r.status == OK:
            lines.append(f"{m.name:<15} {m.label():<22} {data:>22} "
                         f"{_fmt(_in_unit(r, r.model)):>11} "
                         f"{_signed(100 * r.relative, '.1f') + ' %':>8} "
                         f"{_signed(r.residual, '.2f'):>6}")
        else:
            lines.append(f"{m.name:<15} {m.label():<22} {data:>22} {r.status:>11}")
    if len(rows) > PRINTED_ROWS:
        compared = sum(r.status == OK for r in rows)
        lines.append(f"... {len(rows) - PRINTED_ROWS} more row(s) ({len(rows)} in all, "
                     f"{compared} compared): every row is in {TABLE_CSV} and {TABLE_MD}")
    missing = [r for r in rows if r.status != OK]
    if missing:
        lines.append(f"{len(missing)} measurement(s) not compared:")
        lines += [f"  {r.measurement.where()}: {r.measurement.name} at "
                  f"{r.measurement.label()}: {r.status}: {r.why}"
                  for r in missing[:PRINTED_UNCOMPARED]]
        if len(missing) > PRINTED_UNCOMPARED:
            lines.append(f"  ... {len(missing) - PRINTED_UNCOMPARED} more, each with why in "
                         f"{TABLE_CSV} (column why)")
    return lines


def _scene_columns(data: MeasuredData) -> list[tuple[str, str, float]]:
    """(key, column name, scale from SI) of the data's scene keys, in the data's order."""
    out = []
    for key in data.scene_columns:
        if key == "offsets":
            out.append((key, "offset_mm", 1e3))
        elif key == "striker.masses":
            out.append((key, "striker_mass_g", 1e3))
        else:
            out.append((key, key, 1.0))
    return out


CSV_COLUMNS = ("quantity", "registry_quantity", "unit", "data", "std", "std_from", "model",
               "model_spread", "model_minus_data", "relative_difference", "residual",
               "status", "why", "run_ids", "source")


def row_record(r: ComparedRow, data: MeasuredData,
               columns: list[tuple[str, str, float]] | None = None) -> dict[str, Any]:
    """One row of the table, in the data's units (``columns``: _scene_columns(data))."""
    m = r.measurement
    keys = m.keys
    record: dict[str, Any] = {"quantity": m.name, "registry_quantity": m.quantity}
    for key, column, scale in columns if columns is not None else _scene_columns(data):
        value = keys.get(key)
        record[column] = "" if value is None else (value * scale if isinstance(
            value, float) else value)
    record |= {
        "unit": m.unit, "data": m.value / m.scale, "std": m.std / m.scale,
        "std_from": m.std_from, "model": _in_unit(r, r.model),
        "model_spread": _in_unit(r, r.model_spread), "model_minus_data":
            _in_unit(r, r.difference), "relative_difference": r.relative,
        "residual": r.residual, "status": r.status, "why": r.why,
        "run_ids": " ".join(r.run_ids), "source": m.source}
    return record


def write_csv(rows: Sequence[ComparedRow], data: MeasuredData, path: Path) -> Path:
    scene_columns = _scene_columns(data)
    names = [c for _, c, _ in scene_columns]
    with named(path), open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow([CSV_COLUMNS[0], CSV_COLUMNS[1], *names, *CSV_COLUMNS[2:]])
        for r in rows:  # a record's keys are in the header's order
            writer.writerow([_fmt(v, 6) if isinstance(v, float) else v
                             for v in row_record(r, data, scene_columns).values()])
    return path


def write_markdown(rows: Sequence[ComparedRow], data: MeasuredData, path: Path,
                   title: str) -> Path:
    conv = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in data.conventions.analysis) or "each run's own analysis"
    lines = [f"# {title}", "",
             f"Conventions of the data: {conv}; impulse over the "
             f"{data.conventions.impulse_window} window. z = (model − data) / u, u the "
             "measurement's standard uncertainty and the matched runs' spread in quadrature.",
             "", "| quantity | scene | data | u | model | model − data | (model − data) / data "
             "| z | status |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r.measurement
        status = r.status if r.status == OK else f"{r.status}: {r.why}"
        lines.append(f"| {m.name} | {m.label()} | {_fmt(m.value / m.scale)} {m.unit} | "
                     f"{_fmt(m.std / m.scale, 2)} | {_fmt(_in_unit(r, r.model))} | "
                     f"{_signed(_in_unit(r, r.difference), '.3g')} | "
                     f"{_signed(100 * r.relative, '.1f')}{' %' if r.status == OK else ''} | "
                     f"{_signed(r.residual, '.2f')} | {status} |")
    with named(path):
        path.write_text("\n".join(lines) + "\n")
    return path


# --- the figures --------------------------------------------------------------------------------


def write_figures(rows: Sequence[ComparedRow], out: Path, caption: str) -> list[Path]:
    """data_<quantity>.png for each measured quantity (model and data against striker mass,
    one colour per offset, the data's error bars and the runs' spread), and
    data_residuals.png (each comparison in standard uncertainties)."""
    from granchain.report.figures import DPI, STYLE, _mass_axis, pyplot

    plt = pyplot()
    files = []
    by_quantity: dict[str, list[ComparedRow]] = {}
    for r in rows:
        by_quantity.setdefault(r.measurement.name, []).append(r)
    offsets = sorted({o for o in (r.measurement.offset for r in rows) if o is not None})
    with plt.rc_context(STYLE):
        for name, group in by_quantity.items():
            fig, ax = plt.subplots(figsize=(3.6, 2.8), layout="constrained")
            _quantity_panel(ax, group, offsets, _mass_axis)
            fig.text(0.005, 0.003, caption, fontsize=5.5, color="0.35")
            path = out / f"data_{name}.png"
            try:
                with named(path):
                    fig.savefig(path, dpi=DPI)
            finally:
                plt.close(fig)
            files.append(path)
        compared = [r for r in rows if r.status == OK]
        if compared:
            height = 1.1 + 0.17 * len(compared) if len(compared) <= RESIDUAL_LABELS else 3.0
            fig, ax = plt.subplots(figsize=(5.0, height), layout="constrained")
            _residual_panel(ax, compared)
            fig.text(0.005, 0.003, caption, fontsize=5.5, color="0.35")
            path = out / RESIDUALS_PNG
            try:
                with named(path):
                    fig.savefig(path, dpi=DPI)
            finally:
                plt.close(fig)
            files.append(path)
    return files


def offset_colour(offset: float | None, offsets: Sequence[float]):
    """Straight black, curved offsets along the report's colour map (report.figures)."""
    import matplotlib

    if not offset:
        return "black"
    curved = [o for o in offsets if o > 0]
    pos = 0.5 if len(curved) < 2 else curved.index(offset) / (len(curved) - 1)
    return matplotlib.colormaps["plasma"](0.1 + 0.72 * pos)


AXIS_LABELS = {"peak_force": "peak force", "impulse": r"momentum $\int F\,dt$",
               "energy": r"transmitted energy $\bar\Psi$",
               "energy_ratio": r"energy ratio $\bar\Psi(\Delta)\,/\,\bar\Psi(0)$",
               "max_deflection": r"max guide deflection $|\delta|$", "arrival": "arrival time",
               "peak_time": "time of the peak", "preload": "preload F(0)"}
LOG_SPAN = 20.0  # a quantity whose values span more than this factor gets a log axis
MODEL_SHIFT = 1.06  # the model's marker this factor right of the data's (on a log mass axis)
LABELLED_ROWS = 40  # a quantity panel without striker masses labels at most this many rows
RESIDUAL_LABELS = 60  # the residual figure gives a labelled line to at most this many rows
BAR_WIDTH = 1.1  # the bars' and caps' line width: report.figures.STYLE's lines
BEST_LEGEND_POINTS = 1000  # beyond, the legend goes in a corner, not where points are fewest


def _quantity_panel(ax, group: Sequence[ComparedRow], offsets: Sequence[float],
                    mass_axis) -> None:
    """Model and data of one quantity: one errorbar series per offset for the data and one
    for the model (a series per row would cost milliseconds a row)."""
    unit = group[0].measurement.unit
    # one pass over the rows: each one's columns, in the row's unit
    columns = np.empty((len(group), 6))  # mass (g; NaN: none), value, std, model, spread, ok
    series: dict[float | None, list[int]] = {}  # offset -> its rows, in the data's order
    for i, r in enumerate(group):
        m = r.measurement
        offset = mass = None
        for key, v in m.scene:
            if key == "offsets":
                offset = v
            elif key == "striker.masses":
                mass = v
        columns[i] = (mass * 1e3 if mass else np.nan, m.value / m.scale, m.std / m.scale,
                      r.model / m.scale, r.model_spread / m.scale, r.status == OK)
        series.setdefault(offset or None, []).append(i)
    by_mass = bool(np.isfinite(columns[:, 0]).all())
    for offset, members in series.items():
        delta = "straight (Δ = 0)" if not offset else f"Δ = {offset * 1e3:g} mm"
        c = offset_colour(offset, offsets)
        x, value, std, model, spread, ok = columns[members].T
        x = x if by_mass else np.array(members, dtype=float)
        _error_bars(ax, x, value, std, "o", c, f"data, {delta}")
        ok = ok.astype(bool)
        if ok.any():
            spread = np.where(spread > 0, spread, np.nan)  # no bar where one run gives it
            _error_bars(ax, x[ok] * MODEL_SHIFT if by_mass else x[ok] + 0.15, model[ok],
                        spread[ok], "s", c, f"model, {delta}", filled=False)
    if by_mass:
        mass_axis(ax)
        ax.set_xlabel("striker mass M (g)")
    elif len(group) <= LABELLED_ROWS:
        ax.set_xticks(range(len(group)), [r.measurement.label() for r in group], rotation=30,
                      ha="right")
    else:  # too many to label: the row's place among this quantity's rows
        ax.set_xlabel(f"measurement ({len(group)}, in the data's order)")
    unit_text = "" if unit == "1" else f" ({unit})"
    ax.set_ylabel(AXIS_LABELS.get(group[0].measurement.name, group[0].measurement.name)
                  + unit_text)
    shown_values = [v for r in group for v in (r.measurement.value, r.model) if v == v]
    if group[0].measurement.name == "energy_ratio":
        ax.set_ylim(bottom=0)
    elif min(shown_values) > 0 and max(shown_values) > LOG_SPAN * min(shown_values):
        ax.set_yscale("log")  # a light and a heavy striker decades apart
    # matplotlib's "best" place tries every point: a fixed corner for a crowded panel
    ax.legend(loc="best" if len(group) <= BEST_LEGEND_POINTS else "upper left")


def _error_bars(ax, x: np.ndarray, y: np.ndarray, err: np.ndarray, marker: str, colour,
                label: str, filled: bool = True) -> None:
    """Markers at (x, y) with bars of ±err and caps (none where err is NaN). The first
    point is matplotlib's errorbar (so that the legend shows a marker with its bar), the
    rest three artists whatever their number: errorbar makes a path per bar, and on a log
    axis transforms each one apart (seconds at 10^5 points)."""
    mfc = None if filled else "none"
    first_err = err[:1] if np.isfinite(err[:1]).all() else None
    ax.errorbar(x[:1], y[:1], yerr=first_err, fmt=marker, color=colour, mfc=mfc, capsize=2,
                label=label)
    x, y, err = x[1:], y[1:], err[1:]
    has = np.isfinite(err)
    if has.any():
        xs, lo, hi = x[has], y[has] - err[has], y[has] + err[has]
        nan = np.full(xs.size, np.nan)
        # not in the layout: clipped to the axes, and the constrained layout would transform
        # every point once more to find their extent
        ax.plot(np.column_stack([xs, xs, nan]).ravel(), np.column_stack([lo, hi, nan]).ravel(),
                "-", color=colour, lw=BAR_WIDTH, label="_bars", in_layout=False)
        ax.plot(np.concatenate([xs, xs]), np.concatenate([lo, hi]), "_", color=colour,
                ms=4, mew=BAR_WIDTH, label="_caps", in_layout=False)  # capsize 2 a side
    if x.size:
        ax.plot(x, y, marker, ls="none", color=colour, mfc=mfc, label="_points",
                in_layout=False)


def _residual_panel(ax, rows: Sequence[ComparedRow]) -> None:
    """Each residual on a labelled line of its own; beyond RESIDUAL_LABELS rows, each
    against its row of the data (one series per quantity)."""
    z = np.array([r.residual for r in rows])
    limit = max(3.0, float(np.nanmax(np.abs(z))) * 1.1) if np.isfinite(z).any() else 3.0
    if len(rows) > RESIDUAL_LABELS:
        for band, shade in ((2, "0.93"), (1, "0.85")):
            ax.axhspan(-band, band, color=shade, lw=0, label=f"±{band} u")
        ax.axhline(0, color="0.4", lw=0.7, label="_zero")
        by_name: dict[str, list[int]] = {}
        for i, r in enumerate(rows):
            by_name.setdefault(r.measurement.name, []).append(i)
        row = np.array([r.measurement.row for r in rows])
        for name, members in by_name.items():
            ax.plot(row[members], z[members], ".", ms=2, label=name, in_layout=False)
        ax.set_xlabel(f"row of the data ({len(rows)} compared)")
        ax.set_ylabel("(model − data) / u")
        ax.set_ylim(-limit, limit)
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4)
        return
    y = np.arange(len(rows))[::-1]
    for band, shade in ((2, "0.93"), (1, "0.85")):
        ax.axvspan(-band, band, color=shade, lw=0, label=f"±{band} u")
    ax.axvline(0, color="0.4", lw=0.7, label="_zero")
    ax.plot(z, y, "o", color="black", label="(model − data) / u")
    ax.set_yticks(y, [f"{r.measurement.name}, {r.measurement.label()}" for r in rows])
    ax.set_xlabel("residual (model − data) / u, in standard uncertainties u")
    ax.set_xlim(-limit, limit)
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=3)
