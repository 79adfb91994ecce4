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

from granchain.output_files import named, replaced_folder
from granchain.report.data import ReportData, load, summary_table, warnings_count_line
from granchain.report.figures import write_all
from granchain.report.markdown import render_markdown

__all__ = ["ReportData", "load", "summary_table", "write_report"]


def write_sobol(data: ReportData, out: Path) -> dict[str, Path]:
    """The Sobol' indices of a store with a Saltelli design (a stored config with a
    ``sensitivity:`` section): sensitivity.csv and a bar chart per quantity
    (granchain.report.sensitivity); nothing for any other store."""
    from granchain.report.sensitivity import store_indices
    from granchain.study.sensitivity import saltelli_configs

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
    # built in a temporary folder that becomes ``out`` whole: a full disk or Ctrl-C leaves
    # the earlier report (or none), never a part of this one
    with replaced_folder(out, stale=report_file) as stage:
        written = {"summary": stage / "summary.csv"}
        with named(written["summary"]):
            data.table.to_csv(written["summary"], index=False)
        if data.ensemble is not None:
            written["ensemble"] = stage / "ensemble.csv"
            with named(written["ensemble"]):
                data.ensemble.to_csv(written["ensemble"], index=False)
        drawn, skipped = write_all(data, stage)
        written.update(drawn)
        indices = write_sobol(data, stage)  # (the name "sensitivity" is the submodule)
        written.update(indices)
        written["report"] = stage / "report.md"
        text = render_markdown(data, drawn, skipped, indices)  # names files, not folders
        with named(written["report"]):
            written["report"].write_text(text, encoding="utf-8")
    return {name: out / path.name for name, path in written.items()}


def report_file(name: str) -> bool:
    """A file a report writes (so an earlier report's that this one did not write again is
    removed): its tables, report.md, its figures and Sobol' charts."""
    from granchain.report.figures import FUNCTIONS
    from granchain.report.sensitivity import CSV_NAME

    return name in {"summary.csv", "ensemble.csv", "report.md", CSV_NAME} or \
        name in {f"{figure}.png" for figure in FUNCTIONS} or \
        (name.startswith("sensitivity_") and name.endswith(".png"))
