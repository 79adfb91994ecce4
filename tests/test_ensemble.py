"""Ensemble statistics per study point, and the energy ratio formed per sample over common
random numbers (issue 16 item 3)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from granchain.study.ensemble import ensemble_stats, per_sample_ratio
from granchain.study.uncertainty import parse_uncertainty

SECTION = {"samples": 256, "sampling": "lhs", "seed": 3, "inputs": {
    "striker.drop_height": {"normal": ["nominal", "2 %"]},
    "striker.masses": {"normal": ["nominal", "1 %"]},
    "offsets": {"normal": ["nominal", "0.5 mm"]}}}
CV = math.hypot(0.02, 0.01)  # relative sd of m h


def _table(seed_straight: int, factor: float = 0.6) -> pd.DataFrame:
    """Runs of a curved scene (Δ = 40.5 mm) and its straight partner, energy_J = factor m g h
    (curved) and m g h (straight) of each sample's draws; the straight one drawn with its own
    seed (``seed_straight``) or the curved one's (common random numbers)."""
    rows = []
    for offset, seed in ((40.5e-3, SECTION["seed"]), (0.0, seed_straight)):
        uq = parse_uncertainty(SECTION | {"seed": seed}, "s.yaml")
        nominal = {"striker.drop_height": 0.01, "striker.masses": 0.678, "offsets": offset}
        for k, u in enumerate(uq.unit_cube()):
            d = dict(uq.draws(u, nominal.__getitem__, offset > 0, "s.yaml", k))
            energy = d["striker.masses"] * 9.81 * d["striker.drop_height"]
            shared = (d["striker.drop_height"], d["striker.masses"])  # what match_key hashes
            crn = seed_straight == SECTION["seed"]  # else pair by sample index
            rows.append({"offset_m": offset, "striker_mass_g": 678.0, "sample": k,
                         "status": "ok", "match_key": repr(shared) if crn else f"k{k}",
                         "energy_J": energy * (factor if offset else 1.0)})
    table = pd.DataFrame(rows)
    table["energy_ratio"] = per_sample_ratio(table)
    return table


def test_common_random_numbers_make_the_ratio_exact_per_sample():
    """issue 16 item 3: with CRN, curved sample k over straight sample k cancels every shared
    draw: a ratio factor m g h / (m g h) of sd 0 (to roundoff); the same ensembles drawn
    independently give a ratio of relative sd sqrt(2) x cv(m h) = 3.2 %."""
    crn = ensemble_stats(_table(SECTION["seed"]), ["offset_m", "striker_mass_g"],
                         ["energy_ratio", "energy_J"])
    independent = ensemble_stats(_table(99), ["offset_m", "striker_mass_g"],
                                 ["energy_ratio"])
    curved = crn[crn["offset_m"] > 0].iloc[0]
    assert curved["energy_ratio_mean"] == pytest.approx(0.6, rel=1e-14)
    assert curved["energy_ratio_sd"] < 1e-14
    spread = independent[independent["offset_m"] > 0].iloc[0]
    assert spread["energy_ratio_sd"] / spread["energy_ratio_mean"] == pytest.approx(
        math.sqrt(2) * CV, rel=0.15)
    # the energy itself keeps its spread: cv(m h) of the mean, either way
    assert curved["energy_J_sd"] / curved["energy_J_mean"] == pytest.approx(CV, rel=0.1)


def test_statistics_columns_and_values():
    """issue 16 item 3: one row per study point with <q>_mean, <q>_sd (ddof 1), <q>_q05,
    <q>_q95 (linear quantiles) and n_samples over the ok ensemble runs only."""
    table = pd.DataFrame({
        "offset_mm": [0.0] * 5 + [40.5] * 5 + [40.5],
        "sample": [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, -1],
        "status": ["ok"] * 4 + ["failed"] + ["ok"] * 6,
        "q": [1.0, 2.0, 3.0, 4.0, 100.0, 10.0, 20.0, 30.0, 40.0, 50.0, 1e6]})
    out = ensemble_stats(table, ["offset_mm"], ["q"])
    assert list(out.columns) == ["offset_mm", "q_mean", "q_sd", "q_q05", "q_q95", "n_samples"]
    assert out["n_samples"].tolist() == [4, 5]
    assert out["q_mean"].tolist() == [2.5, 30.0]
    assert out["q_sd"].tolist() == pytest.approx([np.std([1, 2, 3, 4], ddof=1),
                                                  np.std([10, 20, 30, 40, 50], ddof=1)])
    assert out["q_q05"].tolist() == pytest.approx([1.15, 12.0])
    assert out["q_q95"].tolist() == pytest.approx([3.85, 48.0])
