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

from collections.abc import Collection, Sequence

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


def ensemble_table(table: pd.DataFrame, attrs: dict[str, dict],
                   quantities: Sequence[str] = REPORT_QUANTITIES,
                   run_ids: Collection[str] | None = None) -> pd.DataFrame | None:
    """The ensemble statistics of a summary table (report.data.summary_table: report units,
    a ``variant`` column, ``attrs`` study_keys and variants) whose runs are samples of an
    ``uncertainty:`` (or ``sensitivity:``) section (``sample`` >= 0): one row per study point
    and variant (its nominal offset and striker mass, its matrix axes and variant keys, its
    variant), variant by variant, with each of ``quantities``' mean, sd, q05 and q95 over
    the group's ok samples (replica 0) and n_samples; None for a table without samples.
    ``run_ids``: only those runs (None: every sample). ``attrs``: the runs' stored
    attributes, whose configs give each sample's nominal point (a drawn offset or mass is
    grouped at the value it was drawn about). The energy ratio is the table's: each sample
    over its straight partner's same sample (``match_key``)."""
    from granchain.study.uncertainty import nominal_points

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
    from granchain.study.uncertainty import stored_configs

    return [raw for raw in stored_configs(attrs)
            if "uncertainty" in raw and "sensitivity" not in raw]


def ensemble_run_ids(attrs) -> set[str]:
    """The run ids of the samples (replica 0) of ``attrs``' uncertainty configs
    (``ensemble_configs``), each config expanded again: the same seed, the same run ids."""
    from granchain.config import build_config

    ids = set()
    for raw in ensemble_configs(attrs):
        config = build_config(raw, "<stored config>")
        points = config.study.points  # replicas (analysis.replicas) follow them: not samples
        ids |= {s.run_id for s in config.scenes[:len(points)] if s.sample >= 0}
    return ids


def store_ensembles(store) -> pd.DataFrame:
    """The ensemble statistics of a store's uncertainty configs (``ensemble_table`` over the
    report's summary table, the runs of ``ensemble_run_ids``): one row per study point and
    parameter variant, columns offset_mm and striker_mass_g (nominal: the config's values,
    about which an offset or a mass is drawn), the point's matrix axes and variant keys
    (dotted keys, SI), variant (its label, empty when the store holds one), then for each
    quantity with a spread (granchain.quantities, in the report's columns and units:
    peak_force_N, impulse_Ns, energy_J, energy_ratio, max_deflection_mm) ``<q>_mean``,
    ``<q>_sd``, ``<q>_q05``, ``<q>_q95``, and n_samples. The energy ratio is per sample, over
    the straight partner's same sample (match_key). A sample that several stored configs
    plan (a sweep extended to more samples) is one run and counts once."""
    from granchain.quantities import QUANTITIES
    from granchain.report.data import summary_table  # the summary with its variants

    attrs = store.run_attrs()
    quantities = [q.column for q in QUANTITIES if q.spread]
    out = ensemble_table(summary_table(store, attrs), attrs, quantities,
                         ensemble_run_ids(attrs))
    if out is None:
        return ensemble_stats(pd.DataFrame(columns=["offset_mm", "striker_mass_g", "sample",
                                                    "status", *quantities]),
                              ["offset_mm", "striker_mass_g"], quantities)
    return out
