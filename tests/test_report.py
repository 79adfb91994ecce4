"""Report, figures, show and export on synthetic stores (tests/helpers_store.py)."""

from __future__ import annotations

import io
import warnings

import matplotlib
import matplotlib.image
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from granchain import report
from granchain.report import figures
from granchain.report.data import (
    SUMMARY_COLUMNS,
    Completeness,
    newest_numerics,
    older_numerics_note,
    recomputed_note,
)
from granchain.report.export import export_csv
from granchain.store import Store, StoreWriter
from granchain_cli.main import cli
from tests.helpers_store import FAILED_ERROR, make_store

matplotlib.use("Agg")

OFFSETS = (0.0, 11.4, 40.5)
MASSES = (14.1, 113.0, 678.0)
ALL_FIGURES = {name for name, _, _ in figures.FIGURES}
LABELS = {0.0: "straight (Δ = 0)", 11.4: "Δ = 11.4 mm", 40.5: "Δ = 40.5 mm"}


@pytest.fixture(scope="module")
def full_store(tmp_path_factory):
    return make_store(tmp_path_factory.mktemp("full") / "full.h5", OFFSETS, MASSES)


@pytest.fixture(scope="module")
def partial_store(tmp_path_factory):
    # a failed straight run (its curved twins lose their ratio), a failed curved run, and
    # the heaviest striker at the largest offset never written (a stopped sweep)
    return make_store(tmp_path_factory.mktemp("partial") / "partial.h5", OFFSETS, MASSES,
                      failed=[(0.0, 113.0), (11.4, 14.1)], missing=[(40.5, 678.0)])


@pytest.fixture(scope="module")
def full_data(full_store):
    return report.load(full_store)


def labels(ax) -> list[str]:
    return [ln.get_label() for ln in figures.data_lines(ax)]


def close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def stored(data, offset_mm: float, mass_g: float):
    """The stored run at (offset, mass) and its summary row."""
    row = data.table.query(f"offset_mm == {offset_mm} and striker_mass_g == {mass_g}").iloc[0]
    return data.store.run(row["run_id"]), row


def pixels(fig) -> np.ndarray:
    """The figure as write_report saves it, decoded."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=figures.DPI)
    buffer.seek(0)
    return matplotlib.image.imread(buffer)


def test_summary_table_contract_columns_and_units(full_data):
    t = full_data.table
    assert list(t.columns[: len(SUMMARY_COLUMNS)]) == list(SUMMARY_COLUMNS)
    assert len(t) == 9 and set(t["status"]) == {"ok"}
    assert sorted(set(t["offset_mm"])) == pytest.approx(list(OFFSETS))
    assert sorted(set(t["striker_mass_g"])) == pytest.approx(list(MASSES))
    straight = t[t["offset_mm"] == 0]
    assert np.allclose(straight["energy_ratio"], 1.0)
    curved = t[t["offset_mm"] > 0]
    assert np.all((curved["energy_ratio"] > 0) & (curved["energy_ratio"] < 1))
    assert np.all(curved["max_deflection_mm"] > 0) and straight["max_deflection_mm"].isna().all()
    # window columns: the arrival sits arrival_at into a window-long window
    assert np.allclose(t["arrival_ms"] - t["window_start_ms"], 0.45)
    assert np.allclose(t["window_end_ms"] - t["window_start_ms"], 1.2)


def test_energy_ratio_row_matches_its_straight_twin(full_data):
    t = full_data.table.set_index(["offset_mm", "striker_mass_g"])
    for mass in MASSES:
        expected = t.loc[(40.5, mass), "energy_J"] / t.loc[(0.0, mass), "energy_J"]
        assert t.loc[(40.5, mass), "energy_ratio"] == pytest.approx(expected)


def test_force_profiles_figure(full_data):
    fig = figures.force_profiles(full_data)
    axes = fig.axes
    assert len(axes) == 2
    assert [ax.get_title() for ax in axes] == ["M = 14.1 g (lightest striker)",
                                              "M = 678 g (heaviest striker)"]
    for ax in axes:
        assert ax.get_xlabel() == "time since impact t (ms)"
        assert ax.get_ylabel() == "sensor force F (N)"
        assert labels(ax) == ["straight (Δ = 0)", "Δ = 11.4 mm", "Δ = 40.5 mm"]
        assert ax.get_legend() is not None
    # each line is a stored history, in ms and N, up to the end of the analysis window
    for ax, mass in zip(axes, (MASSES[0], MASSES[-1]), strict=True):
        for line, offset in zip(figures.data_lines(ax), OFFSETS, strict=True):
            run, row = stored(full_data, offset, mass)
            np.testing.assert_array_equal(line.get_xdata(), run.arrays["t"] * 1e3)
            np.testing.assert_array_equal(line.get_ydata(), run.arrays["sensor_force"])
        latest = full_data.table.query(f"striker_mass_g == {mass}")["window_end_ms"].max()
        assert ax.get_xlim() == pytest.approx((0.0, latest))
    # one colour per offset, the same in every figure
    colours = [ln.get_color() for ln in figures.data_lines(axes[0])]
    assert colours == [ln.get_color() for ln in figures.data_lines(axes[1])]
    assert len({str(c) for c in colours}) == 3
    assert any("synthetic" in t.get_text() for t in fig.texts)  # the caption names the config
    close(fig)


def test_force_maps_figure(full_data):
    fig = figures.force_maps(full_data)
    panels, bar = fig.axes[:-1], fig.axes[-1]
    assert len(panels) == len(OFFSETS)
    assert [ax.get_title() for ax in panels] == ["straight (Δ = 0)", "Δ = 11.4 mm",
                                                "Δ = 40.5 mm"]
    assert panels[0].get_ylabel() == "striker mass M (g)"
    assert all(ax.get_xlabel() == "aligned time τ (ms)" for ax in panels)
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ["14.1", "113", "678"]
    assert "F_\\mathrm{peak}" in bar.get_ylabel()
    mesh = panels[0].collections[0]
    z = np.asarray(mesh.get_array()).reshape(len(MASSES), -1)
    assert np.nanmax(z) == pytest.approx(1.0, abs=0.02)  # normalised by its own peak
    # aligned: the pulse rises at arrival_at for every striker
    tau = np.linspace(0, 1.2, figures.MAP_SAMPLES + 1)
    centres = 0.5 * (tau[1:] + tau[:-1])
    for row in z:
        first = centres[np.argmax(row >= 0.05)]
        assert first == pytest.approx(0.45, abs=2 * 1.2 / figures.MAP_SAMPLES)
    # one row per striker, bottom up: its stored force over its own peak, shifted so the
    # arrival sits at arrival_at
    for panel, offset in zip(panels, OFFSETS, strict=True):
        z = np.asarray(panel.collections[0].get_array()).reshape(len(MASSES), -1)
        for k, mass in enumerate(MASSES):
            run, row = stored(full_data, offset, mass)
            aligned = run.arrays["t"] * 1e3 - row["arrival_ms"] + 0.45
            expected = np.interp(centres, aligned, run.arrays["sensor_force"]
                                 / row["peak_force_N"])
            np.testing.assert_allclose(z[k], expected, rtol=1e-12)
    close(fig)


@pytest.mark.parametrize("name, ylabel, column, offsets", [
    ("transmitted_energy", r"transmitted energy $\bar\Psi$ (J)", "energy_J", OFFSETS),
    ("energy_ratio", r"energy ratio $\bar\Psi(\Delta)\,/\,\bar\Psi(0)$", "energy_ratio",
     OFFSETS[1:]),
    ("max_deflection", "max guide deflection |δ| (mm)", "max_deflection_mm", OFFSETS[1:]),
])
def test_per_mass_figures(full_data, name, ylabel, column, offsets):
    fig = figures.FUNCTIONS[name](full_data)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "striker mass M (g)" and ax.get_ylabel() == ylabel
    assert ax.get_xscale() == "log"
    # one line per offset drawn (curved only for the ratio and the deflection), one point
    # per striker: the summary's values
    assert labels(ax) == [LABELS[o] for o in offsets]
    for line, offset in zip(figures.data_lines(ax), offsets, strict=True):
        rows = full_data.table.query(f"offset_mm == {offset}").sort_values("striker_mass_g")
        np.testing.assert_array_equal(line.get_xdata(), list(MASSES))
        np.testing.assert_array_equal(line.get_ydata(), rows[column].to_numpy())
    close(fig)


def test_deflection_history_is_the_heaviest_at_the_largest_offset(full_data):
    fig = figures.deflection_history(full_data)
    (ax,) = fig.axes
    assert ax.get_title() == "M = 678 g, Δ = 40.5 mm"
    assert ax.get_xlabel() == "time since impact t (ms)"
    assert ax.get_ylabel() == "guide deflection δ at mid-height (mm)"
    line, marker = figures.data_lines(ax)
    run, row = stored(full_data, 40.5, 678.0)
    # the stored history on the guide's own time base, in ms and mm
    np.testing.assert_array_equal(line.get_xdata(), run.arrays["t_guide"] * 1e3)
    np.testing.assert_array_equal(line.get_ydata(), run.arrays["guide_deflection"] * 1e3)
    assert np.max(np.abs(line.get_ydata())) == pytest.approx(row["max_deflection_mm"])
    # the marker sits on the largest |δ|, and its label quotes it
    k = np.argmax(np.abs(run.arrays["guide_deflection"]))
    assert list(marker.get_xdata()) == [run.arrays["t_guide"][k] * 1e3]
    assert marker.get_label() == f"max |δ| = {row['max_deflection_mm']:.3g} mm"
    close(fig)


def test_write_report_saves_each_figure_under_its_caption(full_store, full_data, tmp_path):
    written = report.write_report(full_store, tmp_path)
    assert set(written) == ALL_FIGURES | {"summary", "report"}
    for name in ALL_FIGURES:  # the saved file is the figure its function draws
        fig = figures.FUNCTIONS[name](full_data)
        np.testing.assert_array_equal(matplotlib.image.imread(written[name]), pixels(fig))
        close(fig)
    md = (tmp_path / "report.md").read_text()
    for name, title, caption in figures.FIGURES:
        assert f"### {title}\n\n![{title}]({name}.png)\n\n{caption}\n" in md
    assert "Not drawn" not in md and "every planned run is stored and ok" in md
    csv = pd.read_csv(tmp_path / "summary.csv")
    assert list(csv.columns) == list(full_data.table.columns)
    numbers = full_data.table.select_dtypes("number").columns
    np.testing.assert_array_equal(csv[numbers].to_numpy(float),
                                  full_data.table[numbers].to_numpy(float))
    # the per-run table: one row per run, in report units
    _, row = stored(full_data, 40.5, 678.0)
    assert (f"| 40.5 | 678 | dem-fe | ok | {row['peak_force_N']:.1f} | "
            f"{row['arrival_ms']:.3f} | {row['impulse_Ns'] * 1e3:.2f} | "
            f"{row['energy_J'] * 1e6:.2f} | {row['energy_ratio']:.3f} | "
            f"{row['max_deflection_mm']:.4f} | {row['energy_error_rel']:.1e} |") in md
    details = md[md.index("<details>"):]
    assert details.count("\n| ") == 1 + len(csv)  # the header, then one row per run


def test_report_on_a_partial_store_with_failed_runs(partial_store, tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = report.write_report(partial_store, tmp_path)
    assert any("no straight run" in str(w.message) for w in caught)
    md = (tmp_path / "report.md").read_text()
    assert "9 run(s) planned, 8 stored (6 ok, 2 failed), 1 missing" in md
    assert "missing at Δ = 40.5 mm: M = 678 g" in md
    # the two failures share their error: one line names both
    assert md.count(FAILED_ERROR) == 1
    assert "failed 2 runs (Δ = 0 mm: M = 113 g; Δ = 11.4 mm: M = 14.1 g)" in md
    assert "warning: energy_ratio" in md
    assert set(written) >= ALL_FIGURES  # still drawable from what is there
    # ... and drawn from the ok runs only: a ratio needs its straight twin ok
    with pytest.warns(UserWarning, match="no straight run"):
        fig = figures.energy_ratio(report.load(partial_store))
    points = {ln.get_label(): list(ln.get_xdata()) for ln in figures.data_lines(fig.axes[0])}
    assert points == {"Δ = 11.4 mm": [678.0], "Δ = 40.5 mm": [14.1]}
    close(fig)
    csv = pd.read_csv(tmp_path / "summary.csv")
    assert len(csv) == 8 and (csv["status"] == "failed").sum() == 2
    twin = csv[(csv["offset_mm"] == 40.5) & (csv["striker_mass_g"] == 113)]
    assert twin["energy_ratio"].isna().all()  # its straight run failed
    assert csv.loc[csv["status"] == "failed", "error"].eq(FAILED_ERROR).all()


def test_report_on_a_straight_only_store_skips_the_curved_figures(tmp_path):
    store = make_store(tmp_path / "straight.h5", (0.0,), MASSES)
    written = report.write_report(store, tmp_path / "out")
    drawn = {"force_profiles", "force_maps", "transmitted_energy"}
    assert drawn <= set(written) and not (ALL_FIGURES - drawn) & set(written)
    md = (tmp_path / "out" / "report.md").read_text()
    assert md.count("*Not drawn: no curved runs") == 3


def test_report_on_an_empty_store(tmp_path):
    with StoreWriter(tmp_path / "empty.h5"):
        pass
    written = report.write_report(tmp_path / "empty.h5", tmp_path / "out")
    assert not ALL_FIGURES & set(written)
    md = (tmp_path / "out" / "report.md").read_text()
    assert "0 run(s) stored" in md and md.count("*Not drawn") == len(ALL_FIGURES)
    assert list(pd.read_csv(written["summary"]).columns[:3]) == ["run_id", "offset_mm",
                                                                  "striker_mass_g"]


def test_cli_report_show_and_export(partial_store, tmp_path):
    runner = CliRunner()
    rep = runner.invoke(cli, ["report", str(partial_store), "-o", str(tmp_path / "r")])
    assert rep.exit_code == 0, rep.output
    assert f"report: {tmp_path / 'r' / 'report.md'}" in rep.output
    assert "warning: energy_ratio: no straight run" in rep.output
    md = (tmp_path / "r" / "report.md").read_text()
    assert "9 run(s) planned, 8 stored (6 ok, 2 failed), 1 missing" in md

    shown = runner.invoke(cli, ["show", str(partial_store)])
    assert shown.exit_code == 0, shown.output
    assert "Ψ̄ µJ" in shown.output and shown.output.count("failed") >= 4  # 2 rows + 2 lines
    assert FAILED_ERROR in shown.output and "missing at Δ = 40.5 mm" in shown.output

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = report.summary_table(Store(partial_store))
    failed_id = table.loc[table["status"] == "failed", "run_id"].iloc[0]
    one = runner.invoke(cli, ["show", str(partial_store), failed_id])
    assert one.exit_code == 0 and f"error: {FAILED_ERROR}" in one.output
    assert "histories: none stored" in one.output
    bad = runner.invoke(cli, ["export", str(partial_store), failed_id, "--csv",
                              str(tmp_path / "new" / "f.csv")])
    assert bad.exit_code == 2 and "stores no time histories" in bad.output
    assert not (tmp_path / "new").exists()  # the folder was made before the refusal


def test_export_csv_round_trips_the_arrays(full_store, tmp_path):
    s = Store(full_store)
    table = report.summary_table(s)
    rid = table.query("offset_mm == 40.5 and striker_mass_g == 14.1")["run_id"].iloc[0]
    result = CliRunner().invoke(cli, ["export", str(full_store), rid, "--csv",
                                      str(tmp_path / "run.csv")])
    assert result.exit_code == 0, result.output
    run = s.run(rid)
    fast = pd.read_csv(tmp_path / "run.csv")
    assert list(fast.columns[:3]) == ["t [s]", "sensor_force [N]", "striker_force [N]"]
    for name in ("t", "sensor_force", "striker_force", "energy_error"):
        col = f"{name} [{run.units[name]}]"
        np.testing.assert_array_equal(fast[col].to_numpy(), run.arrays[name])
    slow = pd.read_csv(tmp_path / "run.t_guide.csv")
    assert list(slow.columns) == ["t_guide [s]", "guide_deflection [m]"]
    np.testing.assert_array_equal(slow["t_guide [s]"].to_numpy(), run.arrays["t_guide"])
    np.testing.assert_array_equal(slow["guide_deflection [m]"].to_numpy(),
                                  run.arrays["guide_deflection"])
    assert "guide_deflection [m]" not in fast.columns
    assert str(tmp_path / "run.t_guide.csv") in result.output


def test_export_expands_2d_histories(tmp_path):
    from granchain.config import build_config
    from granchain.models.base import RunResult
    from granchain.sweep import scene_meta

    scene = build_config({"name": "x", "offsets": ["0 mm"],
                          "striker": {"masses": ["14.1 g"]}}).scenes[0]
    t = np.linspace(0, 1e-3, 5)
    forces = np.arange(15.0).reshape(5, 3)
    res = RunResult(run_id=scene.run_id, model="chain1d", status="ok",
                    histories={"t": t, "sensor_force": forces[:, -1].copy(),
                               "contact_forces": forces},
                    units={"t": "s", "sensor_force": "N", "contact_forces": "N"},
                    time_bases={"sensor_force": "t", "contact_forces": "t"})
    with StoreWriter(tmp_path / "s.h5") as w:
        w.write(res, scene.to_json(), "{}", scene_meta(scene))
    (path,) = export_csv(tmp_path / "s.h5", scene.run_id, tmp_path / "e.csv")
    df = pd.read_csv(path)
    assert list(df.columns) == ["t [s]", "sensor_force [N]", "contact_forces[0] [N]",
                                "contact_forces[1] [N]", "contact_forces[2] [N]"]
    np.testing.assert_array_equal(df.iloc[:, 2:].to_numpy(), forces)


def test_completeness_lines_group_failures_by_error():
    failed = pd.DataFrame({"run_id": ["a", "b", "c"], "offset_mm": [11.4, 11.4, 40.5],
                           "striker_mass_g": [14.1, 678.0, 14.1],
                           "error": ["boom", "boom", "other\n  trace"]})
    missing = pd.DataFrame({"run_id": ["d"], "offset_mm": [40.5], "striker_mass_g": [678.0]})
    c = Completeness(["paper"], 6, 5, 2, failed, missing)
    lines = c.lines()
    assert lines[0] == "config paper: 6 run(s) planned, 5 stored (2 ok, 3 failed), 1 missing."
    assert "missing at Δ = 40.5 mm: M = 678 g" in lines
    assert "failed 2 runs (Δ = 11.4 mm: M = 14.1, 678 g): boom" in lines
    assert "failed c (Δ = 40.5 mm, M = 14.1 g): other trace" in lines
    assert not c.is_complete


def test_a_store_with_two_numerics_versions_is_reported_by_the_newest(tmp_path, monkeypatch):
    # A NUMERICS_VERSION bump changes every run id: a sweep resumed into an old store adds
    # each scene again. The report and show must use one version, the newest, and say so.
    import granchain.scene
    import granchain.store

    path = tmp_path / "two.h5"
    current = granchain.scene.NUMERICS_VERSION
    monkeypatch.setattr(granchain.scene, "NUMERICS_VERSION", current - 1)
    monkeypatch.setattr(granchain.store, "NUMERICS_VERSION", current - 1)
    make_store(path, (0.0, 40.5), (14.1, 678.0))
    older_ids = set(Store(path).run_ids())
    monkeypatch.setattr(granchain.scene, "NUMERICS_VERSION", current)
    monkeypatch.setattr(granchain.store, "NUMERICS_VERSION", current)
    make_store(path, (0.0, 40.5), (14.1, 678.0))
    store = Store(path)
    assert len(store.run_ids()) == 8 and len(older_ids) == 4
    data = report.load(path)
    assert len(data.table) == 4 and not set(data.table["run_id"]) & older_ids
    assert data.completeness.is_complete  # the current matrix, complete
    assert older_numerics_note(4) in data.completeness.lines()
    curved = data.table[data.table["offset_mm"] > 0]
    assert curved["energy_ratio"].notna().all()  # each paired with its own version's twin
    out = CliRunner().invoke(cli, ["show", str(path)])
    assert out.exit_code == 0 and older_numerics_note(4) in out.output


def test_derived_values_of_an_older_analysis_version_are_recomputed(tmp_path):
    # A run stored by an older analysis (another definition, or a quantity it did not have)
    # is reported with the values of this one, computed again from its stored histories.
    import h5py

    from granchain.quantities import ANALYSIS_VERSION
    from granchain.store import _group_attrs, run_digest

    path = make_store(tmp_path / "old.h5", (0.0, 40.5), (14.1, 678.0))
    fresh = report.summary_table(Store(path)).set_index("run_id")
    assert fresh.attrs["recomputed"] == {}
    with h5py.File(path, "r+") as f:
        old = sorted(f["runs"])[:2]
        for rid in old:
            g = f["runs"][rid]
            g.attrs["energy_J"] = 2 * g.attrs["energy_J"]  # what another definition gave
            del g.attrs["peak_time_s"]  # a quantity the older analysis did not have
        del f["runs"][old[0]].attrs["analysis_version"]  # stored before it was recorded: 1
        del f["runs"][old[0]].attrs["digest"]  # and before digests (issue 22 item 4)
        f["runs"][old[1]].attrs["analysis_version"] = ANALYSIS_VERSION + 1  # a newer granchain
        newer = f["runs"][old[1]]  # ... digests what it stores
        newer.attrs["digest"] = run_digest(old[1], _group_attrs(newer))
    data = report.load(path)
    table = data.table.set_index("run_id")
    assert table.attrs["recomputed"] == {1: 1, ANALYSIS_VERSION + 1: 1}
    pd.testing.assert_frame_equal(table, fresh)  # every value as this analysis computes it
    note = recomputed_note(table.attrs["recomputed"])
    assert note.startswith("the derived values of 2 stored run(s) come from another analysis")
    assert note in data.completeness.lines()

    runner = CliRunner()
    shown = runner.invoke(cli, ["show", str(path)])
    assert shown.exit_code == 0 and note in shown.output
    one = runner.invoke(cli, ["show", str(path), old[1]])
    assert one.exit_code == 0, one.output
    energy = fresh.loc[old[1], "energy_J"]
    assert f"  energy_J: {energy:.6g} J\n" in one.output
    assert f"  peak_time: {fresh.loc[old[1], 'peak_time_ms']:.6g} ms\n" in one.output
    assert "note: the derived values of 1 stored run(s)" in one.output
    # the store itself still holds what was stored
    assert Store(path).run(old[1]).attrs["energy_J"] == 2 * energy


def test_runs_of_an_older_run_id_version_are_left_out(tmp_path):
    import h5py

    path = make_store(tmp_path / "ids.h5", (0.0,), (14.1, 678.0))
    with h5py.File(path, "r+") as f:
        newer, older = sorted(f["runs"])
        assert f["runs"][newer].attrs["run_id_version"] == 2  # what this code records
        del f["runs"][older].attrs["run_id_version"]  # written before it was: version 1
        del f["runs"][older].attrs["digest"]  # and before digests (issue 22 item 4)
    kept, left_out = newest_numerics(Store(path).run_attrs())
    assert list(kept) == [newer] and left_out == 1
    data = report.load(path)
    assert list(data.table["run_id"]) == [newer]
    assert older_numerics_note(1) in data.completeness.lines()


def _yield(contact: str, p0: str, material: str, onset: str, factor: float, strength: str
           ) -> str:
    """A yield-onset warning as models.base words it."""
    return (f"{contact} contact: Hertz peak pressure p0 = {p0} passes the onset of yield of "
            f"{material}, {onset} = {factor:.3g} x its yield strength {strength}: plastic, "
            "outside the elastic Hertz law")


def test_report_lists_the_runs_warnings_grouped(tmp_path):
    """issue 13 (warnings plumbing): report.md says how many runs carry warnings and lists
    each warning once: those that differ only in their numbers merged (numbers as ranges),
    one line per contact type, with the runs each is on."""
    steel = ("steel_440c", "3.02 GPa", 1.59, "1.9 GPa")
    ptfe = ("ptfe", "18.2 MPa", 1.82, "10 MPa")
    stored = {
        (0.0, 113.0): [_yield("bead_bead", "3.52 GPa", *steel)],
        (0.0, 678.0): [_yield("bead_bead", "5.06 GPa", *steel)],
        (40.5, 678.0): [_yield("bead_bead", "4.91 GPa", *steel),
                        _yield("bead_guide", "71.2 MPa", *ptfe)],
        (11.4, 14.1): ["striker.masses: 14.1 g is lighter than the lightest striker of the "
                       "paper"],
    }
    path = make_store(tmp_path / "warn.h5", OFFSETS, MASSES, warnings=stored)
    written = report.write_report(path, tmp_path / "out")
    md = written["report"].read_text()
    table = report.summary_table(Store(path)).set_index(["offset_mm", "striker_mass_g"])
    rid = table.loc[(11.4, 14.1), "run_id"]
    assert "- 4 of 9 stored run(s) carry warnings.\n" in md
    section = md[md.index("## Warnings"):md.index("## Figures")]
    assert section.splitlines()[4:7] == [
        "- bead_bead contact: Hertz peak pressure p0 = 3.52–5.06 GPa passes the onset of "
        "yield of steel_440c, 3.02 GPa = 1.59 x its yield strength 1.9 GPa: plastic, outside "
        "the elastic Hertz law; on 3 runs (Δ = 0 mm: M = 113, 678 g; Δ = 40.5 mm: M = 678 g)",
        "- striker.masses: 14.1 g is lighter than the lightest striker of the paper; on "
        f"{rid} (Δ = 11.4 mm, M = 14.1 g)",
        "- bead_guide contact: Hertz peak pressure p0 = 71.2 MPa passes the onset of yield "
        "of ptfe, 18.2 MPa = 1.82 x its yield strength 10 MPa: plastic, outside the elastic "
        f"Hertz law; on {table.loc[(40.5, 678.0), 'run_id']} (Δ = 40.5 mm, M = 678 g)"]
    csv = pd.read_csv(written["summary"]).set_index(["offset_mm", "striker_mass_g"])
    assert csv.loc[(40.5, 678.0), "n_warnings"] == 2 and csv["n_warnings"].sum() == 5
    clean = report.write_report(make_store(tmp_path / "clean.h5", (0.0,), (14.1,)),
                                tmp_path / "clean")
    text = clean["report"].read_text()
    assert "- no stored run carries a warning.\n" in text and "## Warnings" not in text


def test_runs_where_merges_offsets_with_the_same_masses():
    """issue 13 (warnings plumbing): a warning on many runs names them compactly: offsets
    whose masses agree share one entry, variants apart."""
    from granchain.report.data import runs_where

    rows = pd.DataFrame({"run_id": list("abcdef"),
                         "offset_mm": [0.0, 0.0, 11.4, 11.4, 40.5, 40.5],
                         "striker_mass_g": [113.0, 678.0, 113.0, 678.0, 678.0, 678.0],
                         "variant": ["", "", "", "", "", "contact.alpha_n = 0.05"]})
    assert runs_where(rows) == ("6 runs (Δ = 0, 11.4 mm: M = 113, 678 g; Δ = 40.5 mm: "
                                "M = 678 g; Δ = 40.5 mm, contact.alpha_n = 0.05: M = 678 g)")
    assert runs_where(rows.iloc[[5]]) == "f (Δ = 40.5 mm, M = 678 g, contact.alpha_n = 0.05)"
