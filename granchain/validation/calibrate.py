"""Calibration: the config keys no measurement fixes, fitted to measured data by bounded
least squares (docs/validation.md, "Calibrating").

The residuals are (model - data) / u, u the measurement's standard uncertainty (with the
intrinsic spread of the maximum deflection added in quadrature). Each evaluation of the
model is a sweep of exactly the scenes the data needs (the config restricted to the data's
offsets, striker masses and other scene keys, the fitted keys set) through the executor
into one store: equal parameters give equal run ids, so an evaluation done before (in this
calibration or a stopped one) is read back, not run again. The Jacobian is by finite
differences with a relative step of at least MIN_DIFF_STEP, since the guides' late
response is chaotic (docs/accuracy.md): a step of 1e-8 would differentiate noise.
"""

from __future__ import annotations

import datetime
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granchain.config import ConfigError, SweepConfig, apply_overrides, load_config, parse_yaml
from granchain.errors import GranchainError
from granchain.executors import Executor, SerialExecutor
from granchain.output_files import refuse_replacing_inputs, replaced_folder
from granchain.sweep import match_key, run_sweep
from granchain.units import DIMENSIONS, UnitError, a_kind, excerpt, to_si
from granchain.validation.compare import (
    NO_RUN,
    OK,
    PRINTED_ROWS,
    PRINTED_UNCOMPARED,
    TABLE_CSV,
    TABLE_MD,
    Candidate,
    ComparedRow,
    Evaluator,
    Match,
    match_all,
    model_rows,
    partners_of,
    store_reader,
    write_csv,
    write_figures,
    write_markdown,
)
from granchain.validation.data import (
    MeasuredData,
    Measurement,
    _suggest,
    known_scene_keys,
    load_data,
    scene_key,
)
from granchain.version import __version__

MIN_DIFF_STEP = 1e-2  # relative finite-difference step, at least (the deflection is chaotic)
# the fit stops when a step lowers the cost by less than this fraction of it (scipy's ftol):
# the maximum deflection's intrinsic spread (INTRINSIC_DEFLECTION_SPREAD) makes the cost of a
# fit that includes it noisy at the 1e-3 level, so a finer tolerance never stops such a fit
COST_TOLERANCE = 1e-3
EVALUATION_LIMIT_MESSAGE = "stopped at the evaluation limit"
# One run's maximum deflection is a sample with a spread of 0.2-1 % of itself (docs/
# accuracy.md, the standard deviation over replicas): the upper end, added to its uncertainty
INTRINSIC_DEFLECTION_SPREAD = 0.01
# A singular value of the scaled Jacobian (d z / d (value / start value) at the solution)
# below this fraction of the largest is a direction of the keys the data do not determine:
# along it the residuals move a millionth of what they move along the best-determined one,
# and (J^T J)^-1 would give its keys an infinite standard error, or pinv's silent 0
UNDETERMINED = 1e-6
# a key takes part in a near-null direction (and is not determined) when its component in
# that unit vector is at least this (a unit vector over n keys has one of at least 1/sqrt(n))
DIRECTION_COMPONENT = 1e-2
NOT_DETERMINED = "not determined by these data"
NOT_FIXED = "at its bound, not fixed by the data"
STORE_NAME = "calibration.h5"
CALIBRATED_NAME = "calibrated.yaml"
REPORT_NAME = "calibration.md"
RESULT_NAME = "calibration.json"
# kinds a fitted key may have: continuous quantities
FITTABLE = tuple(k for k in DIMENSIONS if k != "information")


class CalibrationError(GranchainError, ValueError):
    """A calibration that cannot be done as asked (one line)."""


class EvaluationLimit(Exception):
    """Raised by Model.evaluate instead of a new evaluation past the limit."""


# --- the fitted keys ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FitKey:
    """One fitted config key: its bounds and start (SI), and the scale the optimiser divides
    it by (its start value: the step and the trust region are then relative)."""

    key: str
    kind: str
    lo: float
    hi: float
    start: float
    given: str  # the --fit item as typed

    @property
    def scale(self) -> float:
        return abs(self.start) if self.start else max(abs(self.lo), abs(self.hi))

    @property
    def unit(self) -> str:
        return DIMENSIONS[self.kind][0]

    def text(self, value: float) -> str:
        """The value as a config writes it: SI, 15 digits (so it reads back to the same
        float and the same run ids), with its unit."""
        return f"{value:.15g} {self.unit}".strip()

    def shown(self, value: float, digits: int = 4) -> str:
        return f"{value:.{digits}g} {self.unit}".strip()


def parse_fit(item: str) -> tuple[str, str, str]:
    """KEY=LO:HI -> (key, lo text, hi text); CalibrationError when it is not that form."""
    where = f"--fit {excerpt(item, 60)}"
    expected = ("expected KEY=LO:HI, a dotted config key and its bounds with their unit "
                "(e.g. contact.alpha_n=0.005:0.2 or materials.ptfe.youngs_modulus=0.3 GPa:0.7 "
                "GPa)")
    key, eq, bounds = item.partition("=")
    lo, colon, hi = bounds.partition(":")
    if not eq or not colon or not key.strip() or not lo.strip() or not hi.strip():
        raise CalibrationError(f"{where}: {expected}")
    return key.strip(), lo.strip(), hi.strip()


def fit_keys(items: Sequence[str], config: SweepConfig, data: MeasuredData,
             config_path: str, overrides: Sequence[str]) -> list[FitKey]:
    """The --fit items checked: a known, continuous config key the data does not pin, once,
    LO < HI, each bound within the key's checks and accepted by the config."""
    out: list[FitKey] = []
    scene = config.scenes[0].to_dict()
    for item in items:
        key, lo_text, hi_text = parse_fit(item)
        where = f"--fit {excerpt(item, 60)}"
        sk = scene_key(key)
        if sk is None:
            raise CalibrationError(f"{where}: {excerpt(key, 60)}: unknown config key"
                                   f"{_suggest(key, known_scene_keys())}")
        if sk.field.many:
            raise CalibrationError(f"{where}: {key} is a matrix key (the measurements' own "
                                   "scene key), not a constant to fit")
        if sk.kind not in FITTABLE:
            raise CalibrationError(f"{where}: {key} is {a_kind(sk.kind)} key; only a number can be "
                                   "fitted")
        if key in data.scene_columns:
            raise CalibrationError(f"{where}: {key} is a scene key of the data (a column of "
                                   f"{data.path}): the measurements fix it")
        if any(f.key == key for f in out):
            raise CalibrationError(f"{where}: {key} is given twice")
        start = sk.get_stored(scene, missing=None)
        if start is None:
            raise CalibrationError(f"{where}: the config's scenes use no material "
                                   f"{sk.material!r}")
        if isinstance(start, dict):
            roles = " or ".join(f"{key}.{r}" for r in sk.field.roles)
            raise CalibrationError(f"{where}: {key} has per-role values in the config: fit "
                                   f"one role ({roles})")
        lo, hi = (_bound(where, name, text, sk.kind) for name, text in (("LO", lo_text),
                                                                         ("HI", hi_text)))
        if not lo < hi:
            raise CalibrationError(f"{where}: expected LO < HI, got LO = {lo_text} and "
                                   f"HI = {hi_text}")
        for name, value, text in (("LO", lo, lo_text), ("HI", hi, hi_text)):
            expected = sk.field.check(value) if sk.field.check else None
            if expected is not None:
                raise CalibrationError(f"{where}: {name} = {text} is outside what {key} "
                                       f"accepts: expected {expected}")
            try:
                load_config(config_path, [*overrides, f"{key}={value!r}"])
            except ConfigError as exc:
                raise CalibrationError(f"{where}: {name} = {text}: the config refuses it: "
                                       f"{exc}") from None
        if not lo <= start <= hi:
            start = math.sqrt(lo * hi) if lo > 0 and hi / lo >= 10 else 0.5 * (lo + hi)
        out.append(FitKey(key, sk.kind, lo, hi, float(start), item))
    return out


def _bound(where: str, name: str, text: str, kind: str) -> float:
    try:
        return to_si(text, kind)
    except UnitError as exc:
        raise CalibrationError(f"{where}: {name}: expected {a_kind(kind)}, got {text!r} "
                               f"({exc})") from None


# --- the scenes the data needs ---------------------------------------------------------------


def _set_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, (int, float)) else json.dumps(value)


@dataclass
class Scenes:
    """The scenes one evaluation runs, and what each measurement is matched to."""

    config: SweepConfig
    candidates: list[Candidate]
    matches: dict[int, list[Candidate]]  # measurement index -> its runs
    unmatched: dict[int, str]  # measurement index -> why


def needed_scenes(config_path: str, overrides: Sequence[str], data: MeasuredData,
                  sets: Sequence[str]) -> Scenes:
    """The config with ``sets`` (KEY=VALUE), restricted to exactly the scenes the data's
    measurements need (with their replicas, and the straight partners of energy ratios)."""
    groups: dict[tuple, list[int]] = {}
    for i, m in enumerate(data.measurements):
        extra = tuple((k, v) for k, v in m.scene if k not in ("offsets", "striker.masses"))
        groups.setdefault(extra, []).append(i)
    scenes, source, raw, name = [], config_path, {}, ""
    for extra, indices in groups.items():
        rows = [data.measurements[i] for i in indices]
        restrict = []
        offsets = {m.offset for m in rows if m.offset is not None}
        if offsets and all(m.offset is not None for m in rows):
            if any(m.quantity == "energy_ratio" for m in rows):
                offsets.add(0.0)
            restrict.append(f"offsets={sorted(offsets)!r}")
        masses = {m.striker_mass for m in rows if m.striker_mass is not None}
        if masses and all(m.striker_mass is not None for m in rows):
            restrict.append(f"striker.masses={sorted(masses)!r}")
        cfg = load_config(config_path, [*overrides, *restrict, *sets,
                                        *(f"{k}={_set_value(v)}" for k, v in extra)])
        scenes.extend(cfg.scenes)
        source, raw, name = cfg.source, cfg.raw, cfg.name
    everything = [Candidate(s.run_id, s.to_dict(), "ok", match_key(s), s.replica, s.replica_of)
                  for s in scenes]
    matches, unmatched, used = {}, {}, set()
    for i, (m, found) in enumerate(zip(data.measurements, match_all(data.measurements,
                                                                    everything), strict=True)):
        if found.status != OK:
            unmatched[i] = found.why
            continue
        matches[i] = found.runs
        used.update(c.run_id for c in found.runs)
        if m.quantity == "energy_ratio":
            used.update(c.match_key for c in found.runs)
    by_id = {s.run_id: s for s in scenes}
    kept = tuple(by_id[rid] for rid in dict.fromkeys(s.run_id for s in scenes) if rid in used)
    config = SweepConfig(name=name, source=source, raw=raw, scenes=kept)
    return Scenes(config, [c for c in everything if c.run_id in used], matches, unmatched)


# --- one evaluation ---------------------------------------------------------------------------


@dataclass
class Evaluation:
    """The model at one set of parameters."""

    number: int
    values: dict[str, float]  # key -> SI value
    residuals: np.ndarray  # (model - data) / u of the fitted measurements
    cost: float  # 0.5 sum residuals^2
    runs: int  # runs this evaluation needed
    ran: int  # of them run now (the rest were in the store)
    rows: list[ComparedRow] = field(default_factory=list)


class Model:
    """The fitted measurements' residuals as a function of the fitted keys' values, each
    evaluation a sweep into one store (so nothing is run twice)."""

    def __init__(self, config_path: str, overrides: Sequence[str], data: MeasuredData,
                 keys: Sequence[FitKey], writer, executor: Executor,
                 on_evaluation: Callable[[Evaluation], None] | None = None,
                 limit: int | None = None):
        self.config_path, self.overrides, self.data = config_path, list(overrides), data
        self.limit = limit  # new evaluations allowed (the start, steps, Jacobian columns)
        self.keys = list(keys)
        self.writer, self.executor, self.on_evaluation = writer, executor, on_evaluation
        self.memo: dict[tuple[float, ...], Evaluation] = {}
        self.used: list[int] | None = None  # indices of the fitted measurements
        self.extra: dict[int, float] = {}  # the model's intrinsic spread per measurement (SI)
        self.evaluations: list[Evaluation] = []
        self.excluded: dict[int, str] = {}  # measurement index -> why it is not fitted

    def sets(self, values: Sequence[float]) -> list[str]:
        return [f"{k.key}={v!r}" for k, v in zip(self.keys, values, strict=True)]

    def evaluate(self, values: Sequence[float]) -> Evaluation:
        """The model at SI ``values`` (rounded to 15 digits, as a config reads them)."""
        values = tuple(float(f"{v:.15g}") for v in values)
        if values in self.memo:
            return self.memo[values]
        if self.limit is not None and len(self.evaluations) >= self.limit:
            raise EvaluationLimit
        scenes = needed_scenes(self.config_path, self.overrides, self.data, self.sets(values))
        outcome = run_sweep(scenes.config, self.writer, self.executor)
        statuses = self.writer.statuses()  # a copy of the store's: once, not once a run
        failed = [r for r in outcome.done if r.status != "ok"] or [
            c for c in scenes.candidates if statuses.get(c.run_id) != "ok"]
        if failed:
            first = failed[0]
            why = getattr(first, "error", "") or "stored as failed"
            rid = getattr(first, "run_id", "")
            raise CalibrationError(f"at {self.describe(values)} run {rid} failed ({why}); "
                                   "the runs so far are in the store")
        from granchain.store import Store

        with Store(self.writer.path) as store:
            rows = self._rows(scenes, store)
        if self.used is None:
            self._choose(scenes, rows)
        bad = [(i, rows[i]) for i in self.used if rows[i].status != OK]
        if bad:
            i, row = bad[0]
            raise CalibrationError(f"at {self.describe(values)} the model gives no "
                                   f"{row.measurement.name} for {row.measurement.where()} "
                                   f"({row.why})")
        residuals = np.array([rows[i].residual for i in self.used])
        ev = Evaluation(len(self.evaluations) + 1, dict(zip([k.key for k in self.keys], values,
                                                            strict=True)),
                        residuals, 0.5 * float(residuals @ residuals),
                        len(scenes.config.scenes), len(outcome.done), rows)
        self.memo[values] = ev
        self.evaluations.append(ev)
        if self.on_evaluation is not None:
            self.on_evaluation(ev)
        return ev

    def _rows(self, scenes: Scenes, store) -> list[ComparedRow]:
        found = [Match(NO_RUN, scenes.unmatched[i]) if i in scenes.unmatched else
                 Match(OK, runs=scenes.matches[i]) for i in range(len(self.data.measurements))]
        rows = model_rows(self.data.measurements, found,
                          Evaluator(store_reader(store), self.data.conventions),
                          partners_of(scenes.candidates))
        for i, extra in self.extra.items():
            rows[i].extra_std = extra
            rows[i].fixed_uncertainty = math.hypot(rows[i].measurement.std, extra)
        return rows

    def _choose(self, scenes: Scenes, rows: list[ComparedRow]) -> None:
        """At the start: the measurements the fit uses (those the model gives), and the
        model's own uncertainty of each, fixed for the whole fit so that the residuals'
        weights do not move with the parameters: with replicas in the config, the standard
        error of their mean; for one run's maximum deflection INTRINSIC_DEFLECTION_SPREAD
        of its start value; else none."""
        self.used = [i for i, r in enumerate(rows) if r.status == OK]
        self.excluded = {i: f"{r.status}: {r.why}" for i, r in enumerate(rows)
                         if r.status != OK}
        for i in self.used:
            row, n = rows[i], len(scenes.matches[i])
            if n > 1:
                extra = row.model_spread / math.sqrt(n)
            elif row.measurement.quantity == "max_deflection_m":
                extra = INTRINSIC_DEFLECTION_SPREAD * abs(row.model)
            else:
                extra = 0.0
            self.extra[i] = extra
            row.extra_std = extra
            row.fixed_uncertainty = math.hypot(row.measurement.std, extra)

    def describe(self, values: Sequence[float]) -> str:
        return ", ".join(f"{k.key} = {k.shown(v, 6)}" for k, v in zip(self.keys, values,
                                                                     strict=True))


# --- the fit ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Determination:
    """What the data determine of the fitted keys: the scaled Jacobian J (d z / d p, p each
    key's value over its start value) at the solution, by its singular values."""

    singular_values: np.ndarray  # of J, largest first, one per key (0 past J's rank)
    directions: list[tuple[float, np.ndarray]]  # (singular value, unit vector in p) of each
    # near-null one (below UNDETERMINED of the largest), its largest component positive
    undetermined: tuple[int, ...]  # the keys (indices) with a component in one of them
    covariance: np.ndarray  # SI: V diag(1/s^2) V^T over the other singular values; NaN in
    # the rows and columns of the undetermined keys

    @property
    def condition(self) -> float:
        """Largest over smallest singular value (inf when the smallest is 0)."""
        s = self.singular_values
        return math.inf if not s[-1] > 0 else float(s[0] / s[-1])


def determination(jac: np.ndarray, scale: np.ndarray) -> Determination:
    """The Determination of the scaled Jacobian ``jac`` (m residuals x n keys, in p = value
    / ``scale``): its near-null directions, the keys in them, and the covariance in SI of
    the others from the singular values that are not near null (for a key with no
    component in a near-null direction that is its covariance; the near-null ones would
    only add their rounding noise)."""
    m, n = jac.shape
    # V whole (n x n) either way; U only as wide as needed (m x n: not m x m for 10^5 rows)
    _, s, vt = np.linalg.svd(jac, full_matrices=m < n)
    s = np.concatenate([s, np.zeros(n - s.size)])  # fewer residuals than keys: the rest 0
    near = s < UNDETERMINED * s[0] if s[0] > 0 else np.ones(n, dtype=bool)
    directions = []
    for value, v in zip(s[near], vt[near], strict=True):
        directions.append((float(value), v if v[np.argmax(np.abs(v))] > 0 else -v))
    undetermined = tuple(sorted({int(j) for _, v in directions
                                 for j in np.flatnonzero(np.abs(v) >= DIRECTION_COMPONENT)}))
    kept = vt[~near].T  # n x r: the determined directions
    cov = (kept / s[~near] ** 2) @ kept.T * np.outer(scale, scale)
    cov[list(undetermined), :] = np.nan
    cov[:, list(undetermined)] = np.nan
    return Determination(s, directions, undetermined, cov)


def direction_text(keys: Sequence[FitKey], v: np.ndarray) -> str:
    """'+0.707 contact.alpha_n -0.707 striker.drop_height': the components of at least
    DIRECTION_COMPONENT, largest first."""
    order = sorted((j for j in range(len(keys)) if abs(v[j]) >= DIRECTION_COMPONENT),
                   key=lambda j: -abs(v[j]))
    return " ".join(f"{v[j]:+.3g} {keys[j].key}" for j in order)


@dataclass
class Calibration:
    """What ``calibrate`` found and wrote."""

    keys: list[FitKey]
    values: np.ndarray  # SI
    standard_errors: np.ndarray  # SI, from (J^T J)^-1, not scaled by the residual variance
    correlations: np.ndarray
    covariance: np.ndarray  # SI, (J^T J)^-1
    start: Evaluation
    final: Evaluation
    evaluations: int
    runs_run: int
    used: list[Measurement]
    excluded: dict[int, str]
    diff_step: float
    message: str
    at_bound: list[str]
    determined: Determination | None = None  # None: stopped before the first Jacobian
    lines: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    @property
    def undetermined(self) -> list[str]:
        """The keys these data do not determine (no standard error is given for them)."""
        return [] if self.determined is None else [self.keys[j].key for j in
                                                   self.determined.undetermined]

    def state(self, i: int) -> str:
        """What the fit says of key ``i`` beyond its value: NOT_DETERMINED, NOT_FIXED (on a
        bound, its standard error wider than the bounds' range), 'at a bound' or ''."""
        k = self.keys[i]
        if k.key in self.undetermined:
            return NOT_DETERMINED
        if k.key in self.at_bound:
            return NOT_FIXED if self.standard_errors[i] > k.hi - k.lo else "at a bound"
        return ""

    def error_text(self, i: int, digits: int = 2) -> str:
        """'± 0.0012' (with the key's unit), or the reason there is none."""
        if self.state(i) == NOT_DETERMINED:
            return f"({NOT_DETERMINED}: no standard error)"
        return f"± {self.keys[i].shown(self.standard_errors[i], digits)}"

    @property
    def dof(self) -> int:
        return len(self.used) - len(self.keys)

    @property
    def reduced_chi2(self) -> float:
        return 2.0 * self.final.cost / self.dof if self.dof > 0 else math.nan


def calibrate(config_path: str | Path, data_path: str | Path, fits: Sequence[str],
              out_dir: str | Path, executor: Executor | None = None,
              overrides: Sequence[str] = (), store_path: str | Path | None = None,
              diff_step: float = MIN_DIFF_STEP, max_evaluations: int | None = None,
              on_evaluation: Callable[[Evaluation], None] | None = None,
              wait: bool = False, figures: bool = True,
              cost_tolerance: float = COST_TOLERANCE,
              allow_undetermined: bool = False) -> Calibration:
    """Fit the ``fits`` keys (KEY=LO:HI) of the config at ``config_path`` to the data at
    ``data_path`` (least squares on the residuals in standard uncertainties, scipy's trf
    within the bounds); runs into ``store_path`` (default: out_dir/calibration.h5), writes
    out_dir/calibrated.yaml, calibration.md, calibration.json and the data comparison of the
    calibrated model (its figures unless ``figures`` is False). Refuses (CalibrationError)
    what cannot be fitted.

    ``max_evaluations`` counts every new evaluation of the model (the start, each step's,
    each Jacobian column's; one read back from the store counts too, one repeated within
    the fit does not): on reaching it the fit stops and its result is the evaluation of
    least cost so far (EVALUATION_LIMIT_MESSAGE). ``cost_tolerance`` is scipy's ftol: the
    fit stops when a step lowers the cost by less than that fraction of it.

    A key the data do not determine (Determination) gets no standard error, and
    calibrated.yaml is not written unless ``allow_undetermined`` (Calibration.undetermined
    names them; the report and the data comparison are written either way)."""
    from scipy.optimize import least_squares

    from granchain.store import StoreWriter
    from granchain.sweep import check_store_writable

    config_path = str(config_path)
    if not MIN_DIFF_STEP <= diff_step < math.inf:  # inf: a step to -inf, refused mid-fit
        raise CalibrationError(f"--diff-step: expected a finite relative step of at least "
                               f"{MIN_DIFF_STEP:g} (the maximum deflection is chaotic at "
                               f"smaller perturbations: docs/validation.md), got {diff_step:g}")
    if not 0.0 < cost_tolerance < 1.0:
        raise CalibrationError(f"--cost-tolerance: expected a relative change of the cost in "
                               f"(0, 1), got {cost_tolerance:g}")
    if not fits:
        raise CalibrationError("calibrate: expected at least one --fit KEY=LO:HI")
    data = load_data(data_path)
    config = load_config(config_path, overrides)
    keys = fit_keys(fits, config, data, config_path, overrides)
    start_scenes = needed_scenes(config_path, overrides, data,
                                 [f"{k.key}={k.start!r}" for k in keys])
    independent = len({(data.measurements[i].quantity, data.measurements[i].scene)
                       for i in start_scenes.matches})
    _check_count(keys, independent, data)
    out = Path(out_dir)
    refuse_replacing_inputs("-o", out, (CALIBRATED_NAME, REPORT_NAME, RESULT_NAME, TABLE_CSV,
                                        TABLE_MD),
                            {"CONFIG": config_path, "DATA": data_path,
                             "DATA's sidecar": Path(data_path).with_suffix(".yaml")})
    store = Path(store_path) if store_path is not None else out / STORE_NAME
    check_store_writable(store)
    executor = executor or SerialExecutor()
    scale = np.array([k.scale for k in keys])
    with StoreWriter(store, wait=wait) as writer:
        out.mkdir(parents=True, exist_ok=True)  # a store refused (locked, not one): no folder
        model = Model(config_path, overrides, data, keys, writer, executor, on_evaluation,
                      max_evaluations)
        start = model.evaluate([k.start for k in keys])
        used = [data.measurements[i] for i in model.used]
        _check_count(keys, len({(m.quantity, m.scene) for m in used}), data)

        lo, hi = (np.array([getattr(k, b) for k in keys]) / scale for b in ("lo", "hi"))
        jacobians: list[np.ndarray] = []  # in scaled parameters, the last one last

        def residuals(p: np.ndarray) -> np.ndarray:
            return model.evaluate(p * scale).residuals

        def jacobian(p: np.ndarray) -> np.ndarray:
            jacobians.append(forward_differences(residuals, p, hi, diff_step))
            return jacobians[-1]

        try:
            fit = least_squares(residuals, np.array([k.start for k in keys]) / scale,
                                bounds=(lo, hi), method="trf", x_scale=np.ones(len(keys)),
                                jac=jacobian, ftol=cost_tolerance)
            final = model.evaluate(fit.x * scale)
            message = str(fit.message)
        except EvaluationLimit:
            final = min(model.evaluations, key=lambda e: e.cost)
            message = (f"{EVALUATION_LIMIT_MESSAGE} ({max_evaluations} evaluations): the "
                       f"result is the evaluation of least cost so far (evaluation "
                       f"{final.number}), its standard errors from the last Jacobian")
    values = np.array(list(final.values.values()))
    determined = determination(jacobians[-1], scale) if jacobians else None
    if determined is not None:
        cov = determined.covariance
    else:  # stopped before the first Jacobian
        cov = np.full((len(keys), len(keys)), np.nan)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    at_bound = [k.key for k, v in zip(keys, values, strict=True)
                if min(v - k.lo, k.hi - v) <= 1e-6 * k.scale]
    result = Calibration(keys, values, se, corr, cov, start, final, len(model.evaluations),
                         sum(e.ran for e in model.evaluations), used, model.excluded, diff_step,
                         message, at_bound, determined)
    write_config = allow_undetermined or not result.undetermined
    # every file whole, or none (output_files); a calibrated.yaml an earlier calibration
    # left in ``out`` goes when this one writes none: the folder never holds a config this
    # calibration does not stand behind
    with replaced_folder(out, stale=lambda name: name == CALIBRATED_NAME) as stage:
        staged = write_outputs(result, config_path, str(data_path), data, store, stage,
                               figures, write_config)
    result.files = [out / f.name for f in staged]
    result.lines = summary_lines(result, store)
    return result


def forward_differences(fun: Callable[[np.ndarray], np.ndarray], p: np.ndarray,
                        upper: np.ndarray, diff_step: float) -> np.ndarray:
    """d fun / d p by forward differences (backward where the step would pass ``upper``),
    the step of p_j diff_step x max(|p_j|, 1): relative to the value, and never below
    diff_step of the key's scale (p = value / scale), so a key at 0 is not differentiated
    with a step of roundoff size."""
    f0 = fun(p)
    jac = np.empty((f0.size, p.size))
    for j in range(p.size):
        h = diff_step * max(abs(p[j]), 1.0)
        step = h if p[j] + h <= upper[j] else -h
        q = p.copy()
        q[j] += step
        jac[:, j] = (fun(q) - f0) / step
    return jac


def _check_count(keys: Sequence[FitKey], independent: int, data: MeasuredData) -> None:
    if len(keys) > independent:
        raise CalibrationError(f"calibrate: {len(keys)} free keys but {independent} independent "
                               f"measurement(s) of {data.path} the config's scenes give: a fit "
                               "needs at least as many measurements as keys")


# --- what is reported and written ------------------------------------------------------------


def summary_lines(c: Calibration, store: Path) -> list[str]:
    lines = [f"{len(c.keys)} key(s) fitted to {len(c.used)} measurement(s): {c.evaluations} "
             f"evaluation(s), {c.runs_run} run(s) run (the rest read from {store}); "
             f"finite-difference step {c.diff_step:g} (relative); {c.message}",
             "fitted (standard errors from the Jacobian at the solution, (J^T J)^-1, not "
             "scaled by the residual variance):"]
    for i, (k, v) in enumerate(zip(c.keys, c.values, strict=True)):
        state = c.state(i)
        bound = f" ({state})" if state and state != NOT_DETERMINED else ""
        lines.append(f"  {k.key} = {k.shown(v, 6)} {c.error_text(i)}  (start "
                     f"{k.shown(k.start)}, bounds {k.shown(k.lo)} - {k.shown(k.hi)}){bound}")
    if len(c.keys) > 1:
        lines.append("correlations: " + "; ".join(
            f"{a.key} / {b.key} {_correlation(c.correlations[i, j])}"
            for i, a in enumerate(c.keys) for j, b in enumerate(c.keys) if j > i))
    lines += determination_lines(c)
    chi = f", chi^2 / dof = {c.reduced_chi2:.3g} (dof {c.dof})" if c.dof > 0 else ""
    lines.append(f"cost 0.5 sum z^2: {c.start.cost:.4g} at the start -> {c.final.cost:.4g}{chi}")
    lines.append("residuals z = (model - data) / u, start -> fitted:")
    for m, z0, z1 in list(zip(c.used, c.start.residuals, c.final.residuals,
                              strict=True))[:PRINTED_ROWS]:
        lines.append(f"  {m.name:<15} {m.label():<22} {z0:+8.2f} -> {z1:+8.2f}")
    if len(c.used) > PRINTED_ROWS:
        lines.append(f"  ... {len(c.used) - PRINTED_ROWS} more: every residual is in "
                     f"{REPORT_NAME} and {RESULT_NAME}")
    excluded = list(c.excluded.items())
    for i, why in excluded[:PRINTED_UNCOMPARED]:
        lines.append(f"not fitted: {c.final.rows[i].measurement.where()} "
                     f"({c.final.rows[i].measurement.name}): {why}")
    if len(excluded) > PRINTED_UNCOMPARED:
        lines.append(f"not fitted: {len(excluded) - PRINTED_UNCOMPARED} more, each with why "
                     f"in {RESULT_NAME} (not_fitted)")
    return lines


def _correlation(value: float) -> str:
    return f"{value:+.3f}" if math.isfinite(value) else "undefined"


def determination_lines(c: Calibration) -> list[str]:
    """The scaled Jacobian's singular values and condition number; the keys the data do
    not determine and the near-null directions they lie in."""
    d = c.determined
    if d is None:
        return []
    sv = ", ".join(f"{x:.3g}" for x in d.singular_values)
    lines = [f"scaled Jacobian (d z / d (value / start value)) at the solution: singular "
             f"values {sv}; condition number {d.condition:.3g}"]
    if d.directions:
        lines.append(f"{NOT_DETERMINED}: {', '.join(c.undetermined)} ({len(d.directions)} "
                     f"singular value(s) below {UNDETERMINED:g} of the largest: the residuals "
                     "do not change along these directions of the values, each divided by "
                     "its start value)")
        lines += [f"  near-null direction (singular value {value:.3g}): "
                  f"{direction_text(c.keys, v)}" for value, v in d.directions]
    return lines


def write_outputs(c: Calibration, config_path: str, data_path: str, data: MeasuredData,
                  store: Path, out: Path, figures: bool = True,
                  write_config: bool = True) -> list[Path]:
    """The calibration's files in ``out`` (calibrated.yaml only if ``write_config``)."""
    files = []
    calibrated = out / CALIBRATED_NAME
    if write_config:
        calibrated.write_text(calibrated_yaml(c, config_path, data_path))
        files.append(calibrated)
    report = out / REPORT_NAME
    report.write_text(_report_markdown(c, config_path, data_path, store))
    files.append(report)
    result = out / RESULT_NAME
    result.write_text(json.dumps(_result_record(c, config_path, data_path, store,
                                                write_config), indent=2) + "\n")
    files.append(result)
    rows = c.final.rows
    files.append(write_csv(rows, data, out / "data_comparison.csv"))
    files.append(write_markdown(rows, data, out / "data_comparison.md",
                                title=f"the calibrated {Path(config_path).name} against "
                                      f"{Path(data_path).name}"))
    if figures:
        files += write_figures(rows, out, f"calibrated {Path(config_path).name} against "
                                          f"{Path(data_path).name}")
    return files


def _finite(value: float) -> float | None:
    """A float for JSON: null for NaN and infinities (JSON has neither)."""
    return float(value) if math.isfinite(value) else None


def _result_record(c: Calibration, config_path: str, data_path: str, store: Path,
                   write_config: bool = True) -> dict:
    scaled = math.sqrt(c.reduced_chi2) if c.dof > 0 else math.nan
    d = c.determined
    return {
        "config": config_path, "data": data_path, "store": str(store),
        "granchain_version": __version__, "diff_step": c.diff_step, "method": "trf",
        "evaluations": c.evaluations, "runs_run": c.runs_run, "message": c.message,
        # in the keys' order (SI, units as "unit" says)
        # in the keys' order (SI, units as "unit" says); null: no standard error (a key the
        # data do not determine, or no Jacobian)
        "fitted": {k.key: {"unit": k.unit, "value": float(v),
                           "standard_error": _finite(se),
                           "standard_error_scaled": _finite(se * scaled), "start": k.start,
                           "lo": k.lo, "hi": k.hi, "at_bound": k.key in c.at_bound,
                           "determined": k.key not in c.undetermined,
                           "state": c.state(i)}
                   for i, (k, v, se) in enumerate(zip(c.keys, c.values, c.standard_errors,
                                                      strict=True))},
        "covariance": [[_finite(x) for x in row] for row in c.covariance],
        "correlations": [[_finite(x) for x in row] for row in c.correlations],
        "singular_values": None if d is None else [float(x) for x in d.singular_values],
        # null when the smallest singular value is 0 (an infinite condition number)
        "condition_number": None if d is None else _finite(d.condition),
        "undetermined": [] if d is None else [
            {"singular_value": value, "direction": {c.keys[j].key: float(v[j])
                                                    for j in range(len(c.keys))}}
            for value, v in d.directions],
        "calibrated_config_written": write_config,
        "cost_start": c.start.cost, "cost": c.final.cost, "dof": c.dof,
        "reduced_chi2": c.reduced_chi2 if c.dof > 0 else None,
        "residuals": [{"quantity": m.name, "scene": m.label(), "row": m.row,
                       "start": float(z0), "fitted": float(z1)}
                      for m, z0, z1 in zip(c.used, c.start.residuals, c.final.residuals,
                                           strict=True)],
        "not_fitted": {str(c.final.rows[i].measurement.row): why
                       for i, why in c.excluded.items()},
    }


def _report_markdown(c: Calibration, config_path: str, data_path: str, store: Path) -> str:
    chi = f"{c.reduced_chi2:.3g}" if c.dof > 0 else "undefined (as many keys as measurements)"
    lines = [f"# Calibration of {config_path} against {data_path}", "",
             f"Bounded least squares (scipy.optimize.least_squares, trf) on {len(c.used)} "
             f"residuals z = (model − data) / u; finite-difference Jacobian, relative step "
             f"{c.diff_step:g}; {c.evaluations} evaluations, {c.runs_run} runs run, store "
             f"{store}. {c.message}", "",
             "| key | fitted | standard error | start | bounds |", "|---|---|---|---|---|"]
    for i, (k, v) in enumerate(zip(c.keys, c.values, strict=True)):
        state = c.state(i)
        bound = f" ({state})" if state and state != NOT_DETERMINED else ""
        se = NOT_DETERMINED if state == NOT_DETERMINED else k.shown(c.standard_errors[i], 2)
        lines.append(f"| {k.key} | {k.shown(v, 6)}{bound} | {se} | "
                     f"{k.shown(k.start)} | {k.shown(k.lo)} – {k.shown(k.hi)} |")
    lines += ["", "Standard errors: sqrt of the diagonal of (JᵀJ)⁻¹, J the Jacobian of the "
              "residuals at the solution, not scaled by the residual variance (the "
              "uncertainties u are the data's stated ones); reduced χ² = 2 cost / (m − n) = "
              f"{chi}.", ""]
    if len(c.keys) > 1:
        lines += ["| correlation | " + " | ".join(k.key for k in c.keys) + " |",
                  "|---|" + "---|" * len(c.keys)]
        for i, k in enumerate(c.keys):
            lines.append(f"| {k.key} | " + " | ".join(_correlation(c.correlations[i, j])
                                                     for j in range(len(c.keys))) + " |")
        lines.append("")
    if c.determined is not None:
        shown = determination_lines(c)
        lines += [shown[0].replace("d z / d (value / start value)", "∂z / ∂(value / start "
                                   "value)"), ""]
        if len(shown) > 1:
            lines += [shown[1], "", *(f"- {line.strip()}" for line in shown[2:])]
        if c.undetermined:
            lines += ["", f"No standard error is given for a key {NOT_DETERMINED}: (JᵀJ)⁻¹ "
                      "is infinite along a near-null direction (a pseudo-inverse would "
                      "print 0). calibrated.yaml is written only with --allow-undetermined."]
        lines.append("")
    lines += [f"Cost ½ Σ z²: {c.start.cost:.4g} at the start, {c.final.cost:.4g} fitted.", "",
              "| measurement | scene | z at the start | z fitted |", "|---|---|---|---|"]
    for m, z0, z1 in zip(c.used, c.start.residuals, c.final.residuals, strict=True):
        lines.append(f"| {m.name} | {m.label()} | {z0:+.2f} | {z1:+.2f} |")
    for i, why in c.excluded.items():
        lines.append(f"\nNot fitted: {c.final.rows[i].measurement.where()}: {why}")
    return "\n".join(lines) + "\n"


# --- the calibrated config ---------------------------------------------------------------------


def calibrated_yaml(c: Calibration, config_path: str, data_path: str) -> str:
    """The original config's text with the fitted keys set (each line marked), its name
    suffixed with -calibrated, under a comment block stating the fit."""
    original = Path(config_path).read_text()
    raw = parse_yaml(original, config_path) or {}
    name = f"{raw.get('name', Path(config_path).stem)}-calibrated"
    sets = {k.key: k.text(v) for k, v in zip(c.keys, c.values, strict=True)}
    sets["name"] = name
    notes = {k.key: f"calibrated (was {k.shown(k.start, 6)})" for k in c.keys}
    notes["name"] = "calibrated"
    expected = apply_overrides(raw, [f"{k}={v}" for k, v in sets.items()])
    text = original
    for key, value in sets.items():
        text = set_in_text(text, key.split("."), value, notes[key], expected) or ""
        if not text:
            break
    if not text or parse_yaml(text, config_path) != expected:
        import yaml

        text = yaml.safe_dump(expected, sort_keys=False, allow_unicode=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    chi = f", chi^2/dof {c.reduced_chi2:.3g}" if c.dof > 0 else ""
    header = [f"# Calibrated by granchain {__version__} calibrate ({stamp}) from {config_path}",
              f"# against {data_path}: bounded least squares (trf) on {len(c.used)} residuals "
              "in standard",
              f"# uncertainties, finite-difference step {c.diff_step:g} (relative); cost "
              f"{c.start.cost:.4g} -> {c.final.cost:.4g}{chi}.",
              "# Fitted (standard errors from the Jacobian at the solution, not scaled):"]
    for i, (k, v) in enumerate(zip(c.keys, c.values, strict=True)):
        state = c.state(i)
        note = f" {state}" if state and state != NOT_DETERMINED else ""
        header.append(f"#   {k.key} = {k.shown(v, 6)} {c.error_text(i)} (bounds "
                      f"{k.shown(k.lo)} - {k.shown(k.hi)}){note}")
    if c.undetermined:
        header.append(f"# Written with --allow-undetermined: {', '.join(c.undetermined)} "
                      f"{NOT_DETERMINED} (their values are where the fit left them).")
    header.append("# Below: the original config with the fitted keys set.")
    return "\n".join(header) + "\n" + text


_COMMENT = re.compile(r"\s+#.*$")


def set_in_text(text: str, parts: list[str], value: str, note: str,
                expected: dict | None = None) -> str | None:
    """``text`` (YAML) with the dotted key ``parts`` set to ``value`` in place, its line
    ending in ``# note``; block mappings and a last level written as a flow mapping
    ({a: 1, b: 2}) are edited, an absent key is added, a scalar where ``parts`` go deeper
    (a per-role key set for one role) is written as ``expected``'s map. None where the
    text's form is not one of those (the caller then writes the mapping out whole)."""
    lines = text.splitlines()
    start, end, indent = 0, len(lines), -1
    for depth, part in enumerate(parts):
        found, child = None, None
        for i in range(start, end):
            stripped = lines[i].lstrip()
            if not stripped or stripped.startswith("#"):
                continue
            ind = len(lines[i]) - len(stripped)
            child = ind if child is None else child
            if ind == child and re.match(rf"{re.escape(part)}\s*:(\s|$)", stripped):
                found = i
                break
        child = indent + 2 if child is None else child
        if found is None:
            block = [" " * (child + 2 * j) + f"{p}:" for j, p in enumerate(parts[depth:])]
            block[-1] += f" {value}  # {note}"
            last = end
            while last > start and (not lines[last - 1].strip()
                                    or lines[last - 1].lstrip().startswith("#")):
                last -= 1
            return "\n".join(lines[:last] + block + lines[last:]) + "\n"
        line = lines[found]
        head, _, rest = line.partition(":")
        body = _COMMENT.sub("", rest).strip()
        comment = _COMMENT.search(rest)
        kept = f"; {comment.group(0).strip()[1:].strip()}" if comment else ""
        if depth == len(parts) - 1:
            lines[found] = f"{head}: {value}  # {note}{kept}"
            return "\n".join(lines) + "\n"
        if body.startswith("{") and depth == len(parts) - 2:
            leaf = parts[-1]
            pattern = re.compile(rf"([{{,]\s*{re.escape(leaf)}\s*:\s*)([^,}}]*)")
            if pattern.search(body):
                body = pattern.sub(lambda mt: mt.group(1) + value, body, count=1)
            else:
                body = body.rstrip("}").rstrip() + f", {leaf}: {value}}}"
            lines[found] = f"{head}: {body}  # {parts[-1]} {note}{kept}"
            return "\n".join(lines) + "\n"
        if body and expected is not None:  # a scalar made a map (one role set): write it so
            import yaml

            node: Any = expected
            for p in parts[:depth + 1]:
                node = node[p]
            flow = yaml.safe_dump(node, default_flow_style=True, width=10**6).strip()
            lines[found] = f"{head}: {flow}  # {parts[-1]} {note}{kept}"
            return "\n".join(lines) + "\n"
        if body:
            return None
        start, indent = found + 1, len(line) - len(line.lstrip())
        end = start
        while end < len(lines):
            stripped = lines[end].lstrip()
            if stripped and not stripped.startswith("#") and \
                    len(lines[end]) - len(stripped) <= indent:
                break
            end += 1
    return None


def replace_values(keys: Sequence[FitKey], values: Sequence[float]) -> list[str]:
    """KEY=VALUE overrides setting the fitted keys (for a sweep of the calibrated model)."""
    return [f"{k.key}={k.text(v)}" for k, v in zip(keys, values, strict=True)]

