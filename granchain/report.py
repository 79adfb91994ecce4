"""Reports from a store: summary.csv, PNG figures and report.md. Works on partial stores.

Every number comes from the store (the derived values quantities.derive stored with each
run); nothing is recomputed here except the energy ratio, which needs two runs
(analysis.energy_ratios), and the derived values of runs stored by another analysis
version (``current_analysis``). docs/report.md describes each column and figure.

A store may be partial (a sweep still running, or stopped) or hold failed runs: the report
expands the run matrix of every config stored with the runs (the ``config`` attribute is
the raw YAML mapping as JSON) and lists what is planned but not stored, and which runs
failed with their errors. Figures that cannot be drawn are skipped with the reason.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granchain import __version__
from granchain.config import SCHEMA
from granchain.quantities import (
    ANALYSIS_VERSION,
    PER_RUN,
    QUANTITIES,
    Display,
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

# Time bases: histories without a ``time_base`` attribute are on "t".
DEFAULT_BASE = "t"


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
        errors = self.failed.assign(message=[_one_line(e) for e in self.failed["error"]])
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


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split()) or "(no error message stored)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _point(offset_mm: float, mass_g: float) -> tuple[float, float]:
    return round(float(offset_mm), 6), round(float(mass_g), 6)


def completeness(table: pd.DataFrame, attrs: dict[str, dict]) -> Completeness:
    from granchain.config import build_config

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
                base = run.time_bases.get("guide_deflection") or DEFAULT_BASE
                t_guide, deflection = arrays[base], arrays["guide_deflection"]
            self._curves[run_id] = Curves(arrays["t"], arrays["sensor_force"], t_guide,
                                          deflection)
        return self._curves[run_id]

    def caption(self) -> str:
        """One line naming the store, the config(s) and the code versions."""
        versions = sorted({str(a.get("granchain_version", "?")) for a in self.attrs.values()})
        names = ", ".join(self.completeness.config_names) or "unknown"
        return (f"store {self.store.path.name} · config {names} · "
                f"{self.completeness.ok}/{self.completeness.planned or self.completeness.stored}"
                f" runs ok · runs by granchain {', '.join(versions) or '?'} · "
                f"report by granchain {__version__}")


def load(store_path: str | Path) -> ReportData:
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


# --- writing --------------------------------------------------------------------------------


def write_report(store_path: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write summary.csv, the figures and report.md into ``out_dir``; returns what was written.

    Figures that cannot be drawn are left out (report.md says why).
    """
    data = load(store_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {"summary": out / "summary.csv"}
    data.table.to_csv(written["summary"], index=False)
    from granchain.tools import figures

    drawn, skipped = figures.write_all(data, out)
    written.update(drawn)
    written["report"] = out / "report.md"
    written["report"].write_text(render_markdown(data, drawn, skipped), encoding="utf-8")
    return written


# Markdown table of the summary: (column, display), the run's then the quantities'.
MD_COLUMNS: tuple[tuple[str, Display], ...] = (
    ("offset_mm", Display("Δ (mm)", "{:.1f}")),
    ("striker_mass_g", Display("M (g)", "{:g}")),
    ("model", Display("model", "{}")),
    ("status", Display("status", "{}")),
    *((q.column, q.markdown) for q in QUANTITIES if q.markdown is not None),
)


def _cell(value, display: Display, missing: str) -> str:
    """A table cell: text as it is, a number scaled and formatted ('missing' for NaN)."""
    if display.fmt == "{}":
        return display.fmt.format(value)
    value = float(value) * display.scale
    return missing if not math.isfinite(value) else display.fmt.format(value)


def markdown_table(table: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(d.header for _, d in MD_COLUMNS) + " |",
             "|" + "|".join("---:" if d.fmt != "{}" else ":---" for _, d in MD_COLUMNS) + "|"]
    for _, row in table.iterrows():
        cells = [_cell(row[col], d, "–") for col, d in MD_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_markdown(data: ReportData, drawn: dict[str, Path], skipped: dict[str, str]) -> str:
    from granchain.tools.figures import FIGURES

    comp = data.completeness
    md = [f"# granchain report: {', '.join(comp.config_names) or data.store.path.stem}", "",
          f"Store `{data.store.path}` · written {time.strftime('%Y-%m-%d %H:%M')} · "
          f"{data.caption()}.", ""]
    md += ["## Completeness", ""]
    md += [f"- {line}" for line in comp.lines()]
    if comp.is_complete:
        md.append("- every planned run is stored and ok.")
    md += [f"- warning: {w}" for w in data.table.attrs.get("warnings", [])]
    md += ["", "## Figures", ""]
    for name, title, caption in FIGURES:
        md.append(f"### {title}")
        md.append("")
        if name in drawn:
            md += [f"![{title}]({drawn[name].name})", "", caption]
        else:
            md.append(f"*Not drawn: {skipped.get(name, 'no data')}.*")
        md.append("")
    md += ["## Summary", "",
           f"Window: {data.window_ms:g} ms with the arrival at {data.arrival_at_ms:g} ms. "
           "Transmitted energy Ψ̄ in µJ, with the energy ratio Ψ̄/Ψ̄₀ to the matching straight "
           "run in brackets and max |δ| of the guide in mm; – = no ok run. Every column of "
           "every run is in [summary.csv](summary.csv) (docs/report.md explains each).",
           *replica_note(data.table), "",
           pivot_table(data.table), "",
           "<details><summary>Every run</summary>", "", markdown_table(data.table), "",
           "</details>", ""]
    return "\n".join(md)


def replica_note(table: pd.DataFrame) -> list[str]:
    """What the ± in the summary means, when the store holds replicas."""
    base = table[table["replica"] == 0]
    if base.empty or not np.isfinite(base["max_deflection_mm_spread"]).any():
        return []
    counts = base.loc[np.isfinite(base["max_deflection_mm_spread"]), "replicas_ok"]
    many = (f"{counts.min()}" if counts.min() == counts.max()
            else f"{counts.min()} to {counts.max()}")
    return [f"± is the sample standard deviation of max |δ| over each scene and its {many} ok "
            "replicas (impact speed perturbed by k times analysis.replica_perturbation): the "
            "quantity's intrinsic spread, which no refinement of dt or mesh removes "
            "(docs/accuracy.md)."]


def pivot_table(table: pd.DataFrame) -> str:
    """Striker mass down, offset across: 'Ψ̄ [ratio] · max|δ|' per cell (markdown)."""
    ok = ok_rows(table)
    if ok.empty:
        return "*No successful runs.*"
    offsets = sorted(set(table["offset_mm"]))
    lines = ["| M (g) | " + " | ".join(f"Δ = {o:g} mm" for o in offsets) + " |",
             "|---:|" + "---:|" * len(offsets)]
    for mass in sorted(set(table["striker_mass_g"])):
        cells = []
        for off in offsets:
            hit = ok[(ok["striker_mass_g"] == mass) & (ok["offset_mm"] == off)]
            if hit.empty:
                cells.append("–")
                continue
            r = hit.iloc[0]
            cell = f"{r['energy_J'] * 1e6:.1f}"
            if off > 0 and math.isfinite(r["energy_ratio"]):
                cell += f" [{r['energy_ratio']:.2f}]"
            if off > 0 and math.isfinite(r["max_deflection_mm"]):
                cell += f" · {r['max_deflection_mm']:.3g}"
                if math.isfinite(r["max_deflection_mm_spread"]):
                    cell += f" ± {r['max_deflection_mm_spread']:.2g}"
                cell += " mm"
            cells.append(cell)
        lines.append(f"| {mass:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --- terminal table (granchain show) --------------------------------------------------------

# (column, display) of the terminal summary: the run's, the quantities', the wall time.
SHOW_COLUMNS: tuple[tuple[str, Display], ...] = (
    ("run_id", Display("run_id", "{}")),
    ("offset_mm", Display("Δ mm", "{:.1f}")),
    ("striker_mass_g", Display("M g", "{:g}")),
    ("model", Display("model", "{}")),
    ("status", Display("status", "{}")),
    *((q.column, q.show) for q in QUANTITIES if q.show is not None),
    ("wall_time_s", Display("wall s", "{:.2f}")),
)


def format_summary(table: pd.DataFrame) -> str:
    """The summary as an aligned plain-text table (NaN shown as '-')."""
    header = [d.header for _, d in SHOW_COLUMNS]
    rows = [[_cell(r[col], d, "-") for col, d in SHOW_COLUMNS] for _, r in table.iterrows()]
    widths = [max(len(h), *(len(c[i]) for c in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    text = ["  ".join(h.rjust(w) if i > 0 else h.ljust(w)
                      for i, (h, w) in enumerate(zip(header, widths, strict=True)))]
    text += ["  ".join(c.rjust(w) if i > 0 else c.ljust(w)
                       for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
             for cells in rows]
    return "\n".join(text)


# --- CSV export of one run's histories -----------------------------------------------------


def export_csv(store_path: str | Path, run_id: str, path: str | Path) -> list[Path]:
    """Write one run's time histories as CSV; returns the files written.

    ``path`` gets the histories sampled on ``t`` (the fast base: sensor and striker force,
    energies ...): a column ``t [s]``, then one column per history, headed ``name [unit]``;
    a 2-D history (e.g. contact_forces, one column per contact) gives ``name[j] [unit]``.
    A history on another time base (the guide's slower ``t_guide``) goes, with its base, to
    a second file beside it, ``<stem>.<base>.csv``: no interpolation, so every exported value
    is a stored sample. Values are written with 17 significant digits (exact round trip).
    """
    run = Store(store_path).run(run_id)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if DEFAULT_BASE not in run.arrays:
        why = f" (status {run.status}: {_one_line(run.attrs.get('error', ''))})" \
            if run.status != "ok" else ""
        raise _export_error(store_path, run_id, "stores no time histories" + why)
    time_sets = {DEFAULT_BASE} | {b for b in run.time_bases.values() if b}
    bases: dict[str, list[str]] = {}
    for name in run.arrays:
        if name not in time_sets:
            bases.setdefault(run.time_bases.get(name) or DEFAULT_BASE, []).append(name)
    written = []
    first = ("sensor_force", "striker_force")
    for base in [DEFAULT_BASE, *sorted(b for b in bases if b != DEFAULT_BASE)]:
        if base not in run.arrays:
            continue
        t = run.arrays[base]
        columns = {f"{base} [{run.units.get(base) or 's'}]": t}
        names = sorted(bases.get(base, []), key=lambda n: (first.index(n) if n in first
                                                            else len(first), n))
        for name in names:
            arr = np.asarray(run.arrays[name])
            if arr.shape[:1] != t.shape:
                continue  # not a history on this base (e.g. a stored constant)
            unit = run.units.get(name, "")
            if arr.ndim == 1:
                columns[f"{name} [{unit}]"] = arr
            else:
                flat = arr.reshape(len(t), -1)
                for j in range(flat.shape[1]):
                    columns[f"{name}[{j}] [{unit}]"] = flat[:, j]
        target = path if base == DEFAULT_BASE else path.with_name(f"{path.stem}.{base}.csv")
        pd.DataFrame(columns).to_csv(target, index=False, float_format="%.17g")
        written.append(target)
    return written


def _export_error(store_path, run_id: str, what: str):
    from granchain.errors import GranchainError

    return GranchainError(f"{store_path}: run {run_id} {what}")
