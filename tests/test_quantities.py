"""The derived-quantity registry: every output is generated from it, and a quantity added
through it (the peak's time: one declaration plus analysis.peak_time) reaches them all."""

from __future__ import annotations

import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from granchain import quantities
from granchain.converge import QUANTITIES as CONVERGE_QUANTITIES
from granchain.models import registry
from granchain.quantities import BY_NAME, QUANTITIES, AnalysisInputs
from granchain.report.data import EXTRA_COLUMNS, SPREAD_COLUMNS, SUMMARY_COLUMNS
from granchain.store import SUMMARY_FIELDS, Store
from granchain.sweep import execute
from granchain_cli.main import cli
from tests.conftest import make_scene, with_solver

# The /summary fields and summary.csv columns as users read them: the existing ones stay
# where they are; peak_time_s / peak_time_ms and the contact diagnostics (issue 13 item 3)
# joined through the registry, the wave analysis's values (issue 24 item 2) after them.
EXPECTED_SUMMARY_FIELDS = [
    ("run_id", "S16"), ("offset_m", "f8"), ("striker_mass_kg", "f8"), ("model", "S8"),
    ("status", "S8"), ("peak_force_N", "f8"), ("arrival_s", "f8"), ("impulse_Ns", "f8"),
    ("energy_J", "f8"), ("max_deflection_m", "f8"), ("energy_error_rel", "f8"),
    ("peak_time_s", "f8"), ("dt_s", "f8"), ("n_steps", "i8"), ("wall_time_s", "f8"),
    ("match_key", "S16"), ("replica", "i8"), ("replica_of", "S16")]
EXPECTED_CSV = [
    "run_id", "offset_mm", "striker_mass_g", "model", "status", "peak_force_N", "arrival_ms",
    "impulse_Ns", "energy_J", "energy_ratio", "max_deflection_mm", "window_start_ms",
    "window_end_ms", "preload_N", "energy_error_rel", "peak_time_ms", "max_overlap_ratio",
    "max_contact_pressure_GPa", "yield_onset_ratio", "wave_speed_m_s", "wave_amplitude_N",
    "wave_decay_per_bead", "max_out_of_plane_um", "out_of_plane_growth", "dt_s", "n_steps",
    "wall_time_s", "match_key", "error", "replica", "replica_of", "replicas_ok",
    "peak_force_N_spread", "impulse_Ns_spread", "energy_J_spread", "energy_ratio_spread",
    "max_deflection_mm_spread"]


def test_store_summary_and_csv_columns_are_generated_in_their_published_order():
    assert list(SUMMARY_FIELDS) == EXPECTED_SUMMARY_FIELDS
    spreads = [f"{c}_spread" for c in SPREAD_COLUMNS]
    assert [*SUMMARY_COLUMNS, *EXTRA_COLUMNS, "replicas_ok", *spreads] == EXPECTED_CSV
    assert CONVERGE_QUANTITIES == ("peak_force_N", "impulse_Ns", "energy_J", "max_deflection_m")


def test_declarations_are_consistent():
    names = [q.name for q in QUANTITIES]
    assert len(set(names)) == len(names) and len({q.column for q in QUANTITIES}) == len(names)
    for q in QUANTITIES:
        # exactly one way to get a value: from one run, or from several
        assert (q.compute is None) != (q.of_runs is None), q.name
        assert q.needs is None or q.needs in registry.CAPABILITIES, q.name
        # a rescaled column names its own unit; an unscaled one keeps the stored name
        assert q.column == q.name if q.column_scale == 1.0 else q.column.endswith(
            "_" + q.column_unit), q.name
        assert not (q.stored_summary and q.compute is None), q.name  # /summary is per run


def test_a_quantity_is_nan_on_the_levels_it_does_not_apply_to():
    t = np.linspace(0.0, 2e-3, 2001)
    f = np.interp(t, [0, 0.6e-3, 0.65e-3, 0.7e-3, 2e-3], [0, 0, 100.0, 0, 0])
    histories = {"t": t, "sensor_force": f, "guide_deflection": np.array([0.0, 2e-4, -3e-4])}
    inputs = AnalysisInputs.of_scene(make_scene(mass=14.1e-3))
    assert BY_NAME["max_deflection_m"].needs == "reports_deflection"
    assert [lv.name for lv in registry.LEVELS.values()
            if "reports_deflection" in lv.capabilities] == ["dem-fe", "dem3d-fe"]
    assert quantities.derive(histories, inputs, "dem-fe")["max_deflection_m"] == 3e-4
    rigid = quantities.derive(histories, inputs, "dem2d")  # rigid guides do not deflect
    assert np.isnan(rigid["max_deflection_m"]) and rigid["peak_force_N"] == 100.0
    assert rigid["peak_time_s"] == pytest.approx(0.65e-3)


@pytest.fixture(scope="module")
def chain1d_store(tmp_path_factory):
    """One real chain1d run, swept through the CLI."""
    tmp = tmp_path_factory.mktemp("peak")
    config = tmp / "one.yaml"
    config.write_text("name: one\noffsets: [0 mm]\nstriker: {masses: [14.1 g]}\n")
    store = tmp / "one.h5"
    out = CliRunner().invoke(cli, ["sweep", str(config), "-o", str(store), "-j", "1"])
    assert out.exit_code == 0, out.output
    return store


def test_peak_time_reaches_the_run_attrs_summary_csv_and_show(chain1d_store, tmp_path):
    (rid,) = Store(chain1d_store).run_ids()
    run = Store(chain1d_store).run(rid)
    a, t, f = run.attrs, run.arrays["t"], run.arrays["sensor_force"]
    peak_time = a["peak_time_s"]
    # physics: the peak is the step extremum (issue 13 item 1), at least the samples' and
    # within a sample interval of theirs, after the wave's arrival and inside the analysis
    # window that is placed around it
    assert (a["peak_force_N"], peak_time) == (run.arrays["step_peak_force"][0],
                                             run.arrays["step_peak_time"][0])
    assert a["peak_force_N"] >= f.max() and abs(peak_time - t[np.argmax(f)]) <= t[1]
    assert a["window_start_s"] < a["arrival_s"] < peak_time < a["window_end_s"]
    # a lone solitary wave reaches its peak within its own passage (~5 bead diameters at
    # ~600 m/s for this striker: ~0.16 ms), well after the wave travelled the chain
    assert 0.0 < peak_time - a["arrival_s"] < 0.16e-3 and a["arrival_s"] > 0.5e-3

    with h5py.File(chain1d_store, "r") as h5:
        assert h5["summary"]["peak_time_s"][0] == peak_time
    assert Store(chain1d_store).summary["peak_time_s"].iloc[0] == peak_time

    runner = CliRunner()
    rep = runner.invoke(cli, ["report", str(chain1d_store), "-o", str(tmp_path / "rep")])
    assert rep.exit_code == 0, rep.output
    csv = pd.read_csv(tmp_path / "rep" / "summary.csv")
    assert csv["peak_time_ms"].iloc[0] == pytest.approx(peak_time * 1e3, rel=1e-15)

    shown = runner.invoke(cli, ["show", str(chain1d_store), rid])
    assert shown.exit_code == 0, shown.output
    assert f"  peak_time: {peak_time * 1e3:.6g} ms\n" in shown.output


def test_a_stored_run_is_recomputed_bit_for_bit_from_its_histories_and_scene(chain1d_store):
    (rid,) = Store(chain1d_store).run_ids()
    run = Store(chain1d_store).run(rid)
    assert run.attrs["analysis_version"] == quantities.ANALYSIS_VERSION
    again = quantities.rederive(run.arrays, run.attrs["scene"], run.attrs["model"])
    stored = {q.name: run.attrs[q.name] for q in quantities.PER_RUN}
    np.testing.assert_array_equal(list(again.values()), list(stored.values()))  # NaN == NaN
    assert list(again) == list(stored) and np.isnan(again["max_deflection_m"])  # chain1d


def test_the_peak_does_not_depend_on_the_output_rate():
    """issue 13 item 1: at 20 kHz the samples of the 14.1 g run peak at ~231 N (-24 %) and at
    1 kHz only the preload is sampled; the peak force, over every step, is the 1 MHz run's
    304 N at either rate (the steps differ slightly, so does the peak: within 1e-4)."""
    scene = make_scene(mass=14.1e-3)
    reference = execute(scene)
    peak = reference.derived["peak_force_N"]
    assert peak == pytest.approx(304.0, rel=2e-3)
    for rate, sampled_peak in ((20e3, 231.0), (1e3, 5.9)):
        run = execute(with_solver(scene, sample_rate=rate))  # below the config's minimum
        assert run.status == "ok"
        assert run.histories["sensor_force"].max() == pytest.approx(sampled_peak, rel=0.01)
        assert run.derived["peak_force_N"] == pytest.approx(peak, rel=1e-4)
        assert run.derived["peak_time_s"] == pytest.approx(reference.derived["peak_time_s"],
                                                           abs=2e-6)
