"""What a report shows, read from a store: the summary table, completeness, the curves.

The bottom of the report package (data <- figures <- markdown): nothing here draws or
renders. Every number comes from the store (the derived values quantities.derive stored with each
run); nothing is recomputed here except the energy ratio, which needs two runs
(analysis.energy_ratios), and the derived values of runs stored by another analysis
version (``current_analysis``). docs/report.md describes each column and figure.

A store may be partial (a sweep still running, or stopped) or hold failed runs: the report
expands the run matrix of every config stored with the runs (the ``config`` attribute is
the raw YAML mapping as JSON) and lists what is planned but not stored, and which runs
failed with their errors.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granchain.config import SCHEMA, build_config
from granchain.quantities import (
    ANALYSIS_VERSION,
    QUANTITIES,
    analysis_version,
    rederive,
)
from granchain.report.axes import View, make_view, ordered
from granchain.report.variants import (
    Variants,
    find_variants,
    format_value,
    label_of,
    scene_signature,
)
from granchain.store import (
    NO_SAMPLE,
    TABLE_FIELDS,
    Store,
    StoreError,
    axis_columns,
    run_warnings,
    summary_frame,
)
from granchain.study.ensemble import REPORT_QUANTITIES, at_nominal_points, ensemble_stats
from granchain.study.uncertainty import nominal_point, stored_configs
from granchain.version import __version__

# Columns of the run around the quantities' (granchain.quantities declares those).
RUN_COLUMNS = ("run_id", "offset_mm", "striker_mass_g", "model", "status")
RUN_TAIL_COLUMNS = ("dt_s", "n_steps", "wall_time_s", "match_key", "error", "replica",
                    "replica_of")
# The contract columns of summary.csv, in order; extra columns follow.
SUMMARY_COLUMNS = (*RUN_COLUMNS, *(q.column for q in QUANTITIES if q.contract))
EXTRA_COLUMNS = (*(q.column for q in QUANTITIES if not q.contract), *RUN_TAIL_COLUMNS)
# After the replica spreads (with_spread): the run's parameter variant (its label, empty
# when the store holds one) and how many warnings it carries.
TRAILING_COLUMNS = ("variant", "n_warnings")
TEXT_COLUMNS = ("run_id", "model", "status", "match_key", "error", "replica_of", "variant")
INT_COLUMNS = ("n_steps", "replica", "n_warnings")
# Quantities whose spread over a scene's replicas is reported as <column>_spread.
SPREAD_COLUMNS = tuple(q.column for q in QUANTITIES if q.spread)


@dataclass(frozen=True)
class SharedVariants(Variants):
    """Variants that a table's ``attrs`` carry uncopied: pandas deep-copies ``attrs`` into
    every frame and row derived from a table, O(runs) each time for the run labels."""

    def __deepcopy__(self, memo: dict) -> SharedVariants:
        return self


def newest_numerics(attrs: dict[str, dict]) -> tuple[dict[str, dict], int]:
    """The runs of the newest numerics and run id version in a store, and how many older
    ones it holds.

    A NUMERICS_VERSION bump, or a change of how run ids are formed (``run_id_version``),
    changes every run id, so resuming a sweep into an older store adds each scene again
    beside its old run; reports and ``show`` use the newest version's runs only. Runs
    written before a version was recorded count as numerics version 0 (numerics 2 and
    older) and run id version 1.
    """
    version = {rid: (int(a.get("numerics_version", 0)), int(a.get("run_id_version", 1)))
               for rid, a in attrs.items()}
    newest = max(version.values(), default=(0, 1))
    keep = {rid: a for rid, a in attrs.items() if version[rid] == newest}
    return keep, len(attrs) - len(keep)


def older_numerics_note(older: int) -> str:
    return (f"{older} stored run(s) of an older numerics or run id version are left out (the "
            "store also holds runs of a newer one; a fresh store keeps them apart)")


def current_analysis(store: Store, attrs: dict[str, dict]) -> tuple[dict[str, dict], dict]:
    """``attrs`` with the derived values of every ok run stored under another analysis
    version recomputed from its histories (quantities.rederive), and how many runs of
    each stored version that took ({version: count})."""
    out, recomputed = {}, {}
    for rid, a in attrs.items():
        version = analysis_version(a)
        if version != ANALYSIS_VERSION and a.get("status") == "ok":
            run = store.run(rid)
            a = a | rederive(run.arrays, a["scene"], a.get("model")) | {
                "analysis_version": ANALYSIS_VERSION}
            recomputed[version] = recomputed.get(version, 0) + 1
        out[rid] = a
    return out, recomputed


def recomputed_note(recomputed: dict[int, int]) -> str:
    """One line: which runs' derived values the report recomputed (empty: none)."""
    if not recomputed:
        return ""
    stored = ", ".join(f"{n} from version {v}" for v, n in sorted(recomputed.items()))
    return (f"the derived values of {sum(recomputed.values())} stored run(s) come from another "
            f"analysis version ({stored}): recomputed from their stored histories with "
            f"version {ANALYSIS_VERSION}")


def summary_table(store: Store, attrs: dict[str, dict] | None = None) -> pd.DataFrame:
    """One row per run of the newest numerics version in report units: configured scenes
    before replicas, parameter variant by variant (``variants``), each sorted by offset
    then striker mass; derived values of another analysis version are recomputed
    (``current_analysis``; the table's ``attrs["recomputed"]`` says how many).

    Columns: SUMMARY_COLUMNS (the contract, in order), then EXTRA_COLUMNS, replicas_ok and
    the spreads (``with_spread``), then TRAILING_COLUMNS. ``attrs["variants"]``: the
    store's parameter variants (report.variants.Variants).
    """
    attrs = newest_numerics(store.run_attrs() if attrs is None else attrs)[0]
    attrs, recomputed = current_analysis(store, attrs)
    found = find_variants(attrs)
    variants = SharedVariants(found.keys, found.labels, found.order, found.values)
    raw = summary_frame(attrs, TABLE_FIELDS)
    columns = {"run_id": raw["run_id"], "offset_mm": raw["offset_m"] * 1e3,
               "striker_mass_g": raw["striker_mass_kg"] * 1e3, "model": raw["model"],
               "status": raw["status"]}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for q in QUANTITIES:
            columns[q.column] = (q.of_runs(raw) if q.compute is None
                                 else raw[q.name] * q.column_scale)
    columns |= {col: raw[col] for col in RUN_TAIL_COLUMNS}
    out = pd.DataFrame(columns, columns=[*SUMMARY_COLUMNS, *EXTRA_COLUMNS])
    for col in out.columns:  # an empty store gives object columns: make numbers numbers
        if col not in TEXT_COLUMNS:
            out[col] = pd.to_numeric(out[col], errors="coerce").astype(
                "int64" if col in INT_COLUMNS else "float64")
    out = with_spread(out)
    out["variant"] = [variants.labels.get(rid, "") for rid in out["run_id"]]
    out["n_warnings"] = raw["n_warnings"].to_numpy(dtype="int64")
    study = study_columns(attrs, list(out["run_id"]), variants)
    for col, values in study.items():
        out[col] = values
    rank = out["variant"].map(variants.rank)
    out = out.assign(_rank=rank).sort_values(
        ["replica", "_rank", "offset_mm", "striker_mass_g", *study.attrs["axis_keys"],
         "sample"], kind="stable").drop(columns="_rank").reset_index(drop=True)
    out.attrs |= study.attrs
    out.attrs["recomputed"] = recomputed
    out.attrs["variants"] = variants
    # Kept with the table so the report can print them; re-raised for library callers.
    out.attrs["warnings"] = [str(w.message) for w in caught]
    for message in out.attrs["warnings"]:
        warnings.warn(message, stacklevel=2)
    return out


def nominal_points(attrs: dict[str, dict]) -> dict[str, tuple[float, float]]:
    """run_id -> (nominal offset mm, nominal striker mass g) of every scene of the stored
    configs with an ``uncertainty:`` or ``sensitivity:`` section: the matrix point it is a
    sample of (its drawn offset or mass aside; ``nominal_point``). Replicas are left out."""
    out = {}
    for raw in stored_configs(attrs):
        if not {"uncertainty", "sensitivity"} & set(raw):
            continue
        try:
            cfg = build_config(raw, "<stored config>")
        except Exception:  # noqa: BLE001 - completeness says why; the runs keep their own
            continue
        points = cfg.study.points if cfg.study is not None else ()
        for i, scene in enumerate(cfg.scenes[:len(points)]):  # replicas follow the points
            offset, mass = nominal_point(raw, cfg, i)
            out[scene.run_id] = (offset * 1e3, mass * 1e3)
    return out


def ensemble_table(table: pd.DataFrame, attrs: dict[str, dict],
                   quantities: Sequence[str] = REPORT_QUANTITIES,
                   run_ids: Collection[str] | None = None) -> pd.DataFrame | None:
    """The ensemble statistics of a summary table (``summary_table``: report units,
    a ``variant`` column, ``attrs`` study_keys and variants) whose runs are samples of an
    ``uncertainty:`` (or ``sensitivity:``) section (``sample`` >= 0): one row per study point
    and variant (its nominal offset and striker mass, its matrix axes and variant keys, its
    variant), variant by variant, with each of ``quantities``' mean, sd, q05 and q95 over
    the group's ok samples (replica 0) and n_samples; None for a table without samples.
    ``run_ids``: only those runs (None: every sample). ``attrs``: the runs' stored
    attributes, whose configs give each sample's nominal point (a drawn offset or mass is
    grouped at the value it was drawn about). The energy ratio is the table's: each sample
    over its straight partner's same sample (``match_key``)."""
    if not len(table) or not (table["sample"] >= 0).any():
        return None
    runs = table[(table["sample"] >= 0) & (table["replica"] == 0)]
    if run_ids is not None:
        runs = runs[runs["run_id"].isin(set(run_ids))]
    runs = at_nominal_points(runs, nominal_points(attrs))
    by = ["variant", "offset_mm", "striker_mass_g", *table.attrs["study_keys"]]
    out = ensemble_stats(runs, by, quantities)
    rank = out["variant"].map(table.attrs["variants"].rank)
    out = out.assign(_rank=rank).sort_values(["_rank", "offset_mm", "striker_mass_g"],
                                             kind="stable").drop(columns="_rank")
    return out[[*by[1:], "variant", *out.columns[len(by):]]].reset_index(drop=True)


def ensemble_configs(attrs) -> list[dict]:
    """The distinct stored configs (raw mappings) of ``attrs``' runs with an uncertainty
    section and no sensitivity section, in the order first met."""
    return [raw for raw in stored_configs(attrs)
            if "uncertainty" in raw and "sensitivity" not in raw]


def ensemble_run_ids(attrs) -> set[str]:
    """The run ids of the samples (replica 0) of ``attrs``' uncertainty configs
    (``ensemble_configs``), each config expanded again: the same seed, the same run ids."""
    ids = set()
    for raw in ensemble_configs(attrs):
        config = build_config(raw, "<stored config>")
        points = config.study.points  # replicas (analysis.replicas) follow them: not samples
        ids |= {s.run_id for s in config.scenes[:len(points)] if s.sample >= 0}
    return ids


def store_ensembles(store) -> pd.DataFrame:
    """The ensemble statistics of a store's uncertainty configs (``ensemble_table`` over the
    report's summary table (``summary_table``, with its variants), the runs of
    ``ensemble_run_ids``): one row per study point and
    parameter variant, columns offset_mm and striker_mass_g (nominal: the config's values,
    about which an offset or a mass is drawn), the point's matrix axes and variant keys
    (dotted keys, SI), variant (its label, empty when the store holds one), then for each
    quantity with a spread (granchain.quantities, in the report's columns and units:
    peak_force_N, impulse_Ns, energy_J, energy_ratio, max_deflection_mm) ``<q>_mean``,
    ``<q>_sd``, ``<q>_q05``, ``<q>_q95``, and n_samples. The energy ratio is per sample, over
    the straight partner's same sample (match_key). A sample that several stored configs
    plan (a sweep extended to more samples) is one run and counts once."""
    attrs = store.run_attrs()
    quantities = [q.column for q in QUANTITIES if q.spread]
    out = ensemble_table(summary_table(store, attrs), attrs, quantities,
                         ensemble_run_ids(attrs))
    if out is None:
        return ensemble_stats(pd.DataFrame(columns=["offset_mm", "striker_mass_g", "sample",
                                                    "status", *quantities]),
                              ["offset_mm", "striker_mass_g"], quantities)
    return out


class StudyColumns(dict):
    """column -> values (in run order), with ``attrs``: axis_keys, draw_keys, study_keys."""

    attrs: dict


def study_columns(attrs: dict[str, dict], run_ids: list[str],
                  variants: Variants) -> StudyColumns:
    """The summary columns of a study, for the runs ``run_ids``: one per ``matrix:`` axis
    key and per ``uncertainty:`` key drawn (store.axis_columns: named by the dotted key, SI
    values, NaN where a run has no such key), one per key the parameter variants differ in
    that is neither (its SI value; text for a text key), then ``sample`` (-1 outside an
    ensemble, here for every store).

    ``attrs``: axis_keys and draw_keys, and study_keys: the keys a figure can be drawn
    over besides offset and striker mass (axes, then the variants' keys).
    """
    study = axis_columns({rid: attrs[rid] for rid in run_ids}).set_index("run_id")
    axis_keys = list(dict.fromkeys(k for rid in run_ids
                                   for k in json.loads(attrs[rid].get("axes") or "{}")))
    out = StudyColumns()
    for key in study.columns.drop("sample", errors="ignore"):
        out[key] = study[key].reindex(run_ids).to_numpy()
    draw_keys = [k for k in out if k not in axis_keys]
    variant_keys = [k for k in variants.keys if k not in out]
    for key in variant_keys:
        i = variants.keys.index(key)
        column = [variants.values.get(variants.labels.get(rid, ""), (None,) * len(
            variants.keys))[i] for rid in run_ids]
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in column)
        out[key] = (np.array(column, dtype=float) if numbers
                    else np.array([format_value(v) for v in column], dtype=object))
    out["sample"] = np.array([int(attrs[rid].get("sample", NO_SAMPLE)) for rid in run_ids],
                             dtype="int64")
    out.attrs = {"axis_keys": tuple(axis_keys), "draw_keys": tuple(draw_keys),
                 "study_keys": (*axis_keys, *variant_keys)}
    return out


def with_spread(table: pd.DataFrame) -> pd.DataFrame:
    """Add ``<q>_spread`` (sample standard deviation over a configured scene and its ok
    replicas; NaN without replicas) and ``replicas_ok`` to the rows of configured scenes."""
    out = table.copy()
    ok = out[out["status"] == "ok"]
    members = {rid: [rid] for rid in ok.loc[ok["replica"] == 0, "run_id"]}
    for rid, base in zip(ok["run_id"], ok["replica_of"], strict=True):
        if base in members:
            members[base].append(rid)
    # plain arrays and positions: one pass, not a pandas lookup per scene
    position = {rid: i for i, rid in enumerate(out["run_id"])}
    ok_position = {rid: i for i, rid in enumerate(ok["run_id"])}
    ok_values = {col: ok[col].to_numpy(dtype=float) for col in SPREAD_COLUMNS}
    replicas_ok = np.zeros(len(out), dtype="int64")
    spreads = {col: np.full(len(out), math.nan) for col in SPREAD_COLUMNS}
    for base, ids in members.items():
        if len(ids) < 2:
            continue
        row = position[base]
        replicas_ok[row] = len(ids) - 1
        at = [ok_position[rid] for rid in ids]
        for col in SPREAD_COLUMNS:
            values = ok_values[col][at]
            if np.isfinite(values).all():
                spreads[col][row] = float(np.std(values, ddof=1))
    out["replicas_ok"] = replicas_ok
    for col in SPREAD_COLUMNS:
        out[f"{col}_spread"] = spreads[col]
    return out


def ok_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The successful runs of configured scenes (replicas only feed the spread columns)."""
    return table[(table["status"] == "ok") & (table["replica"] == 0)]


# --- completeness: what the stored configs planned against what the store holds -----------


@dataclass
class Completeness:
    """The run matrix of the stored configs against the runs in the store."""

    config_names: list[str]
    planned: int | None  # unique planned run ids; None when no config could be expanded
    stored: int
    ok: int
    failed: pd.DataFrame  # run_id, offset_mm, striker_mass_g, error (, variant)
    # run_id, offset_mm, striker_mass_g, variant, axes (a study's (key, SI value) pairs):
    # planned, not stored
    missing: pd.DataFrame
    notes: list[str] = field(default_factory=list)
    # one line per parameter variant when the store holds several (their own counts)
    variant_lines: list[str] = field(default_factory=list)
    # an ensemble's missing runs by sample: {sample k: how many of its runs are missing}
    missing_samples: dict[int, int] = field(default_factory=dict)

    @property
    def is_complete(self) -> bool:
        return self.planned is not None and self.missing.empty and self.failed.empty

    def lines(self) -> list[str]:
        """Plain-text account, one fact a line (report.md and ``granchain show``)."""
        out = []
        names = ", ".join(self.config_names) or "unknown"
        if self.planned is None:
            out.append(f"{self.stored} run(s) stored ({self.ok} ok, {len(self.failed)} failed); "
                       "the planned matrix is unknown.")
        else:
            out.append(f"config {names}: {self.planned} run(s) planned, {self.stored} stored "
                       f"({self.ok} ok, {len(self.failed)} failed), {len(self.missing)} missing.")
        out.extend(self.variant_lines)
        if self.missing_samples:  # drawn offsets and masses: by sample, not by point
            listed = ", ".join(f"{k} ({n})" for k, n in sorted(self.missing_samples.items()))
            out.append(f"missing by ensemble sample (runs missing): {listed}")
        elif not self.missing.empty and any(self.missing.get("axes", ())):
            out.extend(_missing_points(self.missing))
        elif not self.missing.empty:
            for (label, offset), rows in _by_variant_offset(self.missing):
                masses = ", ".join(f"{m:g}" for m in sorted(rows["striker_mass_g"]))
                out.append(f"missing at Δ = {offset:g} mm{_also(label)}: M = {masses} g")
        # one line per distinct error, so a sweep-wide failure does not fill the page
        errors = self.failed.assign(message=[one_line(e) for e in self.failed["error"]])
        for message, rows in errors.groupby("message", sort=False):
            out.append(f"failed {runs_where(rows)}: {message}")
        out.extend(self.notes)
        return out


MISSING_POINTS_SHOWN = 8  # a study's missing points a line names before "... and N more"


def _missing_points(missing: pd.DataFrame) -> list[str]:
    """A study's missing runs, one line per offset and striker mass (and variant), each
    naming the axis values of its missing points: "missing at Δ = 0 mm, M = 14.1 g:
    beads.count = 7; beads.count = 9"."""
    from granchain.report.axes import _is_number as is_number
    from granchain.report.axes import value_text

    among: dict[str, list] = {}
    for axes in missing["axes"]:
        for key, value in axes:
            among.setdefault(key, []).append(value)
    out = []
    for (label, offset), rows in _by_variant_offset(missing):
        for mass, group in rows.groupby("striker_mass_g", sort=True):
            points = [", ".join(value_text(k, v, [x for x in among[k] if is_number(x)])
                                for k, v in axes) or "the point without axis values"
                      for axes in group["axes"]]
            more = len(points) - MISSING_POINTS_SHOWN
            shown = "; ".join(points[:MISSING_POINTS_SHOWN]) + (
                f"; ... and {more:,} more" if more > 0 else "")
            out.append(f"missing at Δ = {offset:g} mm, M = {mass:g} g{_also(label)}: {shown}")
    return out


def _also(label: str) -> str:
    return f", {label}" if label else ""


def _by_variant_offset(rows: pd.DataFrame):
    """(variant label, offset) groups of ``rows``, in the order the rows come in."""
    labels = rows["variant"] if "variant" in rows else pd.Series("", index=rows.index)
    return rows.assign(variant=labels).groupby(["variant", "offset_mm"], sort=False)


def runs_where(rows: pd.DataFrame) -> str:
    """Which runs ``rows`` (run_id, offset_mm, striker_mass_g, [variant]) are, in a few
    words: one run by its id and point, several by offset (and variant) and mass."""
    if len(rows) == 1:
        row = rows.iloc[0]
        label = row["variant"] if "variant" in rows else ""
        return (f"{row['run_id']} (Δ = {row['offset_mm']:g} mm, "
                f"M = {row['striker_mass_g']:g} g{_also(label)})")
    # offsets with the same masses (and variant) share one entry: "Δ = 0, 11.4 mm: M = ..."
    merged: dict[tuple[str, str], list[float]] = {}
    for (label, off), g in _by_variant_offset(rows.sort_values(["offset_mm"], kind="stable")):
        masses = ", ".join(f"{m:g}" for m in sorted(set(g["striker_mass_g"])))
        merged.setdefault((label, masses), []).append(off)
    groups = [f"Δ = {', '.join(f'{o:g}' for o in offs)} mm{_also(label)}: M = {masses} g"
              for (label, masses), offs in merged.items()]
    return f"{len(rows)} runs (" + "; ".join(groups) + ")"


def one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split()) or "(no error message stored)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _point(offset_mm: float, mass_g: float) -> tuple[float, float]:
    return round(float(offset_mm), 6), round(float(mass_g), 6)


def _planned(configs: list[str], variants: Variants
             ) -> tuple[list[str], dict[str, tuple[float, float, str, int, tuple]], list[str]]:
    """(config names, run_id -> (offset mm, mass g, variant label, sample, a study's axis
    values: (key, SI value) pairs), notes) of the stored configs' run matrices."""
    names, planned, notes = [], {}, []
    for text in configs:
        try:
            raw = json.loads(text)
            cfg = build_config(raw, "<stored config>")
        except Exception as exc:  # noqa: BLE001 - an old or foreign config must not stop a report
            notes.append(f"a stored config could not be expanded ({type(exc).__name__}: {exc})")
            continue
        names.append(cfg.name)
        labels = {}
        for scene in cfg.scenes:  # a replica: the label of the scene it replicates
            label = labels.get(scene.replica_of) if scene.replica > 0 else None
            if label is None:
                label = label_of(variants.keys, scene_signature(scene))
            labels[scene.run_id] = label
            planned[scene.run_id] = (scene.offset * 1e3, scene.striker.mass * 1e3, label,
                                     scene.sample, scene.axes)
    return names, planned, notes


def completeness(table: pd.DataFrame, attrs: dict[str, dict]) -> Completeness:
    variants = table.attrs.get("variants") or find_variants(attrs)
    configs = sorted({a["config"] for a in attrs.values() if a.get("config")})
    names, planned, notes = _planned(configs, variants)
    stored = set(table["run_id"])
    unmatched = [rid for rid in planned if rid not in stored]
    extra = stored - set(planned)
    # A store written by another granchain version may hash the same scenes differently:
    # fall back to (variant, offset, mass) for those, and say so.
    by_point = {}
    points = dict(zip(table["run_id"], zip(table["variant"], table["offset_mm"],  # one pass
                                           table["striker_mass_g"], strict=True), strict=True))
    for rid in sorted(extra):
        label, offset_mm, mass_g = points[rid]
        by_point.setdefault((label, *_point(offset_mm, mass_g)), rid)
    matched_loosely = 0
    missing_rows = []
    missing_samples: dict[int, int] = {}
    for rid in unmatched:
        off, m, label, sample, axes = planned[rid]
        hit = by_point.pop((label, *_point(off, m)), None)
        if hit is None:
            missing_rows.append((rid, off, m, label, axes))
            if sample >= 0:
                missing_samples[sample] = missing_samples.get(sample, 0) + 1
        else:
            matched_loosely += 1
            extra.discard(hit)
    if matched_loosely:
        notes.append(f"{matched_loosely} stored run(s) match the planned matrix by offset and "
                     "mass only: their scene differs from what this granchain expands from the "
                     "stored config (written by another version?)")
    missing = pd.DataFrame(missing_rows, columns=["run_id", "offset_mm", "striker_mass_g",
                                                  "variant", "axes"])
    missing = missing.assign(_rank=missing["variant"].map(variants.rank)).sort_values(
        ["_rank", "offset_mm", "striker_mass_g"]).drop(columns="_rank").reset_index(drop=True)
    failed = table.loc[table["status"] != "ok", ["run_id", "offset_mm", "striker_mass_g",
                                                  "error", "variant"]].reset_index(drop=True)
    if planned and extra:
        notes.append(f"{len(extra)} stored run(s) are not in any stored config's matrix")
    variant_lines = [variants.note()] if variants.many else []
    if variants.many:
        for label in variants.order:
            rows = table[table["variant"] == label]
            n_planned = sum(1 for _, _, lab, _, _ in planned.values() if lab == label)
            n_failed = int((rows["status"] != "ok").sum())
            n_missing = int((missing["variant"] == label).sum())
            counts = f"{n_planned} run(s) planned, " if planned else ""
            variant_lines.append(f"{label}: {counts}{len(rows)} stored ({len(rows) - n_failed} "
                                 f"ok, {n_failed} failed), {n_missing} missing.")
    return Completeness(
        config_names=sorted(set(names)), planned=len(planned) if planned else None,
        stored=len(table), ok=int((table["status"] == "ok").sum()), failed=failed,
        missing=missing, notes=notes, variant_lines=variant_lines,
        missing_samples=missing_samples)


# --- the runs' warnings, grouped ----------------------------------------------------------

# A number in a message (not a digit inside a name such as steel_440c or p0).
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?")


def message_pattern(message: str) -> str:
    """The message with every number replaced by '#': messages that differ only in their
    numbers (the same warning at other loads) share it."""
    return NUMBER.sub("#", message)


def merge_messages(messages: list[str]) -> str:
    """Messages of one pattern as one: each number that differs between them shown as its
    range over them ("p0 = 3.2–5.1 GPa"), the others as they are."""
    distinct = list(dict.fromkeys(messages))
    if len(distinct) == 1:
        return distinct[0]
    parts = NUMBER.split(distinct[0])
    numbers = list(zip(*(NUMBER.findall(m) for m in distinct), strict=True))
    out = [parts[0]]
    for texts, tail in zip(numbers, parts[1:], strict=True):
        if len(set(texts)) == 1:
            out.append(texts[0])
        else:
            ordered = sorted(texts, key=float)
            out.append(f"{ordered[0]}–{ordered[-1]}")
        out.append(tail)
    return "".join(out)


@dataclass
class WarningGroup:
    """One warning, or warnings that differ only in their numbers, and the runs it is on."""

    text: str  # the message, numbers that differ shown as their range
    runs: pd.DataFrame  # run_id, offset_mm, striker_mass_g, variant

    def line(self) -> str:
        return f"{self.text}; on {runs_where(self.runs)}"


def warning_groups(table: pd.DataFrame, attrs: dict[str, dict]) -> list[WarningGroup]:
    """The warnings stored with the runs of ``table``, grouped by ``message_pattern``, in
    the order they first appear (table order)."""
    messages: dict[str, list[str]] = {}
    members: dict[str, list[int]] = {}
    for i, rid in enumerate(table["run_id"]):
        for message in run_warnings(attrs.get(rid, {})):
            pattern = message_pattern(message)
            messages.setdefault(pattern, []).append(message)
            if i not in members.setdefault(pattern, []):
                members[pattern].append(i)
    columns = ["run_id", "offset_mm", "striker_mass_g", "variant"]
    return [WarningGroup(merge_messages(messages[p]),
                         table.iloc[members[p]][columns].reset_index(drop=True))
            for p in messages]


def warnings_count_line(table: pd.DataFrame) -> str:
    """How many runs carry warnings, in one line."""
    n = int((table["n_warnings"] > 0).sum()) if len(table) else 0
    if n == 0:
        return "no stored run carries a warning."
    return f"{n} of {len(table)} stored run(s) carry warnings."


# --- everything the figures need, loaded once ----------------------------------------------


@dataclass
class Curves:
    """The histories of one run that the figures draw (SI)."""

    t: np.ndarray
    force: np.ndarray
    t_guide: np.ndarray | None
    deflection: np.ndarray | None


@dataclass
class ReportData:
    store: Store
    table: pd.DataFrame
    attrs: dict[str, dict]
    completeness: Completeness
    offsets_mm: list[float]  # every offset planned or stored: fixes the colour of each
    window_ms: float
    arrival_at_ms: float
    view: View  # what the per-run figures draw along x, as series and as panels
    # an ensemble's statistics, one row per scene group (None: not an ensemble)
    ensemble: pd.DataFrame | None = None
    _curves: dict[str, Curves] = field(default_factory=dict, repr=False)

    def history_fixed(self) -> dict[str, object]:
        """The value each study key is held at in the figures of histories (force profiles
        and maps, the deflection history), which draw one run per offset, mass and variant:
        each matrix axis at the middle of its values, an ensemble at its first sample."""
        ok = self.ok
        fixed: dict[str, object] = {}
        for key in self.table.attrs.get("axis_keys", ()):
            values = ordered(ok[key])
            if len(values) > 1:
                fixed[key] = values[(len(values) - 1) // 2]
        if len(ok) and (ok["sample"] >= 0).any():
            fixed["sample"] = int(ok["sample"].min())
        return fixed

    def history_rows(self) -> pd.DataFrame:
        """The ok runs the figures of histories draw (``history_fixed``)."""
        ok = self.ok
        for key, value in self.history_fixed().items():
            ok = ok[np.isclose(ok[key].to_numpy(dtype=float), float(value), rtol=1e-12,
                               atol=0.0)]
        return ok

    def figure_rows(self) -> pd.DataFrame:
        """The rows the per-run figures draw: the ensemble's scene groups, or the ok runs."""
        return self.ok if self.ensemble is None else self.ensemble

    @property
    def ok(self) -> pd.DataFrame:
        return ok_rows(self.table)

    @property
    def variants(self) -> Variants:
        return self.table.attrs["variants"]

    def warning_groups(self) -> list[WarningGroup]:
        """The runs' warnings grouped; an ensemble's runs named by their nominal points (a
        drawn offset or mass would name each sample apart)."""
        table = self.table
        if self.ensemble is not None:
            table = at_nominal_points(table, nominal_points(self.attrs))
        return warning_groups(table, self.attrs)

    def curves(self, run_id: str) -> Curves:
        """Sensor force and guide deflection of one run (read once, then cached)."""
        if run_id not in self._curves:
            try:
                run = self.store.run(run_id)
            except StoreError as exc:  # a damaged run: a gap in the figures, said once
                warnings.warn(f"{exc}; left out of the figures", stacklevel=2)
                gap = np.array([0.0]), np.array([math.nan])
                self._curves[run_id] = Curves(*gap, *gap)
                return self._curves[run_id]
            arrays = run.arrays
            t_guide = deflection = None
            if "guide_deflection" in arrays:
                t_guide = arrays[run.time_base("guide_deflection")]
                deflection = arrays["guide_deflection"]
            self._curves[run_id] = Curves(arrays["t"], arrays["sensor_force"], t_guide,
                                          deflection)
        return self._curves[run_id]

    def provenance(self) -> str:
        """One line naming the store, the config(s), how many runs are ok and the code
        versions: every figure's caption band and report.md's header carry it."""
        versions = sorted({str(a.get("granchain_version", "?")) for a in self.attrs.values()})
        names = ", ".join(self.completeness.config_names) or "unknown"
        return (f"store {self.store.path.name} · config {names} · "
                f"{self.completeness.ok}/{self.completeness.planned or self.completeness.stored}"
                f" runs ok · runs by granchain {', '.join(versions) or '?'} · "
                f"report by granchain {__version__}")


def load(store_path: str | Path, x: str | None = None, series: str | None = None,
         facet: str | None = None) -> ReportData:
    """Everything a report of the store at ``store_path`` shows (histories read on demand).

    ``x``, ``series``, ``facet``: the keys the per-run figures are drawn over
    (report.axes.make_view; None: striker mass along x, one series per offset, no panels);
    a key the runs do not have is a GranchainError listing those they have.
    """
    store = Store(store_path)
    store.__enter__()  # the shards stay open while the figures read the runs' histories
    attrs, older = newest_numerics(store.run_attrs())
    table = summary_table(store, attrs)
    comp = completeness(table, attrs)
    if older:
        comp.notes.append(older_numerics_note(older))
    if table.attrs["recomputed"]:
        comp.notes.append(recomputed_note(table.attrs["recomputed"]))
    ensemble = ensemble_table(table, attrs)
    # an ensemble's offsets are its groups' nominal ones (a drawn offset takes the colour
    # of the nearest, figures.colour)
    if ensemble is None:
        offsets = set(np.round(table["offset_mm"], 9)) | set(np.round(
            comp.missing["offset_mm"], 9))
    else:
        offsets = set(np.round(ensemble["offset_mm"], 9))
    defaults = SCHEMA["analysis"]
    window, arrival_at = defaults["window"].default, defaults["arrival_at"].default
    for a in attrs.values():  # the analysis settings of the runs (one sweep: all equal)
        if a.get("scene"):
            an = json.loads(a["scene"]).get("analysis", {})
            window, arrival_at = an.get("window", window), an.get("arrival_at", arrival_at)
            break
    view = make_view(table if ensemble is None else ensemble, table.attrs["study_keys"],
                     str(store_path), x, series, facet)
    return ReportData(store, table, attrs, comp, sorted(float(o) for o in offsets),
                      window * 1e3, arrival_at * 1e3, view, ensemble)


# --- one run, chosen by id prefix or by its point in the matrix ---------------------------


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def select_runs(table: pd.DataFrame, offset: float | None = None, mass: float | None = None,
                replica: int | None = 0) -> pd.DataFrame:
    """The rows of a summary table at ``offset`` (m) and striker ``mass`` (kg), each None
    for any, and of replica number ``replica`` (None: any)."""
    keep = np.ones(len(table), dtype=bool)
    if offset is not None:
        keep &= np.array([_close(o * 1e-3, offset) for o in table["offset_mm"]], dtype=bool)
    if mass is not None:
        keep &= np.array([_close(m * 1e-3, mass) for m in table["striker_mass_g"]], dtype=bool)
    if replica is not None:
        keep &= (table["replica"] == replica).to_numpy()
    return table[keep]


def nothing_selected(path, table: pd.DataFrame, offset: float | None, mass: float | None,
                     replica: int | None = 0) -> str:
    """The one line for an --offset and/or --mass (m, kg) at which ``table`` (a summary
    table) holds no run: the point asked for, and what is stored (the striker masses at the
    offset when it has runs, else the offsets; the masses when only a mass was asked)."""
    point = ", ".join(([f"Δ = {offset * 1e3:g} mm"] if offset is not None else [])
                      + ([f"M = {mass * 1e3:g} g"] if mass is not None else []))
    point += f", replica {replica}" if replica else ""
    if offset is not None and mass is not None and replica is not None:
        # the point is stored, not this replica of it: its replicas, not the offsets
        stored = select_runs(table, offset, mass, None)
        if len(stored):
            numbers = ", ".join(str(int(r)) for r in sorted(set(stored["replica"])))
            return (f"{path}: no run at Δ = {offset * 1e3:g} mm, M = {mass * 1e3:g} g, replica "
                    f"{replica}; replicas stored at that point: {numbers}")
    at_offset = select_runs(table, offset, None, replica) if offset is not None else table
    if offset is not None and mass is not None and len(at_offset):
        masses = ", ".join(f"{m:g}" for m in sorted(set(at_offset["striker_mass_g"])))
        held = f"striker masses at Δ = {offset * 1e3:g} mm: {masses} g"
    elif offset is None:
        masses = ", ".join(f"{m:g}" for m in sorted(set(table["striker_mass_g"])))
        held = f"striker masses stored: {masses or 'none'} g"
    else:
        offsets = ", ".join(f"{o:g}" for o in sorted(set(table["offset_mm"])))
        held = f"offsets stored: {offsets or 'none'} mm"
    return f"{path}: no run at {point}; {held}"


def select_run(store: Store, run_id: str | None = None, offset: float | None = None,
               mass: float | None = None, replica: int = 0) -> str:
    """One run of ``store``: by a unique prefix of its id, or by its offset (m) and striker
    mass (kg) among the newest numerics' runs (replica number ``replica``). A StoreError
    listing the candidates when none or several match."""
    if run_id is not None:
        return store.resolve(run_id)
    if offset is None or mass is None:
        raise StoreError(f"{store.path}: give a run id, or both an offset and a striker mass")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the energy ratio plays no part here
        table = summary_table(store)
    hits = select_runs(table, offset, mass, replica)
    point = f"Δ = {offset * 1e3:g} mm, M = {mass * 1e3:g} g" + (
        f", replica {replica}" if replica else "")
    if len(hits) == 1:
        return str(hits["run_id"].iloc[0])
    if len(hits) == 0:
        raise StoreError(nothing_selected(store.path, table, offset, mass, replica))
    listed = "; ".join(f"{r.run_id} ({r.variant or r.status})" for r in hits.itertuples())
    raise StoreError(f"{store.path}: {len(hits)} runs at {point}: {listed}; give the run id "
                     "(a unique prefix is enough)")
