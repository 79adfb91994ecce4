"""The ensemble statistics of a store with two parameter variants: one grouping for the
library (report.data.store_ensembles) and the report (issue 16 item 3)."""

from __future__ import annotations

import pandas as pd
import pytest

from granchain.config import build_config
from granchain.report.data import load, store_ensembles
from granchain.store import Store
from granchain.sweep import run_sweep

RAW = {"name": "variants", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g", "678 g"]},
       "solver": {"t_end": "1.5 ms"}, "analysis": {"window": "0.2 ms", "arrival_at": "0.05 ms"},
       "uncertainty": {"samples": 4, "sampling": "sobol", "seed": 1, "inputs": {
           "striker.drop_height": {"normal": ["nominal", "0.5 mm"]}}}}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """4 Sobol samples of the drop height for 2 straight chain1d scenes, swept twice into
    one store: as configured (alpha_n = 0.01) and with contact.alpha_n = 0.05."""
    path = tmp_path_factory.mktemp("variants") / "variants.h5"
    run_sweep(build_config(RAW), path)
    run_sweep(build_config(RAW | {"contact": {"alpha_n": 0.05}}), path)
    return path


def test_store_ensembles_gives_one_row_per_point_and_variant_as_the_report(store):
    """issue 16 item 3: the two sweeps' samples share their study points (the drop heights
    are the same draws) but are two parameter variants: store_ensembles gives one row per
    striker mass and variant, 4 samples each, variant by variant, and exactly the report's
    ensemble table in its columns; the more damped variant transmits less energy."""
    stats = store_ensembles(Store(store))
    data = load(store)
    try:
        report = data.ensemble
        table = data.table
    finally:
        data.store.__exit__(None, None, None)
    assert list(zip(stats["variant"], stats["striker_mass_g"], strict=True)) == [
        ("contact.alpha_n = 0.01", 14.1), ("contact.alpha_n = 0.01", 678.0),
        ("contact.alpha_n = 0.05", 14.1), ("contact.alpha_n = 0.05", 678.0)]
    assert stats["contact.alpha_n"].tolist() == [0.01, 0.01, 0.05, 0.05]
    assert stats["offset_mm"].tolist() == [0.0] * 4
    assert stats["n_samples"].tolist() == [4] * 4
    assert "arrival_ms_mean" in report.columns and "arrival_ms_mean" not in stats.columns
    pd.testing.assert_frame_equal(stats, report[list(stats.columns)], check_exact=True)
    for (variant, mass), runs in table.groupby(["variant", "striker_mass_g"]):
        row = stats[(stats["variant"] == variant) & (stats["striker_mass_g"] == mass)]
        assert row["energy_J_mean"].item() == pytest.approx(runs["energy_J"].mean(),
                                                            rel=1e-14)
        assert row["energy_J_sd"].item() == pytest.approx(runs["energy_J"].std(), rel=1e-12)
    energy = stats.set_index(["striker_mass_g", "variant"])["energy_J_mean"]
    assert energy[14.1, "contact.alpha_n = 0.05"] < energy[14.1, "contact.alpha_n = 0.01"]
    assert energy[678.0, "contact.alpha_n = 0.05"] < energy[678.0, "contact.alpha_n = 0.01"]
