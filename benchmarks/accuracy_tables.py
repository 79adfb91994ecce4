"""Markdown tables of `granchain converge` CSVs, as quoted in docs/accuracy.md.

    .venv/bin/granchain converge configs/paper.yaml --only 0 --only 12 --only 39 --only 51 \
        -o reports/paper/converge
    .venv/bin/python benchmarks/accuracy_tables.py reports/paper/converge/converge.csv

Several CSVs may be given: a later one replaces the (scene, axis) rows of an earlier one.
"""

from __future__ import annotations

import sys

import pandas as pd


def fmt(x: float) -> str:
    return "–" if pd.isna(x) else f"{x:.1e}"


def tables(*csvs: str) -> str:
    t = pd.DataFrame()
    for csv in csvs:
        new = pd.read_csv(csv)
        keys = ["run_id", "ref_group"]
        if not t.empty:
            drop = t.set_index(keys).index.isin(new.set_index(keys).index)
            t = t[~drop]
        t = pd.concat([t, new], ignore_index=True)
    out = []
    for (offset, mass), g in t.groupby(["offset_mm", "striker_mass_g"]):
        out += [f"\n### Δ = {offset:g} mm, M = {mass:g} g\n",
                "| axis | setting | wall (s) | steps | peak force | Ψ̄ | ∫F dt | max \\|δ\\| "
                "| energy balance |",
                "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
        failed = g[g["status"] != "ok"]
        for _, r in g[g["status"] == "ok"].iterrows():
            name = r.setting + (" **(default)**" if r.default else "") + (
                " *(reference)*" if r.reference else "")
            out.append(f"| {r.axis} | {name} | {r.wall_time_s:.3g} | {int(r.n_steps)} | "
                       f"{fmt(r.err_peak_force_N)} | {fmt(r.err_energy_J)} | "
                       f"{fmt(r.err_impulse_Ns)} | {fmt(r.err_max_deflection_m)} | "
                       f"{fmt(r.energy_error_rel)} |")
        for (axis, error), f in failed.groupby(["axis", "error"]):
            out.append(f"| {axis} | {', '.join(f.setting)} | failed: {error} | | | | | | |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(tables(*sys.argv[1:]))
