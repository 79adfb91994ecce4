"""report.md: the completeness account, the runs' warnings, the figures with their
captions, the summary tables (one set per parameter variant).

The top of the report package (data <- figures <- markdown).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from granchain.errors import GranchainError
from granchain.probes import PROBE_TABLE_DIGEST
from granchain.quantities import QUANTITIES, Display, current_probe_table, probe_table_lines
from granchain.report.axes import Key, ordered, ordered_tuples, value_text
from granchain.report.data import ReportData, ok_rows, warnings_count_line
from granchain.report.figures import FIGURES, OPTIONAL_FIGURES
from granchain.report.variants import format_value

# Markdown table of the summary: (column, display), the run's then the quantities'.
MD_COLUMNS: tuple[tuple[str, Display], ...] = (
    ("offset_mm", Display("Δ (mm)", "{:.1f}")),
    ("striker_mass_g", Display("M (g)", "{:g}")),
    ("model", Display("model", "{}")),
    ("status", Display("status", "{}")),
    *((q.column, q.markdown) for q in QUANTITIES if q.markdown is not None),
)


def markdown_table(table: pd.DataFrame, keys: tuple[str, ...] = ()) -> str:
    """The per-run table; ``keys``: study columns shown after Δ and M (SI, as stored), and
    the sample number when the runs are an ensemble's."""
    columns = [*MD_COLUMNS[:2], *((k, Display(k, "{:.6g}")) for k in keys),
               *((("sample", Display("sample", "{:.0f}")),) if (table["sample"] >= 0).any()
                 else ()), *MD_COLUMNS[2:]]
    lines = ["| " + " | ".join(d.header for _, d in columns) + " |",
             "|" + "|".join(":---" if d.is_text else "---:" for _, d in columns) + "|"]
    for row in table[[col for col, _ in columns]].to_dict("records"):
        cells = [d.cell(row[col], "–") for col, d in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_markdown(data: ReportData, drawn: dict[str, Path], skipped: dict[str, str],
                    sensitivity: dict[str, Path] | None = None) -> str:
    comp = data.completeness
    """report.md: completeness, each figure drawn (or why not) with its caption, the
    summary tables."""
    md = [f"# granchain report: {', '.join(comp.config_names) or data.store.path.stem}", "",
          f"Store `{data.store.path}` · written {time.strftime('%Y-%m-%d %H:%M')} · "
          f"{data.provenance()}.", ""]
    md += ["## Completeness", ""]
    md += [f"- {line}" for line in comp.lines()]
    if comp.is_complete:
        md.append("- every planned run is stored and ok.")
    md.append(f"- {warnings_count_line(data.table)}")
    md += [f"- warning: {w}" for w in data.table.attrs.get("warnings", [])]
    md += ["", *warnings_section(data), "## Figures", "", *view_lines(data), ""]
    for name, title, caption in (*FIGURES, *(f for f in OPTIONAL_FIGURES if f[0] in drawn)):
        md.append(f"### {title}")
        md.append("")
        if name in drawn:
            md += [f"![{title}]({drawn[name].name})", "", view_caption(data, caption)]
        else:
            md.append(f"*Not drawn: {skipped.get(name, 'no data')}.*")
        md.append("")
    md += sensitivity_section(sensitivity or {})
    md += ["## Summary", "",
           f"Window: {data.window_ms:g} ms with the arrival at {data.arrival_at_ms:g} ms. "
           "Transmitted energy Ψ̄ in µJ, with the energy ratio Ψ̄/Ψ̄₀ to the matching straight "
           "run in brackets and max |δ| of the guide in mm; – = no ok run. Every column of "
           "every run is in [summary.csv](summary.csv) (docs/report.md explains each).",
           *replica_note(data.table), ""]
    if data.ensemble is not None:
        md += ensemble_section(data)
    axis_keys = tuple(k for k in data.table.attrs.get("axis_keys", ())
                      if len(ordered(data.table[k])) > 1)
    for label in data.variants.order or ("",):  # one set of tables per parameter variant
        rows = data.table[data.table["variant"] == label]
        if label:
            md += [f"### {label}", ""]
        if data.ensemble is None:  # an ensemble's compact table is the one above
            md += study_pivots(data, rows)
        md += ["<details><summary>Every run</summary>", "",
               markdown_table(rows, axis_keys), "", "</details>", ""]
    md += probes_section(data)
    return "\n".join(md)


PROBE_TABLES_SHOWN = 50  # report.md's Force probes: each table reads its run's group


def probes_section(data: ReportData) -> list[str]:
    """## Force probes: each ok run's probe table (config sensors:; docs/model.md, "Force
    probes"), when any run has one; a run whose table cannot be read is named, not shown."""
    ok = data.ok
    with_probes = [r for r in ok.to_dict("records")
                   if PROBE_TABLE_DIGEST in data.attrs.get(r["run_id"], {})]
    if not with_probes:
        return []
    md = ["## Force probes", "",
          "Each run's probes (`sensors:`): peak, its time, arrival, ∫F dt and Ψ̄ of each "
          "probe's own force, the window on its own arrival, Ψ̄ with the Hertz coefficient A "
          "of its own contact (docs/model.md, *Force probes*); the wall row is the run's "
          "sensor_force, as in the summary.", ""]
    if len(with_probes) > PROBE_TABLES_SHOWN:
        md += [f"The first {PROBE_TABLES_SHOWN} of {len(with_probes)} runs with probes, in the "
               "summary's order; `granchain show STORE RUN_ID` prints any run's.", ""]
    for row in with_probes[:PROBE_TABLES_SHOWN]:
        rid = row["run_id"]
        md += [f"### Run `{rid}` (Δ = {row['offset_mm']:g} mm, M = "
               f"{row['striker_mass_g']:g} g{', ' + row['variant'] if row.get('variant') else ''})",
               ""]
        try:
            table = current_probe_table(data.store.run(rid))
        except GranchainError as exc:
            md += [f"*Not shown: {exc}.*", ""]
            continue
        md += [*probe_table_lines(table, markdown=True), ""]
    return md


def study_pivots(data: ReportData, rows: pd.DataFrame) -> list[str]:
    """The compact table of ``rows``, one per combination of the matrix axes' values (each
    under a heading naming them) when the store has axes besides offset and mass."""
    keys = [k for k in data.table.attrs.get("axis_keys", ()) if len(ordered(rows[k])) > 1]
    if not keys:
        return [pivot_table(rows), ""]
    md = []
    for values in ordered_tuples(rows, [Key(k, k, 1.0, "") for k in keys]):
        sub = rows
        for k, v in zip(keys, values, strict=True):
            sub = sub[np.isclose(sub[k].to_numpy(dtype=float), float(v), rtol=1e-12, atol=0)]
        heading = ", ".join(value_text(k, v, rows[k]) for k, v in zip(keys, values,
                                                                     strict=True))
        md += [f"#### {heading}", "", pivot_table(sub), ""]
    return md


def sensitivity_section(written: dict[str, Path]) -> list[str]:
    """## Sensitivity: the Sobol' indices' table and their bar charts, when written."""
    if not written:
        return []
    md = ["## Sensitivity", "",
          "First-order (S1) and total (ST) Sobol' indices of each derived quantity over the "
          "uncertain inputs, with their 95 % confidence intervals, from the store's Saltelli "
          f"design: [{written['sensitivity'].name}]({written['sensitivity'].name}).", ""]
    for name, path in written.items():
        if name != "sensitivity":
            md += [f"![{name}]({path.name})", ""]
    return md


def view_caption(data: ReportData, caption: str) -> str:
    """A figure's caption, its "against striker mass" left out when the view draws it
    against another key (the line above the figures names it)."""
    if data.view.x.key == "striker.mass":
        return caption
    return caption.replace(", against striker mass (log-log).", ".").replace(
        " against striker mass (log-log).", ".")


def view_lines(data: ReportData) -> list[str]:
    """What the per-run figures are drawn over, and where the figures of histories hold the
    study's other keys."""
    view = data.view
    text = (f"The transmitted energy, energy ratio and maximum deflection are drawn against "
            f"{view.x.key}, one line per value of {view.series.key}")
    text += f", one panel per value of {view.facet.key}" if view.facet else ""
    varying = [k.key for k in view.others if len(ordered(data.figure_rows()[k.column])) > 1]
    text += (f"; each line split further by {', '.join(varying)}" if varying else "") + "."
    if data.ensemble is not None:
        text += (" Each point is a scene group's mean over its samples, the error bars its "
                 "standard deviation, the shaded band its 5-95 % range.")
    fixed = data.history_fixed()
    if fixed:
        held = ", ".join(f"sample {v}" if k == "sample" else value_text(k, v, data.ok[k])
                         for k, v in fixed.items())
        text += f" The force profiles, force maps and deflection history show the runs at {held}."
    return [text]


ENSEMBLE_COLUMNS = (("energy_J", "Ψ̄ (µJ)", 1e6, "{:.1f}"),
                    ("energy_ratio", "Ψ̄/Ψ̄₀", 1.0, "{:.3f}"),
                    ("max_deflection_mm", "max \\|δ\\| (mm)", 1.0, "{:.3g}"))


def ensemble_section(data: ReportData) -> list[str]:
    """One row per scene group: each quantity's mean ± sd [5 %, 95 %] over its samples."""
    ens = data.ensemble
    keys = [k for k in data.table.attrs.get("study_keys", ()) if k in ens.columns]
    head = ["Δ (mm)", "M (g)", *keys, "samples", *(h for _, h, _, _ in ENSEMBLE_COLUMNS)]
    md = ["### Ensemble", "",
          "Mean ± standard deviation over each scene group's samples, [5 %, 95 %] "
          "quantiles in brackets; the energy ratio per sample (its straight partner's same "
          "sample), then summarized. Every column is in [ensemble.csv](ensemble.csv).", "",
          "| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for row in ens.to_dict("records"):
        cells = [f"{row['offset_mm']:g}", f"{row['striker_mass_g']:g}",
                 *(format_value(row[k]) for k in keys), f"{int(row['n_samples'])}"]
        for col, _, scale, fmt in ENSEMBLE_COLUMNS:
            mean = row.get(f"{col}_mean", math.nan)
            if not math.isfinite(mean):
                cells.append("–")
                continue
            cells.append(f"{fmt.format(mean * scale)} ± {fmt.format(row[f'{col}_sd'] * scale)} "
                         f"[{fmt.format(row[f'{col}_q05'] * scale)}, "
                         f"{fmt.format(row[f'{col}_q95'] * scale)}]")
        md.append("| " + " | ".join(cells) + " |")
    return [*md, ""]


def warnings_section(data: ReportData) -> list[str]:
    """## Warnings: each warning stored with the runs once (warnings that differ only in
    their numbers as one, the numbers as ranges), with the runs it is on."""
    groups = data.warning_groups()
    if not groups:
        return []
    md = ["## Warnings", "",
          f"{warnings_count_line(data.table)} Each warning once; warnings that differ only "
          "in their numbers are merged, with each number's range over the runs.", ""]
    md += [f"- {g.line()}" for g in groups]
    return [*md, ""]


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


PIVOT_COLUMNS = ("striker_mass_g", "offset_mm", "energy_J", "energy_ratio",
                 "max_deflection_mm", "max_deflection_mm_spread")


def pivot_table(table: pd.DataFrame) -> str:
    """Striker mass down, offset across: 'Ψ̄ [ratio] · max|δ|' per cell (markdown)."""
    ok = ok_rows(table)
    if ok.empty:
        return "*No successful runs.*"
    offsets = sorted(set(table["offset_mm"]))
    lines = ["| M (g) | " + " | ".join(f"Δ = {o:g} mm" for o in offsets) + " |",
             "|---:|" + "---:|" * len(offsets)]
    first: dict[tuple[float, float], dict] = {}  # (mass, offset) -> its first ok run
    for r in ok[list(PIVOT_COLUMNS)].to_dict("records"):
        first.setdefault((r["striker_mass_g"], r["offset_mm"]), r)
    for mass in sorted(set(table["striker_mass_g"])):
        cells = []
        for off in offsets:
            r = first.get((mass, off))
            if r is None:
                cells.append("–")
                continue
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
