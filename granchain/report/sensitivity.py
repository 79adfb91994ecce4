"""The Sobol' indices of a store's Saltelli design: a table and one bar chart per quantity.

``write_sensitivity(indices, out)`` writes ``sensitivity.csv`` (per study point, quantity
and uncertain input: S1, S1_conf, ST, ST_conf, the 95 % confidence half-widths, with N, D
and the runs used) and ``sensitivity_<quantity>.png``: first-order and total indices per
input as bars with their confidence intervals, one panel per study point.
``python -m granchain.report.sensitivity STORE OUT`` computes the indices of a store
(``store_indices``) and writes them (``make sobol``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granchain.config import build_config
from granchain.output_files import named
from granchain.report.figures import DPI, STYLE, WIDTH, pyplot
from granchain.study import uncertainty
from granchain.study.sensitivity import (
    CONFIDENCE,
    INDEX_COLUMNS,
    QUANTITIES,
    parse_sensitivity,
    saltelli_configs,
    sobol_indices,
)

CSV_NAME = "sensitivity.csv"
# quantity -> what the chart calls it
LABELS = {"energy_ratio": "energy ratio Ψ̄(Δ)/Ψ̄(0)",
          "max_deflection_m": "maximum guide deflection max |δ|",
          "energy_J": "transmitted energy Ψ̄", "peak_force_N": "peak sensor force"}
PANEL_HEIGHT = 2.4  # in
# indices lie in [0, 1]; an estimate (or an interval) outside this range is cut by the axes
Y_RANGE = (-0.25, 1.25)
S1_COLOUR, ST_COLOUR = "#4c72b0", "#dd8452"


def store_indices(store: Any) -> pd.DataFrame:
    """The Sobol' indices of every study point of every stored Saltelli config: one row per
    point, quantity and input (``indices_columns``), from the store's summary (the energy
    ratio per sample, over the straight partner's same sample). A run not (yet) stored
    counts as missing: its base sample is left out (``sobol_indices``)."""
    summary = store.summary.set_index("run_id")
    frames = []
    for raw in saltelli_configs(store.run_attrs()):
        config = build_config(raw, "<stored config>")
        sens = parse_sensitivity(raw["sensitivity"])
        uq = config.study.uncertainty  # as the sweep read it (a per_bead input's columns)
        rows = sens.rows(uq.dimensions)
        scenes = [s for s in config.scenes if s.sample >= 0]
        n_points = len(scenes) // rows
        for i in range(n_points):
            members = scenes[i::n_points]  # sample-major: point i's samples 0 ... rows - 1
            first = members[0]
            offset, mass = uncertainty.nominal_point(raw, config, i)
            for quantity, curved_only in QUANTITIES:
                if curved_only and offset == 0:
                    continue
                if quantity not in summary.columns:
                    continue
                y = summary[quantity].reindex([s.run_id for s in members]).to_numpy(float)
                ok = summary["status"].reindex([s.run_id for s in members]) == "ok"
                y = np.where(ok.to_numpy(), y, np.nan)
                table = sobol_indices(uq.keys, y, sens, seed=uq.seed).reset_index()
                finite = y[np.isfinite(y)]
                table.insert(0, "quantity", quantity)
                table.insert(0, "striker_mass_g", 1e3 * mass)
                table.insert(0, "offset_mm", 1e3 * offset)
                for j, (key, value) in enumerate(first.axes):
                    table.insert(2 + j, key, value)
                table["N"] = table.attrs["N"]
                table["D"] = table.attrs["D"]
                table["runs"] = table.attrs["runs"]
                table["mean"] = float(finite.mean()) if finite.size else np.nan
                table["sd"] = float(finite.std(ddof=1)) if finite.size > 1 else np.nan
                frames.append(table)
    if not frames:
        return pd.DataFrame(columns=["offset_mm", "striker_mass_g", "quantity", "input",
                                     *INDEX_COLUMNS, "N", "D", "runs", "mean", "sd"])
    return pd.concat(frames, ignore_index=True)


def _point_label(row: pd.Series) -> str:
    where = "straight (Δ = 0)" if row["offset_mm"] == 0 else f"Δ = {row['offset_mm']:.4g} mm"
    return f"{where}, M = {row['striker_mass_g']:.4g} g"


def write_sensitivity(indices: pd.DataFrame, out: Path | str) -> dict[str, Path]:
    """The table and one chart per quantity of ``indices`` (store_indices' columns) under
    ``out``; returns {name: path} of what was written (nothing but the table when empty)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = {"table": out / CSV_NAME}
    with named(written["table"]):
        indices.to_csv(written["table"], index=False, float_format="%.6g")
    plt = pyplot()
    for quantity, rows in indices.groupby("quantity", sort=False):
        points = list(dict.fromkeys(_point_label(r) for _, r in rows.iterrows()))
        with plt.rc_context(STYLE):
            fig, axes = plt.subplots(len(points), 1, figsize=(WIDTH, PANEL_HEIGHT * len(points)),
                                     layout="constrained", squeeze=False, sharey=True)
            for ax, label in zip(axes[:, 0], points, strict=True):
                panel = rows[[_point_label(r) == label for _, r in rows.iterrows()]]
                _bars(ax, panel)
                first = panel.iloc[0]
                ax.set_title(f"{label}: N = {int(first['N'])}, D = {int(first['D'])}, "
                             f"{int(first['runs'])} runs; sd/mean = "
                             f"{first['sd'] / abs(first['mean']):.2%}", loc="left")
            handles, labels = axes[0, 0].get_legend_handles_labels()
            fig.legend(handles, labels, loc="outside upper right", ncols=2)
            fig.suptitle(f"Sobol' indices of the {LABELS.get(quantity, quantity)}\n"
                         f"error bars: {CONFIDENCE:.0%} confidence intervals (bootstrap); "
                         f"axes cut at {Y_RANGE[0]:g} and {Y_RANGE[1]:g}", x=0.02, ha="left",
                         fontsize=STYLE["axes.titlesize"])
            path = out / f"sensitivity_{quantity}.png"
            try:
                with named(path):
                    fig.savefig(path, dpi=DPI)
            finally:
                plt.close(fig)
        written[str(quantity)] = path
    return written


def _bars(ax, panel: pd.DataFrame) -> None:
    x = np.arange(len(panel))
    width = 0.38
    for shift, name, colour in ((-0.5, "S1", S1_COLOUR), (0.5, "ST", ST_COLOUR)):
        ax.bar(x + shift * width, panel[name], width, yerr=panel[f"{name}_conf"],
               color=colour, capsize=2, error_kw={"linewidth": 0.7},
               label="first order S1" if name == "S1" else "total ST")
    ax.set_xticks(x, list(panel["input"]), fontsize=6, rotation=20, ha="right",
                  rotation_mode="anchor")
    ax.set_ylabel("Sobol' index (1)")
    ax.set_ylim(*Y_RANGE)
    ax.axhline(0.0, color="0.3", linewidth=0.6)


def main(argv: list[str]) -> int:
    """``python -m granchain.report.sensitivity STORE OUT``: the indices of STORE into OUT."""
    if len(argv) != 2:
        print("usage: python -m granchain.report.sensitivity STORE OUT", file=sys.stderr)
        return 2
    from granchain.errors import GranchainError
    from granchain.store import Store

    try:
        indices = store_indices(Store(argv[0]))
    except GranchainError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from granchain.output_files import replaced_folder

    with replaced_folder(argv[1]) as stage:  # whole or not at all, as a report
        written = write_sensitivity(indices, stage)
    for name, path in written.items():
        print(f"{name}: {Path(argv[1]) / path.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
