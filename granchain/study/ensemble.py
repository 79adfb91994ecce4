"""Ensemble statistics: each derived quantity's mean, sd and 90 % band per study point.

The runs of an ensemble (``sample`` >= 0) that share a study point (every key but the sample
and the drawn keys) are one ensemble; ``ensemble_stats`` gives per point and quantity q the
columns ``<q>_mean``, ``<q>_sd`` (sample standard deviation), ``<q>_q05``, ``<q>_q95`` (the
5 % and 95 % quantiles, linear interpolation) and ``n_samples`` (the point's ok runs). The
energy ratio is a per-sample quantity: curved sample k over its straight partner's sample
k, paired by ``match_key`` (the common random numbers make the partner's draws exactly
those of every key the two share), and only then summarized.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from granchain.analysis import energy_ratios

STATISTICS = ("mean", "sd", "q05", "q95")
BAND = (0.05, 0.95)  # the 90 % band
N_COLUMN = "n_samples"


def per_sample_ratio(table: pd.DataFrame, energy: str = "energy_J",
                     match_on: Sequence[str] = ("match_key",)) -> np.ndarray:
    """Ψ̄ of each run over that of its straight partner, sample by sample: the partner of
    curved sample k is the straight run whose match keys equal its own, sample k of the
    straight scene of its study point (``match_key`` holds the draws of every shared key)."""
    frame = table.rename(columns={energy: "energy_J"}) if energy != "energy_J" else table
    return energy_ratios(frame, list(match_on))


def statistics(values: Sequence[float]) -> dict[str, float]:
    """mean, sd (ddof 1), q05 and q95 of the finite ``values`` (NaN where too few)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return dict.fromkeys(STATISTICS, np.nan)
    q05, q95 = np.quantile(v, BAND)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else np.nan,
            "q05": float(q05), "q95": float(q95)}


def ensemble_stats(table: pd.DataFrame, by: Sequence[str], quantities: Sequence[str],
                   sample: str = "sample", status: str = "status") -> pd.DataFrame:
    """One row per study point (the distinct values of the columns ``by``) of the ensemble
    runs of ``table`` (``sample`` >= 0, ``status`` ok): ``by``, then ``<q>_mean``,
    ``<q>_sd``, ``<q>_q05``, ``<q>_q95`` for each of ``quantities`` and ``n_samples``.

    A quantity is summarized as the table holds it per run: for the energy ratio that is the
    per-sample ratio (``per_sample_ratio``, as the store's and the report's tables compute
    it)."""
    runs = table[(table[sample] >= 0) & (table[status] == "ok")] if len(table) else table
    columns = [*by, *(f"{q}_{s}" for q in quantities for s in STATISTICS), N_COLUMN]
    rows = []
    if len(runs):
        for point, group in runs.groupby(list(by), sort=True, dropna=False):
            point = point if isinstance(point, tuple) else (point,)
            row = dict(zip(by, point, strict=True))
            for q in quantities:
                row |= {f"{q}_{s}": v for s, v in statistics(group[q]).items()}
            row[N_COLUMN] = len(group)
            rows.append(row)
    return pd.DataFrame(rows, columns=columns)


# --- from a summary table or a store ---------------------------------------------------------

# The quantities the report's ensemble table summarizes (summary columns, report units).
REPORT_QUANTITIES = ("peak_force_N", "arrival_ms", "impulse_Ns", "energy_J", "energy_ratio",
                     "max_deflection_mm")


def at_nominal_points(table: pd.DataFrame, nominal: dict[str, tuple[float, float]]
                      ) -> pd.DataFrame:
    """``table`` with the offset_mm and striker_mass_g of the runs in ``nominal`` (run_id
    -> nominal offset mm, mass g) set to their nominal values."""
    at = [nominal.get(rid) for rid in table["run_id"]]
    return table.assign(
        offset_mm=[n[0] if n else o for n, o in zip(at, table["offset_mm"], strict=True)],
        striker_mass_g=[n[1] if n else m for n, m in zip(at, table["striker_mass_g"],
                                                         strict=True)])


