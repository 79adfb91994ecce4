"""Reports from a store: summary.csv and figures (PNG). Works on partial stores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from granchain import analysis
from granchain.store import Store

# The contract columns of summary.csv, in order; extra columns follow.
SUMMARY_COLUMNS = ("run_id", "offset_mm", "striker_mass_g", "model", "status", "peak_force_N",
                   "arrival_ms", "impulse_Ns", "energy_J", "energy_ratio", "max_deflection_mm")


def summary_table(store: Store) -> pd.DataFrame:
    """One row per run in report units, sorted by offset then striker mass."""
    raw = store.summary
    out = pd.DataFrame({
        "run_id": raw["run_id"],
        "offset_mm": raw["offset_m"] * 1e3,
        "striker_mass_g": raw["striker_mass_kg"] * 1e3,
        "model": raw["model"],
        "status": raw["status"],
        "peak_force_N": raw["peak_force_N"],
        "arrival_ms": raw["arrival_s"] * 1e3,
        "impulse_Ns": raw["impulse_Ns"],
        "energy_J": raw["energy_J"],
        "energy_ratio": analysis.energy_ratios(raw, ["match_key"]) if len(raw) else [],
        "max_deflection_mm": raw["max_deflection_m"] * 1e3,
        "energy_error_rel": raw["energy_error_rel"],
        "dt_s": raw["dt_s"],
        "n_steps": raw["n_steps"],
        "wall_time_s": raw["wall_time_s"],
    })
    return out.sort_values(["offset_mm", "striker_mass_g"], kind="stable").reset_index(drop=True)


def write_report(store_path: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write summary.csv and the figures into ``out_dir``; returns what was written."""
    store = Store(store_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(store)
    written = {"summary": out / "summary.csv"}
    table.to_csv(written["summary"], index=False)
    from granchain.tools import figures

    written.update(figures.write_all(store, table, out))
    return written


def ok_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["status"] == "ok"]


def history(store: Store, run_id: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(time, values) of one stored history, on its own time base."""
    run = store.run(run_id)
    base = run.time_bases.get(name) or "t"
    return run.arrays[base], run.arrays[name]
