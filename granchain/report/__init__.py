"""Reports from a store: summary.csv, PNG figures and report.md. Works on partial stores.

Three modules, each depending only on the ones before it:

* ``data``: the summary table (summary.csv), completeness, the curves (``ReportData``);
* ``figures``: the PNG figures and their captions, from ``ReportData``;
* ``markdown``: report.md, from ``ReportData`` and the figures drawn.

``export`` writes one run's histories as CSV (``granchain export``).
docs/report.md describes each column and figure.
"""

from __future__ import annotations

from pathlib import Path

from granchain.report.data import ReportData, load, summary_table, warnings_count_line
from granchain.report.figures import write_all
from granchain.report.markdown import render_markdown

__all__ = ["ReportData", "load", "summary_table", "write_report"]


def write_sobol(data: ReportData, out: Path) -> dict[str, Path]:
    """The Sobol' indices of a store with a Saltelli design (a stored config with a
    ``sensitivity:`` section): sensitivity.csv and a bar chart per quantity
    (granchain.report.sensitivity); nothing for any other store."""
    from granchain.study.sensitivity import saltelli_configs, store_indices

    if not saltelli_configs(data.attrs):
        return {}
    from granchain.report.sensitivity import write_sensitivity

    written = write_sensitivity(store_indices(data.store), out)
    return {("sensitivity" if name == "table" else f"sensitivity_{name}"): path
            for name, path in written.items()}


def write_report(store_path: str | Path, out_dir: str | Path,
                 notes: list[str] | None = None, x: str | None = None,
                 series: str | None = None, facet: str | None = None) -> dict[str, Path]:
    """Write summary.csv, the figures and report.md into ``out_dir``; returns what was written.

    ``x``, ``series``, ``facet``: the keys the transmitted energy, energy ratio and maximum
    deflection figures are drawn over (``load``; default: against striker mass, one series
    per offset). An ensemble store also gets ensemble.csv, its statistics per scene group.
    Figures that cannot be drawn are left out (report.md says why). ``notes``, when given,
    gets the lines a terminal should show too: the parameter variants' note and how many
    runs carry warnings.
    """
    data = load(store_path, x, series, facet)
    if notes is not None:
        notes.extend(line for line in (data.variants.note(),
                                       warnings_count_line(data.table)) if line)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {"summary": out / "summary.csv"}
    data.table.to_csv(written["summary"], index=False)
    if data.ensemble is not None:
        written["ensemble"] = out / "ensemble.csv"
        data.ensemble.to_csv(written["ensemble"], index=False)
    drawn, skipped = write_all(data, out)
    written.update(drawn)
    indices = write_sobol(data, out)  # (the name "sensitivity" is the submodule)
    written.update(indices)
    written["report"] = out / "report.md"
    written["report"].write_text(render_markdown(data, drawn, skipped, indices), encoding="utf-8")
    return written
