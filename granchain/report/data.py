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
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granchain import __version__
from granchain.config import SCHEMA, build_config
from granchain.quantities import (
    ANALYSIS_VERSION,
    PER_RUN,
    QUANTITIES,
    analysis_version,
    rederive,
)
from granchain.store import SUMMARY_FIELDS, Store, summary_frame

# Columns of the run around the quantities' (granchain.quantities declares those).
RUN_COLUMNS = ("run_id", "offset_mm", "striker_mass_g", "model", "status")
RUN_TAIL_COLUMNS = ("dt_s", "n_steps", "wall_time_s", "match_key", "error", "replica",
                    "replica_of")
# The contract columns of summary.csv, in order; extra columns follow.
SUMMARY_COLUMNS = (*RUN_COLUMNS, *(q.column for q in QUANTITIES if q.contract))
EXTRA_COLUMNS = (*(q.column for q in QUANTITIES if not q.contract), *RUN_TAIL_COLUMNS)
TEXT_COLUMNS = ("run_id", "model", "status", "match_key", "error", "replica_of")
INT_COLUMNS = ("n_steps", "replica")
# Quantities whose spread over a scene's replicas is reported as <column>_spread.
SPREAD_COLUMNS = tuple(q.column for q in QUANTITIES if q.spread)
# What summary_table reads of each run: the /summary fields, the other per-run quantities,
# and the error of a failed run.
_READ_FIELDS = (*SUMMARY_FIELDS,
                *((q.name, "f8") for q in PER_RUN if (q.name, "f8") not in SUMMARY_FIELDS),
                ("error", "S"))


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
    """One row per run of the newest numerics version in report units, sorted by offset
    then striker mass; derived values of another analysis version are recomputed
    (``current_analysis``; the table's ``attrs["recomputed"]`` says how many).

    Columns: SUMMARY_COLUMNS (the contract, in order), then EXTRA_COLUMNS.
    """
    attrs = newest_numerics(store.run_attrs() if attrs is None else attrs)[0]
    attrs, recomputed = current_analysis(store, attrs)
    raw = summary_frame(attrs, _READ_FIELDS)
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
    out = out.sort_values(["replica", "offset_mm", "striker_mass_g"],
                          kind="stable").reset_index(drop=True)
    out.attrs["recomputed"] = recomputed
    # Kept with the table so the report can print them; re-raised for library callers.
    out.attrs["warnings"] = [str(w.message) for w in caught]
    for message in out.attrs["warnings"]:
        warnings.warn(message, stacklevel=2)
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
    by_id = ok.set_index("run_id")
    out["replicas_ok"] = 0
    for col in SPREAD_COLUMNS:
        out[f"{col}_spread"] = math.nan
    for base, ids in members.items():
        if len(ids) < 2:
            continue
        row = out.index[out["run_id"] == base]
        out.loc[row, "replicas_ok"] = len(ids) - 1
        for col in SPREAD_COLUMNS:
            values = by_id.loc[ids, col].to_numpy(dtype=float)
            if np.isfinite(values).all():
                out.loc[row, f"{col}_spread"] = float(np.std(values, ddof=1))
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
    failed: pd.DataFrame  # run_id, offset_mm, striker_mass_g, error
    missing: pd.DataFrame  # run_id, offset_mm, striker_mass_g: planned, not stored
    notes: list[str] = field(default_factory=list)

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
        if not self.missing.empty:
            for offset, rows in self.missing.groupby("offset_mm"):
                masses = ", ".join(f"{m:g}" for m in sorted(rows["striker_mass_g"]))
                out.append(f"missing at Δ = {offset:g} mm: M = {masses} g")
        # one line per distinct error, so a sweep-wide failure does not fill the page
        errors = self.failed.assign(message=[one_line(e) for e in self.failed["error"]])
        for message, rows in errors.groupby("message", sort=False):
            if len(rows) == 1:
                row = rows.iloc[0]
                where = (f"{row['run_id']} (Δ = {row['offset_mm']:g} mm, "
                         f"M = {row['striker_mass_g']:g} g)")
            else:
                where = f"{len(rows)} runs (" + "; ".join(
                    f"Δ = {off:g} mm: M = " + ", ".join(f"{m:g}" for m in
                                                       sorted(g["striker_mass_g"])) + " g"
                    for off, g in rows.groupby("offset_mm")) + ")"
            out.append(f"failed {where}: {message}")
        out.extend(self.notes)
        return out


def one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split()) or "(no error message stored)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _point(offset_mm: float, mass_g: float) -> tuple[float, float]:
    return round(float(offset_mm), 6), round(float(mass_g), 6)


def completeness(table: pd.DataFrame, attrs: dict[str, dict]) -> Completeness:
    configs = sorted({a["config"] for a in attrs.values() if a.get("config")})
    names, planned, notes = [], {}, []
    for text in configs:
        try:
            raw = json.loads(text)
            cfg = build_config(raw, "<stored config>")
        except Exception as exc:  # noqa: BLE001 - an old or foreign config must not stop a report
            notes.append(f"a stored config could not be expanded ({type(exc).__name__}: {exc})")
            continue
        names.append(cfg.name)
        for scene in cfg.scenes:
            planned[scene.run_id] = (scene.offset * 1e3, scene.striker.mass * 1e3)
    stored = set(table["run_id"])
    unmatched = [rid for rid in planned if rid not in stored]
    extra = stored - set(planned)
    # A store written by another granchain version may hash the same scenes differently:
    # fall back to (offset, mass) for those, and say so.
    by_point = {}
    for rid in extra:
        row = table[table["run_id"] == rid].iloc[0]
        by_point.setdefault(_point(row["offset_mm"], row["striker_mass_g"]), rid)
    matched_loosely = 0
    missing_rows = []
    for rid in unmatched:
        off, m = planned[rid]
        hit = by_point.pop(_point(off, m), None)
        if hit is None:
            missing_rows.append((rid, off, m))
        else:
            matched_loosely += 1
            extra.discard(hit)
    if matched_loosely:
        notes.append(f"{matched_loosely} stored run(s) match the planned matrix by offset and "
                     "mass only: their scene differs from what this granchain expands from the "
                     "stored config (written by another version?)")
    missing = pd.DataFrame(missing_rows, columns=["run_id", "offset_mm", "striker_mass_g"])
    failed = table.loc[table["status"] != "ok", ["run_id", "offset_mm", "striker_mass_g",
                                                  "error"]].reset_index(drop=True)
    if planned and extra:
        notes.append(f"{len(extra)} stored run(s) are not in any stored config's matrix")
    return Completeness(
        config_names=sorted(set(names)), planned=len(planned) if planned else None,
        stored=len(table), ok=int((table["status"] == "ok").sum()), failed=failed,
        missing=missing.sort_values(["offset_mm", "striker_mass_g"]).reset_index(drop=True),
        notes=notes)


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
    _curves: dict[str, Curves] = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> pd.DataFrame:
        return ok_rows(self.table)

    def curves(self, run_id: str) -> Curves:
        """Sensor force and guide deflection of one run (read once, then cached)."""
        if run_id not in self._curves:
            run = self.store.run(run_id)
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


def load(store_path: str | Path) -> ReportData:
    """Everything a report of the store at ``store_path`` shows (histories read on demand)."""
    store = Store(store_path)
    attrs, older = newest_numerics(store.run_attrs())
    table = summary_table(store, attrs)
    comp = completeness(table, attrs)
    if older:
        comp.notes.append(older_numerics_note(older))
    if table.attrs["recomputed"]:
        comp.notes.append(recomputed_note(table.attrs["recomputed"]))
    offsets = set(np.round(table["offset_mm"], 9))
    offsets |= set(np.round(comp.missing["offset_mm"], 9))
    defaults = SCHEMA["analysis"]
    window, arrival_at = defaults["window"].default, defaults["arrival_at"].default
    for a in attrs.values():  # the analysis settings of the runs (one sweep: all equal)
        if a.get("scene"):
            an = json.loads(a["scene"]).get("analysis", {})
            window, arrival_at = an.get("window", window), an.get("arrival_at", arrival_at)
            break
    return ReportData(store, table, attrs, comp, sorted(float(o) for o in offsets),
                      window * 1e3, arrival_at * 1e3)
