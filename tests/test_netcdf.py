"""netcdf.store_datasets and granchain export --netcdf: the round trip (issue 16 item 5)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from granchain.errors import GranchainError
from granchain.netcdf import read_netcdf, store_datasets, write_netcdf
from granchain.store import Store
from granchain_cli.main import cli
from tests.helpers_compare import chain1d_store


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """Three strikers, the 28.2 g one run for 2 ms (shorter histories), and a replica of
    the 14.1 g one: a grid offset x mass x replica with two empty cells."""
    path = tmp_path_factory.mktemp("netcdf") / "grid.h5"
    chain1d_store(path, "[14.1 g, 678 g]")
    chain1d_store(path, "[28.2 g]", t_end="solver.t_end=2 ms")
    return chain1d_store(path, "[14.1 g]", "analysis.replicas=1")


def _same(a, b) -> bool:
    """Equal values, NaN equal to NaN."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return a == b or (math.isnan(float(a)) and math.isnan(float(b)))


def test_summary_on_its_grid(store):
    """issue 16 item 5: the summary over offset, striker mass and replica: every run's row
    at its coordinates exactly, units as attrs, empty cells NaN (text "")."""
    s = Store(store)
    table = s.summary
    ds = store_datasets(s, histories=False).summary
    assert ds.attrs["layout"] == "grid"
    assert dict(ds.sizes) == {"offset_m": 1, "striker_mass_kg": 3, "replica": 2}
    np.testing.assert_array_equal(ds["striker_mass_kg"], [0.0141, 0.0282, 0.678])
    np.testing.assert_array_equal(ds["replica"], [0, 1])
    for row in table.to_dict(orient="records"):
        cell = ds.sel(offset_m=row["offset_m"], striker_mass_kg=row["striker_mass_kg"],
                      replica=row["replica"])
        for column, value in row.items():
            if column not in ds.dims:
                assert _same(cell[column].item(), value), column
    assert ds["peak_force_N"].attrs == {"units": "N", "long_name": "peak sensor force"}
    assert ds["energy_ratio"].attrs == {"long_name": "Ψ̄(Δ, M) / Ψ̄(0, M), over the matching "
                                                     "straight run"}
    empty = ds.sel(striker_mass_kg=0.678, replica=1)
    assert empty["run_id"].item() == "" and math.isnan(empty["energy_J"].item())
    assert ds["n_steps"].dtype == np.float64 and math.isnan(empty["n_steps"].item())


def test_histories_padded_per_time_base(store):
    """issue 16 item 5: one Dataset per time base over run: each run's samples exactly,
    then NaN to the longest run; t_length the stored count."""
    s = Store(store)
    data = store_datasets(s)
    assert set(data.histories) == {"t"}
    ds = data.histories["t"]
    assert list(ds["run"].values) == s.run_ids()
    assert ds.sizes["t_index"] == 3001
    lengths = {}
    for rid in s.run_ids():
        run = s.run(rid)
        n = len(run.arrays["t"])
        lengths[rid] = n
        one = ds.sel(run=rid)
        assert one["t_length"].item() == n
        for name in ("t", "sensor_force", "striker_force", "energy_kinetic"):
            np.testing.assert_array_equal(one[name].values[:n], run.arrays[name])
            assert np.isnan(one[name].values[n:]).all()
        np.testing.assert_array_equal(one["contact_forces"].values[:n],
                                      run.arrays["contact_forces"])
        np.testing.assert_array_equal(data.extrema.sel(run=rid)["step_peak_force"],
                                      run.arrays["step_peak_force"])
        assert one["offset_m"].item() == run.attrs["offset_m"]
    assert sorted(lengths.values()) == [2001, 3001, 3001, 3001]
    assert ds["sensor_force"].attrs["units"] == "N"


def test_netcdf_written_and_reopened_equal(store, tmp_path):
    """issue 16 item 5: the netCDF file (groups summary, histories/<base>, extrema) reads
    back identical to the Datasets; `granchain export STORE --netcdf` writes the same."""
    data = store_datasets(Store(store))
    back = read_netcdf(write_netcdf(data, tmp_path / "lib.nc"))
    assert back.summary.identical(data.summary)
    assert back.histories.keys() == data.histories.keys()
    assert back.histories["t"].identical(data.histories["t"])
    assert back.extrema.identical(data.extrema)
    r = CliRunner().invoke(cli, ["export", str(store), "--netcdf", str(tmp_path / "cli.nc")],
                           prog_name="granchain")
    assert (r.exit_code, r.output) == (0, f"{tmp_path / 'cli.nc'}\n")
    cli_back = read_netcdf(tmp_path / "cli.nc")
    assert cli_back.summary.identical(data.summary)
    assert cli_back.histories["t"].identical(data.histories["t"])


def test_one_run_export_and_csv_still_needs_a_run(store, tmp_path):
    """issue 16 item 5: --netcdf with a RUN_ID holds that run only; --csv needs the run."""
    rid = Store(store).run_ids()[0]
    runner = CliRunner()
    r = runner.invoke(cli, ["export", str(store), rid[:6], "--netcdf", str(tmp_path / "1.nc")],
                      prog_name="granchain")
    assert r.exit_code == 0, r.output
    one = read_netcdf(tmp_path / "1.nc")
    assert list(one.histories["t"]["run"].values) == [rid]
    assert [v for v in one.summary["run_id"].values.ravel() if v] == [rid]
    r = runner.invoke(cli, ["export", str(store), "--csv", str(tmp_path / "x.csv")],
                      prog_name="granchain")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {store}: give a run id, or "
                                          "both an offset and a striker mass\n")
    r = runner.invoke(cli, ["export", str(store)], prog_name="granchain")
    assert (r.exit_code, r.output) == (2, "granchain: error: granchain export: give --csv "
                                          "FILE (one run) or --netcdf FILE (see: granchain "
                                          "export --help)\n")


def test_runs_off_a_grid_get_a_run_dimension(tmp_path):
    """issue 16 item 5: two parameter variants at one point cannot share a grid cell: the
    summary is over run (the run ids), the offset and mass as coordinates along it."""
    path = chain1d_store(tmp_path / "variants.h5", "[14.1 g]")
    chain1d_store(path, "[14.1 g]", "contact.alpha_n=0.05")
    s = Store(path)
    ds = store_datasets(s, histories=False).summary
    assert ds.attrs["layout"] == "run" and dict(ds.sizes) == {"run": 2}
    table = s.summary
    assert list(ds["run"].values) == list(table["run_id"])
    np.testing.assert_array_equal(ds["offset_m"], table["offset_m"])
    np.testing.assert_array_equal(ds["energy_J"], table["energy_J"])


def test_without_xarray_one_line(store, monkeypatch):
    """issue 16 item 5: xarray missing: one line naming the extra to install."""
    monkeypatch.setitem(sys.modules, "xarray", None)
    message = ("xarray output needs the optional packages xarray and h5netcdf (xarray is not "
               "installed): pip install granchain[xarray]")
    with pytest.raises(GranchainError) as err:
        store_datasets(Store(store))
    assert str(err.value) == message
    r = CliRunner().invoke(cli, ["export", str(store), "--netcdf", "x.nc"],
                           prog_name="granchain")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {message}\n")
