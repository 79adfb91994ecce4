"""granchain compare STORE OTHER: two small chain1d stores, one with contact.alpha_n = 0.05
(issue 16 item 5)."""

from __future__ import annotations

import math
import sys
import types

import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from granchain.quantities import QUANTITIES
from granchain.report.compare import (
    CompareError,
    compare_stores,
    comparison_figure,
    relative_difference,
)
from granchain.store import Store
from granchain_cli.main import cli
from tests.helpers_compare import chain1d_store

MASSES_A = "[14.1 g, 28.2 g, 678 g]"
MASSES_B = "[14.1 g, 113 g, 678 g]"


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    a = chain1d_store(d / "a.h5", MASSES_A)
    b = chain1d_store(d / "b.h5", MASSES_B, "contact.alpha_n=0.05")
    return a, b


def invoke(*args: str):
    return CliRunner().invoke(cli, [str(a) for a in args], prog_name="granchain")


def _by_mass(path) -> pd.DataFrame:
    table = Store(path).summary
    return table.set_index(np.round(table["striker_mass_kg"] * 1e3, 6))


def test_matched_pairs_and_compared_key(stores):
    """issue 16 item 5: scenes are matched by every key but the one the stores differ in
    (contact.alpha_n), here by striker mass; the compared key is named with its values."""
    a, b = stores
    c = compare_stores(a, b)
    assert c.compared == {"contact.alpha_n": ("0.01", "0.05")}
    assert c.title() == "b.h5 against a.h5: contact.alpha_n = 0.05 against 0.01"
    sa, sb = _by_mass(a), _by_mass(b)
    expected = {(sa.at[m, "run_id"], sb.at[m, "run_id"]) for m in (14.1, 678.0)}
    assert set(zip(c.table["run_id"], c.table["run_id_other"], strict=True)) == expected
    assert list(c.table["striker_mass_g"]) == [14.1, 678.0]
    assert set(c.table["contact.alpha_n"]) == {0.01}
    assert set(c.table["contact.alpha_n_other"]) == {0.05}
    assert c.varying == ()


def test_relative_differences_equal_the_summaries(stores):
    """issue 16 item 5: each quantity's relative difference is (OTHER - STORE) / |STORE|
    of the two stores' own summaries (SI), the energy ratio from each store's own pairs."""
    a, b = stores
    c = compare_stores(a, b)
    sa, sb = _by_mass(a), _by_mass(b)
    masses = list(c.table["striker_mass_g"])
    checked = 0
    for q in QUANTITIES:
        mine = sa.loc[masses, q.name].to_numpy(float)
        theirs = sb.loc[masses, q.name].to_numpy(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            expected = (theirs - mine) / np.abs(mine)
        expected[~(np.abs(mine) > q.noise_floor)] = math.nan
        np.testing.assert_allclose(c.table[f"{q.column}_rel"], expected, rtol=1e-12,
                                   atol=0, equal_nan=True, err_msg=q.name)
        checked += int(np.isfinite(expected).sum())
    assert checked >= 20  # most quantities are finite on chain1d (not the deflection)
    # a softer damping changes the peak force: the comparison sees a real difference
    assert (np.abs(c.table["peak_force_N_rel"]) > 0.05).all()
    assert (c.table["energy_ratio_rel"] == 0.0).all()  # straight runs: 1 in both
    assert np.isnan(c.table["max_deflection_mm_rel"]).all()  # chain1d: no guides


def test_unmatched_scenes_listed_on_both_sides(stores):
    """issue 16 item 5: scenes without a partner are listed with their store, not dropped."""
    a, b = stores
    c = compare_stores(a, b)
    sa, sb = _by_mass(a), _by_mass(b)
    rows = c.unmatched[["store", "run_id", "striker_mass_g", "reason"]].values.tolist()
    assert rows == [
        [str(a), sa.at[28.2, "run_id"], 28.2, "no run of the other store has its parameters"],
        [str(b), sb.at[113.0, "run_id"], 113.0, "no run of the other store has its parameters"],
    ]


def test_relative_difference_floor_and_nan():
    """issue 16 item 5: no relative difference of a zero, NaN or sub-floor reference."""
    out = relative_difference(np.array([2.0, 0.0, math.nan, 1e-9, -4.0]),
                              np.array([3.0, 1.0, 1.0, 2e-9, -2.0]), floor=1e-8)
    np.testing.assert_array_equal(out, [0.5, math.nan, math.nan, math.nan, 0.5])


def test_figure_draws_each_quantity_relative_difference(stores):
    """issue 16 item 5: one panel per quantity, y = 100 x its relative difference against
    the striker mass (the key with the most values)."""
    c = compare_stores(*stores)
    fig = comparison_figure(c)
    drawn = [q for q in QUANTITIES if np.isfinite(c.table[f"{q.column}_rel"]).any()]
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(drawn)
    for ax, q in zip(panels, drawn, strict=True):
        (series,) = ax.containers  # one series: an errorbar (replicas would give bars)
        line = series.lines[0]
        np.testing.assert_array_equal(np.asarray(line.get_xdata(), float),
                                      c.table["striker_mass_g"])
        np.testing.assert_allclose(np.asarray(line.get_ydata(), float),
                                   100 * c.table[f"{q.column}_rel"], rtol=1e-12)
        assert ax.get_xlabel() == "striker mass M (g)"
        assert ax.get_xscale() == "log"
    assert panels[0].get_ylabel() == "relative difference (%)"


def test_cli_prints_and_writes_table_and_figure(stores, tmp_path):
    """issue 16 item 5: granchain compare prints the differences and the unmatched runs and
    writes compare.csv (the table), unmatched.csv and compare.png."""
    a, b = stores
    out = tmp_path / "cmp"
    r = invoke("compare", a, b, "-o", out)
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0] == "b.h5 against a.h5: contact.alpha_n = 0.05 against 0.01"
    assert lines[1] == "2 matched scene(s); relative difference (OTHER − STORE) / |STORE| in %:"
    c = compare_stores(a, b)
    peak = [f"{100 * v:+.3g}" for v in c.table["peak_force_N_rel"]]
    assert lines[3].split()[3] == peak[0] and lines[4].split()[3] == peak[1]
    assert f"unmatched in {a}: 1 run(s)" in lines and f"unmatched in {b}: 1 run(s)" in lines
    table = pd.read_csv(out / "compare.csv")
    np.testing.assert_allclose(table["energy_J_rel"], c.table["energy_J_rel"], rtol=1e-15)
    assert list(pd.read_csv(out / "unmatched.csv")["striker_mass_g"]) == [28.2, 113.0]
    assert (out / "compare.png").stat().st_size > 10_000
    assert lines[-3:] == [f"table: {out / 'compare.csv'}", f"unmatched: {out / 'unmatched.csv'}",
                          f"figure: {out / 'compare.png'}"]


def test_nothing_matches_names_the_keys(stores, tmp_path):
    """issue 16 item 5: two stores with no scene in common: one line naming the key that
    keeps them apart and its values in each."""
    a, _ = stores
    c = chain1d_store(tmp_path / "c.h5", "[56.5 g]", "contact.alpha_n=0.05")
    with pytest.raises(CompareError) as err:
        compare_stores(a, c)
    assert str(err.value) == (
        f"{a} and {c}: no scene of one matches a scene of the other (compared: "
        "contact.alpha_n); the keys that must match differ: striker_mass_kg: 0.0141, "
        "0.0282, 0.678 kg in a.h5, 0.0565 kg in c.h5")
    r = invoke("compare", a, c, "-o", tmp_path / "x")
    assert r.exit_code == 2
    assert r.output == f"granchain: error: {err.value}\n"


def test_other_not_a_store(stores, tmp_path):
    """issue 16 item 5: OTHER that is not a store: one line, exit 2."""
    a, _ = stores
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5\n")
    r = invoke("compare", a, text, "-o", tmp_path / "x")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {text}: not a granchain store "
                                          "(not an HDF5 file); compare takes a second store, "
                                          "or measured data as a .csv file\n")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1.0]
    r = invoke("compare", a, foreign, "-o", tmp_path / "x")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {foreign}: not a granchain store "
                                          "(no 'granchain-store' layout attribute)\n")
    r = invoke("compare", a, tmp_path / "missing.h5", "-o", tmp_path / "x")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {tmp_path / 'missing.h5'}: "
                                          "store not found\n")


def test_csv_other_goes_to_the_measured_data_comparison(stores, tmp_path, monkeypatch):
    """issue 16 item 5 / issue 17 item 2: a .csv OTHER is measured data: the command hands
    it to granchain.validation.compare.compare_with_data; without it, one line."""
    a, _ = stores
    data = tmp_path / "measured.csv"
    data.write_text("quantity,value\n")
    monkeypatch.setitem(sys.modules, "granchain.validation.compare", None)
    r = invoke("compare", a, data, "-o", tmp_path / "x")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {data}: measured-data "
                                          "comparison needs granchain.validation (not in "
                                          "this granchain)\n")
    calls = []
    fake = types.ModuleType("granchain.validation.compare")
    fake.compare_with_data = lambda *args: calls.append(args) or types.SimpleNamespace(
        lines=["peak_force_N ...", "wrote x/data_comparison.csv"])
    monkeypatch.setitem(sys.modules, "granchain.validation.compare", fake)
    r = invoke("compare", a, data, "-o", tmp_path / "x")
    assert (r.exit_code, r.output) == (0, "peak_force_N ...\nwrote x/data_comparison.csv\n")
    assert calls == [(str(a), str(data), tmp_path / "x")]


def test_bad_x_key_writes_nothing(stores, tmp_path):
    """issue 16 item 5: --x a key the comparison has no values of: one line naming the
    choices, exit 2, nothing written."""
    a, b = stores
    r = invoke("compare", a, b, "-o", tmp_path / "out", "--x", "gravity")
    assert (r.exit_code, r.output) == (2, "granchain: error: --x gravity: expected one of "
                                          "striker_mass_kg, offset_m\n")
    assert not (tmp_path / "out").exists()
    r = invoke("compare", a, b, "-o", tmp_path / "out", "--x", "")  # was: the default drawn
    assert (r.exit_code, r.output) == (2, "granchain: error: --x '': expected one of "
                                          "striker_mass_kg, offset_m\n")
    assert not (tmp_path / "out").exists()


def test_a_varying_key_is_matched_and_drawn_against(tmp_path):
    """issue 16 item 5: a key both stores vary (gravity 9.81 and 5 m/s^2) is matched, not
    compared; it is a column of the table and an x of the figure, while the impact speed it
    sets is not a key of its own (fixed by the gravity)."""
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for gravity in ("9.81 m/s^2", "5 m/s^2"):
        chain1d_store(a, "[14.1 g]", f"gravity={gravity}")
        chain1d_store(b, "[14.1 g]", f"gravity={gravity}", "contact.alpha_n=0.05")
    c = compare_stores(a, b)
    assert list(c.compared) == ["contact.alpha_n"]
    assert c.varying == ("gravity",)
    assert sorted(c.table["gravity"]) == [5.0, 9.81] and c.unmatched.empty
    sa = Store(a).summary.set_index("run_id")
    sb = Store(b).summary.set_index("run_id")
    for r in c.table.itertuples():
        assert r.energy_J_rel == pytest.approx(
            (sb.at[r.run_id_other, "energy_J"] - sa.at[r.run_id, "energy_J"])
            / sa.at[r.run_id, "energy_J"], rel=1e-12)
    fig = comparison_figure(c, "gravity")
    (series,) = fig.axes[0].containers
    np.testing.assert_array_equal(np.asarray(series.lines[0].get_xdata(), float), [5.0, 9.81])
    assert fig.axes[0].get_xlabel() == "gravity (m/s²)"


def test_a_matched_scene_whose_run_failed_is_said_to_be_not_compared(stores, tmp_path):
    """A matched pair with a failed run printed a row of '-' and nothing else, as if the
    quantities were merely undefined; now a line names the failed runs and where to read
    their errors (the table's status columns hold it too)."""
    a, _ = stores
    failed = chain1d_store(tmp_path / "f.h5", "[14.1 g]", "solver.max_wall_time=1 us")
    with Store(failed) as s:
        (rid,) = s.run_attrs()
        assert s.run_attrs()[rid]["status"] == "failed"
    r = invoke("compare", failed, a, "-o", tmp_path / "out")
    assert r.exit_code == 0, r.output
    assert f"not compared ('-'): 1 matched run(s) of {failed} failed ({rid}); their errors: " \
           f"granchain store check {failed}" in r.output.splitlines()
    table = pd.read_csv(tmp_path / "out" / "compare.csv")
    assert list(table["status"]) == ["failed"] and list(table["status_other"]) == ["ok"]
    r = invoke("compare", a, a, "-o", tmp_path / "same")
    assert "not compared" not in r.output
