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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granchain import analysis
from granchain.output_files import named, replaced_folder
from granchain.quantities import BY_NAME, AnalysisInputs, RunSignals, stored_scene
from granchain.scene import Scene, is_hashed, settings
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


def match(measurement: Measurement, candidates: Sequence[Candidate]) -> Match:
    """The runs of ``candidates`` whose scene agrees with every key ``measurement`` gives,
    all of one scene (replicas and ensemble samples of it count as one)."""
    runs = list(candidates)
    pinned: list[str] = []
    for key, value in measurement.scene:
        sk = scene_key(key)
        kept = [c for c in runs if same_value(sk.value_in(c.scene), value)]
        if not kept:
            held = sorted({sk.value_in(c.scene) for c in runs} - {None},
                          key=lambda v: (str(type(v)), v))
            whose = f"those at {', '.join(pinned)}" if pinned else "the runs"
            have = "; ".join(_shown(key, v) for v in held[:8])
            return Match(NO_RUN, f"no run at {_shown(key, value)}"
                         + (f" ({whose} have {have})" if held else ""))
        runs = kept
        pinned.append(_shown(key, value))
    if not runs:
        return Match(NO_RUN, "the store holds no runs")
    ok = [c for c in runs if c.status == "ok"]
    if not ok:
        return Match(FAILED, f"the matching run(s) failed: {', '.join(c.run_id for c in runs)}")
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


_KEY_OF_PATH = {path: key for path, key, _ in settings()}
# the scene's fields that are not its physics (name, warnings, study tags), and the replica
_UNHASHED = {f.name for f in dataclasses.fields(Scene) if not is_hashed(f)} | {"replica"}


def scene_differences(a: Mapping, b: Mapping, skip: Iterable[str] = ()) -> list[str]:
    """The config keys in which two scene dicts differ (a material's property as
    materials.<name>.<property>), leaving out those of ``skip``."""
    flat_a, flat_b = _flatten(a), _flatten(b)
    out = []
    for path in sorted(set(flat_a) | set(flat_b)):
        if flat_a.get(path) == flat_b.get(path):
            continue
        head, _, prop = path.rpartition(".")
        material = flat_a.get(f"{head}.name") if prop and f"{head}.name" in flat_a else None
        key = f"materials.{material}.{prop}" if material and head not in _KEY_OF_PATH else \
            _KEY_OF_PATH.get(path, path)
        if key not in skip and key.split(".")[0] not in _UNHASHED and key not in out:
            out.append(key)
    return out


def _flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, Mapping):
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): json.dumps(node, sort_keys=True)}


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


def compare_rows(data: MeasuredData, candidates: Sequence[Candidate], read: Reader,
                 extra_std: Callable[[Measurement], float] | None = None) -> list[ComparedRow]:
    """Every measurement of ``data`` against ``candidates``, in the data's order."""
    evaluator = Evaluator(read, data.conventions)
    partners = partners_of(candidates)
    out = []
    for m in data.measurements:
        found = match(m, candidates)
        if found.status != OK:
            out.append(ComparedRow(m, found.status, found.why))
            continue
        ids = tuple(c.run_id for c in found.runs)
        value, spread, why = evaluator.value(m, found.runs, partners)
        status = NOT_COMPUTABLE if why else OK
        out.append(ComparedRow(m, status, why, ids, value, spread,
                               extra_std(m) if extra_std else 0.0))
    return out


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
    """The short table: quantity, scene, data ± u, model, (model - data) / data, residual;
    then the measurements with no comparison, with why."""
    head = f"{'quantity':<15} {'scene':<22} {'data ± u':>22} {'model':>11} {'Δ/data':>8} " \
           f"{'z':>6}"
    lines = [head]
    for r in rows:
        m = r.measurement
        data = f"{_fmt(m.value / m.scale)} ± {_fmt(m.std / m.scale, 2)} {m.unit}"
        if r.status == OK:
            lines.append(f"{m.name:<15} {m.label():<22} {data:>22} "
                         f"{_fmt(_in_unit(r, r.model)):>11} "
                         f"{_signed(100 * r.relative, '.1f') + ' %':>8} "
                         f"{_signed(r.residual, '.2f'):>6}")
        else:
            lines.append(f"{m.name:<15} {m.label():<22} {data:>22} {r.status:>11}")
    missing = [r for r in rows if r.status != OK]
    if missing:
        lines.append(f"{len(missing)} measurement(s) not compared:")
        lines += [f"  {r.measurement.where()}: {r.measurement.name} at "
                  f"{r.measurement.label()}: {r.status}: {r.why}" for r in missing]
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


def row_record(r: ComparedRow, data: MeasuredData) -> dict[str, Any]:
    """One row of the table, in the data's units."""
    m = r.measurement
    keys = m.keys
    record: dict[str, Any] = {"quantity": m.name, "registry_quantity": m.quantity}
    for key, column, scale in _scene_columns(data):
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
    names = [c for _, c, _ in _scene_columns(data)]
    columns = [CSV_COLUMNS[0], CSV_COLUMNS[1], *names, *CSV_COLUMNS[2:]]
    with named(path), open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            record = row_record(r, data)
            writer.writerow({k: (_fmt(v, 6) if isinstance(v, float) else v)
                             for k, v in record.items()})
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
    offsets = sorted({r.measurement.offset for r in rows if r.measurement.offset is not None})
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
            fig, ax = plt.subplots(figsize=(5.0, 1.1 + 0.17 * len(compared)),
                                   layout="constrained")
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


def _quantity_panel(ax, group: Sequence[ComparedRow], offsets: Sequence[float],
                    mass_axis) -> None:
    by_mass = all(r.measurement.striker_mass for r in group)
    labels = [r.measurement.label() for r in group]
    unit = group[0].measurement.unit
    seen: set = set()
    for i, r in enumerate(group):
        m = r.measurement
        x = m.striker_mass * 1e3 if by_mass else i
        c = offset_colour(m.offset, offsets)
        delta = "straight (Δ = 0)" if not m.offset else f"Δ = {m.offset * 1e3:g} mm"
        first = delta not in seen
        seen.add(delta)
        ax.errorbar(x, m.value / m.scale, yerr=m.std / m.scale, fmt="o", color=c, capsize=2,
                    label=f"data, {delta}" if first else "_data")
        if r.status == OK:
            spread = r.model_spread / m.scale if r.model_spread > 0 else None
            ax.errorbar(x * MODEL_SHIFT if by_mass else i + 0.15, _in_unit(r, r.model),
                        yerr=spread, fmt="s", mfc="none", color=c, capsize=2,
                        label=f"model, {delta}" if first else "_model")
    if by_mass:
        mass_axis(ax)
        ax.set_xlabel("striker mass M (g)")
    else:
        ax.set_xticks(range(len(group)), labels, rotation=30, ha="right")
    unit_text = "" if unit == "1" else f" ({unit})"
    ax.set_ylabel(AXIS_LABELS.get(group[0].measurement.name, group[0].measurement.name)
                  + unit_text)
    shown_values = [v for r in group for v in (r.measurement.value, r.model) if v == v]
    if group[0].measurement.name == "energy_ratio":
        ax.set_ylim(bottom=0)
    elif min(shown_values) > 0 and max(shown_values) > LOG_SPAN * min(shown_values):
        ax.set_yscale("log")  # a light and a heavy striker decades apart
    ax.legend()


def _residual_panel(ax, rows: Sequence[ComparedRow]) -> None:
    y = np.arange(len(rows))[::-1]
    z = [r.residual for r in rows]
    for band, shade in ((2, "0.93"), (1, "0.85")):
        ax.axvspan(-band, band, color=shade, lw=0, label=f"±{band} u")
    ax.axvline(0, color="0.4", lw=0.7, label="_zero")
    ax.plot(z, y, "o", color="black", label="(model − data) / u")
    ax.set_yticks(y, [f"{r.measurement.name}, {r.measurement.label()}" for r in rows])
    ax.set_xlabel("residual (model − data) / u, in standard uncertainties u")
    limit = max(3.0, float(np.nanmax(np.abs(z))) * 1.1) if np.isfinite(z).any() else 3.0
    ax.set_xlim(-limit, limit)
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=3)
