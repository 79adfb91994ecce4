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


# --- from a store ----------------------------------------------------------------------------


def ensemble_configs(attrs) -> list[dict]:
    """The distinct stored configs (raw mappings) of ``attrs``' runs with an uncertainty
    section and no sensitivity section, in the order first met."""
    from granchain.study.uncertainty import stored_configs

    return [raw for raw in stored_configs(attrs)
            if "uncertainty" in raw and "sensitivity" not in raw]


def store_ensembles(store) -> pd.DataFrame:
    """The ensemble statistics of a store's uncertainty configs: one row per study point,
    columns offset_mm and striker_mass_g (nominal: the config's values, about which an
    offset or a mass is drawn), the point's matrix axes (dotted keys, SI), then for each
    quantity with a spread (granchain.quantities, in the report's columns and units:
    peak_force_N, impulse_Ns, energy_J, energy_ratio, max_deflection_mm) ``<q>_mean``,
    ``<q>_sd``, ``<q>_q05``, ``<q>_q95``, and n_samples. Each sample of each point is the
    run of its scene (the config expanded again: the same seed, the same run ids); the energy
    ratio is per sample, over the straight partner's same sample (match_key). A sample of a
    point that several stored configs hold (a sweep extended to more samples) counts once."""
    from granchain.config import build_config
    from granchain.quantities import QUANTITIES
    from granchain.study.uncertainty import nominal_point

    summary = store.summary.set_index("run_id")
    spread = [q for q in QUANTITIES if q.spread]
    rows, axis_keys = [], []
    for raw in ensemble_configs(store.run_attrs()):
        config = build_config(raw, "<stored config>")
        points = config.study.points  # replicas (analysis.replicas) follow them: not samples
        for i, scene in enumerate(config.scenes[:len(points)]):
            if scene.sample < 0 or scene.run_id not in summary.index:
                continue
            run = summary.loc[scene.run_id]
            offset, mass = nominal_point(raw, config, i)
            row = {"offset_mm": 1e3 * offset, "striker_mass_g": 1e3 * mass,
                   **dict(scene.axes), "sample": scene.sample, "status": run["status"],
                   "run_id": scene.run_id}
            axis_keys += [k for k, _ in scene.axes if k not in axis_keys]
            for q in spread:
                value = run.get(q.name, run.get(q.column, np.nan))
                scale = q.column_scale if q.name in run.index else 1.0
                row[q.column] = float(value) * scale
            rows.append(row)
    quantities = [q.column for q in spread]
    if not rows:
        return ensemble_stats(pd.DataFrame(columns=["offset_mm", "striker_mass_g", "sample",
                                                    "status", *quantities]),
                              ["offset_mm", "striker_mass_g"], quantities)
    by = ["offset_mm", "striker_mass_g", *axis_keys]
    # a sample two stored configs share (the same seed, more samples) counts once
    table = pd.DataFrame(rows).drop_duplicates([*by, "sample", "run_id"])
    return ensemble_stats(table, by, quantities)
