"""Reports over any axis (issue 16 item 2) and the ensembles' error bars and bands (item 3,
report side), on synthetic stores: no simulation, known signals (tests/helpers_store.py)."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from granchain import quantities, report
from granchain.config import build_config
from granchain.errors import GranchainError
from granchain.quantities import AnalysisInputs
from granchain.report import figures
from granchain.report.axes import display_unit, make_view
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.helpers_store import make_store, raw_config, synthetic_result

matplotlib.use("Agg")

MODULUS = "materials.ptfe.youngs_modulus"
MODULI = (0.5e9, 5e9)  # Pa: a decade
OFFSETS = (0.0, 11.4, 40.5)  # mm
MASSES = (14.1, 678.0)  # g


def straight_scale(modulus: float) -> float:
    """Force factor of every run at this guide modulus (the straight ones' too)."""
    return 1.0 + 0.1 * math.log10(modulus / 1e9)


def curved_scale(modulus: float) -> float:
    """Further force factor of the curved runs: stiffer guides pass more of the wave."""
    return 1.0 / (1.0 + 2e8 / modulus)


def study_store(path: Path, extra: dict | None = None) -> Path:
    """Every (modulus, offset, mass) of the study, written as a sweep of a matrix: axis
    value in the run's ``axes`` attribute; the force scaled by the modulus' factors (so
    Ψ̄ by their 5/3 power: the arrival and window keep their place)."""
    with StoreWriter(path) as writer:
        for modulus in MODULI:
            raw = raw_config(OFFSETS, MASSES, {"materials": {"ptfe": {
                "youngs_modulus": modulus}}, **(extra or {})})
            for scene in build_config(raw).scenes:
                result = synthetic_result(scene)
                factor = straight_scale(modulus) * (curved_scale(modulus) if scene.offset
                                                    else 1.0)
                result.histories["sensor_force"] = result.histories["sensor_force"] * factor
                result.derived = quantities.derive(result.histories,
                                                   AnalysisInputs.of_scene(scene), result.model)
                meta = scene_meta(scene) | {"axes": json.dumps({MODULUS: modulus}),
                                            "sample": -1}
                writer.write(result, scene.to_json(), json.dumps(raw, sort_keys=True), meta)
    return path


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return study_store(tmp_path_factory.mktemp("axes") / "modulus.h5")


@pytest.fixture(scope="module")
def table(store):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return report.load(store).table


def lines_of(ax) -> dict[str, tuple[list, list]]:
    return {ln.get_label(): (list(ln.get_xdata()), list(ln.get_ydata()))
            for ln in figures.data_lines(ax)}


def energy_at(table: pd.DataFrame, modulus: float, offset: float, mass: float) -> float:
    row = table[(table[MODULUS] == modulus) & (table["offset_mm"] == offset)
                & (table["striker_mass_g"] == mass)]
    assert len(row) == 1
    return float(row["energy_J"].iloc[0])


def test_axis_column_and_sample_in_the_summary(store, table, tmp_path):
    """issue 16 item 2: the matrix axis is a summary column named by its dotted key (SI)
    in summary.csv, with ``sample`` -1 outside an ensemble; runs at other axis values are
    study points, not parameter variants."""
    data = report.load(store)
    assert not data.variants.many and data.variants.keys == ()
    written = report.write_report(store, tmp_path / "rep")
    csv = pd.read_csv(written["summary"])
    assert sorted(set(csv[MODULUS])) == list(MODULI)
    assert (csv["sample"] == -1).all()
    assert list(csv.columns[-2:]) == [MODULUS, "sample"]
    assert "ensemble" not in written


def test_x_series_facet_put_each_point_in_its_series(store, table):
    """issue 16 item 2: --x modulus --series offset --facet striker.mass: one panel per
    mass, one line per offset, x the moduli in GPa (exact), y each run's Ψ̄."""
    data = report.load(store, x=MODULUS, series="offset", facet="striker.mass")
    fig = figures.transmitted_energy(data)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["M = 14.1 g", "M = 678 g"]
    assert panels[0].get_xlabel() == f"{MODULUS} (GPa)" and panels[0].get_xscale() == "log"
    for ax, mass in zip(panels, MASSES, strict=True):
        got = lines_of(ax)
        assert list(got) == ["straight (Δ = 0)", "Δ = 11.4 mm", "Δ = 40.5 mm"]
        for (x, y), offset in zip(got.values(), OFFSETS, strict=True):
            assert x == [0.5, 5.0]
            assert y == [energy_at(table, e, offset, mass) for e in MODULI]
    plt.close(fig)


def test_keys_left_over_split_the_series(store, table):
    """issue 16 item 2: without a facet the striker mass, which varies too, splits each
    offset's line in two (a line style each), so no line joins two masses."""
    data = report.load(store, x=MODULUS)
    assert data.view.series.key == "offset"
    fig = figures.max_deflection(data)
    (ax,) = fig.axes
    drawn = figures.data_lines(ax)
    assert [ln.get_label() for ln in drawn] == [
        "Δ = 11.4 mm, M = 14.1 g", "Δ = 11.4 mm, M = 678 g",
        "Δ = 40.5 mm, M = 14.1 g", "Δ = 40.5 mm, M = 678 g"]
    assert [ln.get_linestyle() for ln in drawn] == ["-", "--", "-", "--"]
    rows = table[(table["offset_mm"] == 40.5) & (table["striker_mass_g"] == 678.0)]
    np.testing.assert_array_equal(drawn[3].get_ydata(), rows["max_deflection_mm"])
    plt.close(fig)


def test_energy_ratio_pairs_each_run_with_the_straight_run_of_its_modulus(store, table):
    """issue 16 item 2: the curved run at modulus E is over the straight run at E (and its
    mass): the ratio of the ratios at the two moduli is exactly the curved factor's 5/3
    power; a straight run of the other modulus would add straight_scale's."""
    data = report.load(store, x=MODULUS, series="offset", facet="striker.mass")
    fig = figures.energy_ratio(data)
    expected = (curved_scale(MODULI[1]) / curved_scale(MODULI[0])) ** (5 / 3)
    wrong = expected * (straight_scale(MODULI[1]) / straight_scale(MODULI[0])) ** (5 / 3)
    assert abs(wrong / expected - 1) > 0.1
    for ax, mass in zip(fig.axes, MASSES, strict=True):
        got = lines_of(ax)
        assert list(got) == ["Δ = 11.4 mm", "Δ = 40.5 mm"]
        for (x, ratio), offset in zip(got.values(), OFFSETS[1:], strict=True):
            assert x == [0.5, 5.0]
            assert ratio == pytest.approx(
                [energy_at(table, e, offset, mass) / energy_at(table, e, 0.0, mass)
                 for e in MODULI], rel=1e-15)
            assert ratio[1] / ratio[0] == pytest.approx(expected, rel=1e-10)
    plt.close(fig)


def test_along_the_offset_the_ratio_starts_at_the_straight_run(store):
    """issue 16 item 2: --x offset --series modulus: x the offsets in mm, the straight run
    at ratio 1, one series per modulus labelled in GPa, the mass splitting them."""
    data = report.load(store, x="offset", series=MODULUS)
    fig = figures.energy_ratio(data)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "offset Δ (mm)" and ax.get_xscale() == "linear"
    got = lines_of(ax)
    assert list(got) == [f"{MODULUS} = 0.5 GPa, M = 14.1 g", f"{MODULUS} = 0.5 GPa, M = 678 g",
                         f"{MODULUS} = 5 GPa, M = 14.1 g", f"{MODULUS} = 5 GPa, M = 678 g"]
    for x, ratio in got.values():
        assert x == list(OFFSETS) and ratio[0] == 1.0 and ratio[2] < ratio[1] < 1.0
    plt.close(fig)


def test_default_view_draws_the_paper_figures(tmp_path):
    """issue 16 item 2: without options the figures are today's for the paper-shaped
    matrix: striker mass along a log x in g, one series per offset in the offsets' colours
    (straight black), solid lines with circles, the summary's values."""
    path = make_store(tmp_path / "paper.h5", (0.0, 11.4, 24.1, 40.5), (14.1, 56.5, 678.0))
    data = report.load(path)
    assert (data.view.x.key, data.view.series.key, data.view.facet) == (
        "striker.mass", "offset", None)
    for name, offsets in (("transmitted_energy", (0.0, 11.4, 24.1, 40.5)),
                          ("energy_ratio", (11.4, 24.1, 40.5)),
                          ("max_deflection", (11.4, 24.1, 40.5))):
        fig = figures.FUNCTIONS[name](data)
        (ax,) = fig.axes
        assert ax.get_xlabel() == "striker mass M (g)" and ax.get_xscale() == "log"
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [
            "straight (Δ = 0)" if o == 0 else f"Δ = {o:g} mm" for o in offsets]
        for ln, offset in zip(figures.data_lines(ax), offsets, strict=True):
            rows = data.ok[data.ok["offset_mm"] == offset].sort_values("striker_mass_g")
            column = {"transmitted_energy": "energy_J", "energy_ratio": "energy_ratio",
                      "max_deflection": "max_deflection_mm"}[name]
            assert list(ln.get_xdata()) == [14.1, 56.5, 678.0]
            assert list(ln.get_ydata()) == list(rows[column])
            assert ln.get_color() == figures.colour(data, offset)
            assert (ln.get_linestyle(), ln.get_marker()) == ("-", "o")
        plt.close(fig)
    assert figures.colour(data, 0.0) == "black"


def test_variants_become_series_of_their_key(tmp_path):
    """issue 16 item 2: two parameter variants (contact.alpha_n) are one series each with
    --series contact.alpha_n, labelled by the key; each ratio over its own variant's
    straight run."""
    path = make_store(tmp_path / "two.h5", (0.0, 40.5), (14.1, 678.0))
    make_store(path, (0.0, 40.5), (14.1, 678.0), extra={"contact": {"alpha_n": 0.05}})
    data = report.load(path, series="contact.alpha_n")
    fig = figures.energy_ratio(data)
    (ax,) = fig.axes
    got = lines_of(ax)
    assert list(got) == ["contact.alpha_n = 0.01", "contact.alpha_n = 0.05"]
    for (x, y), alpha in zip(got.values(), (0.01, 0.05), strict=True):
        rows = data.ok[(data.ok["contact.alpha_n"] == alpha) & (data.ok["offset_mm"] == 40.5)]
        assert x == [14.1, 678.0] and y == list(rows.sort_values("striker_mass_g")[
            "energy_ratio"])
    plt.close(fig)


@pytest.mark.parametrize("options, message", [
    ({"x": "materials.ptfe.density"},
     "--x 'materials.ptfe.density' is not a key of this store's runs; available: offset, "
     f"striker.mass, {MODULUS}"),
    ({"series": "beads.count"},
     "--series 'beads.count' is not a key of this store's runs; available: offset, "
     f"striker.mass, {MODULUS}"),
    ({"x": ""},  # an empty key: it drew the default
     f"--x '' is not a key of this store's runs; available: offset, striker.mass, {MODULUS}"),
    ({"x": MODULUS, "facet": "materials.ptfe.youngs_modulus"},
     f"--x and --facet name the same key '{MODULUS}'; give each option another key"),
])
def test_bad_keys_are_one_line_naming_the_available_ones(store, options, message):
    """issue 16 item 2: a key the runs do not have (or one key twice) is one line naming
    the store, the option, the key and the keys there are; the CLI exits 2 with it."""
    with pytest.raises(GranchainError) as err:
        report.load(store, **options)
    assert str(err.value) == f"{store}: {message}"
    args = [f"--{k}={v}" for k, v in options.items()]
    result = CliRunner().invoke(cli, ["report", str(store), *args, "-o", "unused"])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [f"granchain: error: {store}: {message}"]


def test_display_units_take_the_prefix_of_their_values():
    """issue 16 item 2: a key is shown in its SI unit with the prefix of its values."""
    assert display_unit("Pa", [5e8, 5e9]) == (1e-9, "GPa")
    assert display_unit("Pa", [2e6, 3e8]) == (1e-6, "MPa")
    assert display_unit("m", [0.0, 0.0405]) == (1e3, "mm")
    assert display_unit("kg", [0.0141, 0.678]) == (1e3, "g")
    assert display_unit("", [0.01, 0.05]) == (1.0, "")


def ensemble_rows(table: pd.DataFrame) -> pd.DataFrame:
    """A synthetic ensemble table: one row per (modulus, offset, mass) scene group, each
    quantity's mean, sd and 5 %/95 % quantiles as granchain.study.ensemble gives them."""
    rng = np.random.default_rng(7)
    base = table[["offset_mm", "striker_mass_g", MODULUS]].copy()
    out = base.reset_index(drop=True)
    for column in ("energy_J", "energy_ratio", "max_deflection_mm"):
        mean = table[column].to_numpy() * (1 + 0.01 * rng.standard_normal(len(out)))
        sd = np.abs(mean) * rng.uniform(0.01, 0.05, len(out))
        out[f"{column}_mean"], out[f"{column}_sd"] = mean, sd
        out[f"{column}_q05"], out[f"{column}_q95"] = mean - 1.7 * sd, mean + 1.6 * sd
    out["n_samples"] = 16
    return out


def test_ensemble_means_error_bars_and_bands_are_the_table_values(store, table):
    """issue 16 item 3: an ensemble's figures draw each quantity's mean (the line), its
    sd (error bars: mean ± sd) and its 5-95 % band (shaded), each equal to the ensemble
    table's values."""
    data = report.load(store, x=MODULUS, series="offset", facet="striker.mass")
    ens = ensemble_rows(data.ok)
    data = dataclasses.replace(data, ensemble=ens, view=make_view(
        ens, data.table.attrs["study_keys"], "store", MODULUS, "offset", "striker.mass"))
    fig = figures.max_deflection(data)
    for ax, mass in zip(fig.axes, MASSES, strict=True):
        lines = figures.data_lines(ax)
        bars = [c for c in ax.containers if c.get_label() == "_sd"]
        bands = [c for c in ax.collections if c.get_label() == "_band"]
        assert len(lines) == len(bars) == len(bands) == 2
        for ln, bar, band, offset in zip(lines, bars, bands, OFFSETS[1:], strict=True):
            rows = ens[(ens["offset_mm"] == offset) & (ens["striker_mass_g"] == mass)
                       ].sort_values(MODULUS)
            mean, sd = rows["max_deflection_mm_mean"], rows["max_deflection_mm_sd"]
            assert list(ln.get_xdata()) == [0.5, 5.0] and list(ln.get_ydata()) == list(mean)
            (segments,) = [c.get_segments() for c in bar.lines[2]]
            np.testing.assert_array_equal([s[:, 1] for s in segments],
                                          np.column_stack([mean - sd, mean + sd]))
            vertices = band.get_paths()[0].vertices
            for x, lo, hi in zip([0.5, 5.0], rows["max_deflection_mm_q05"],
                                 rows["max_deflection_mm_q95"], strict=True):
                at = vertices[np.isclose(vertices[:, 0], x)][:, 1]
                assert lo in at and hi in at
    plt.close(fig)


SAMPLES = 8
UNCERTAINTY = {"samples": SAMPLES, "sampling": "sobol", "seed": 5, "inputs": {
    "striker.masses": {"normal": ["nominal", "5 %"]},
    "offsets": {"normal": ["nominal", "2 mm"]},
    "contact.alpha_n": {"uniform": [0.005, 0.02]}}}


def ensemble_store(path: Path, leave_out_sample: int | None = None) -> Path:
    """An ensemble as a sweep stores it: the scenes of a config with an ``uncertainty:``
    section (striker mass, offset and damping drawn; common random numbers), synthetic runs
    (their pulse follows the drawn mass and offset), optionally without one sample."""
    raw = raw_config((0.0, 40.5), MASSES, {"uncertainty": UNCERTAINTY})
    with StoreWriter(path) as writer:
        for scene in build_config(raw).scenes:
            if scene.sample == leave_out_sample:
                continue
            warned = [f"bead_guide contact: p0 = {20 + scene.striker.mass:.4f} MPa"] \
                if scene.offset > 0 else []
            writer.write(synthetic_result(scene), scene.to_json(),
                         json.dumps(raw, sort_keys=True), scene_meta(scene), warnings=warned)
    return path


def test_an_ensemble_is_summarized_per_scene_with_the_ratio_per_sample(tmp_path):
    """issue 16 item 3: summary.csv keeps one row per run (sample, drawn columns), the
    ensemble table one per scene at its nominal offset and mass; the energy ratio's mean is
    the mean of the per-sample ratios (curved sample k over straight sample k, the same
    drawn mass), not the ratio of the means; the figures draw those means."""
    path = ensemble_store(tmp_path / "ens.h5")
    data = report.load(path)
    assert data.variants.keys == ()  # the draws make samples, not variants
    written = report.write_report(path, tmp_path / "rep")
    runs = pd.read_csv(written["summary"])
    ens = pd.read_csv(written["ensemble"])
    assert len(runs) == 2 * len(MASSES) * SAMPLES
    assert sorted(set(runs["sample"])) == list(range(SAMPLES))
    assert runs["contact.alpha_n"].nunique() == SAMPLES
    # drawn offsets and masses: each group at its nominal point
    assert runs.loc[runs["offset_mm"] > 0, "offset_mm"].nunique() == SAMPLES
    assert list(ens[["offset_mm", "striker_mass_g"]].itertuples(index=False, name=None)) == [
        (0.0, 14.1), (0.0, 678.0), (40.5, 14.1), (40.5, 678.0)]
    assert (ens["n_samples"] == SAMPLES).all()
    energy = dict(zip(runs["run_id"], runs["energy_J"], strict=True))
    runs["nominal_g"] = [min(MASSES, key=lambda m, v=v: abs(m - v))
                         for v in runs["striker_mass_g"]]
    for mass in MASSES:
        curved = runs[(runs["offset_mm"] > 0) & (runs["nominal_g"] == mass)]
        assert sorted(curved["sample"]) == list(range(SAMPLES))
        straight = [energy[key] for key in curved["match_key"]]  # sample k's partner
        partner = runs.set_index("run_id").loc[curved["match_key"]]
        assert list(partner["sample"]) == list(curved["sample"])
        assert list(partner["offset_mm"]) == [0.0] * SAMPLES
        per_sample = curved["energy_J"].to_numpy() / np.array(straight)
        row = ens[(ens["offset_mm"] == 40.5) & (ens["striker_mass_g"] == mass)].iloc[0]
        assert row["energy_ratio_mean"] == pytest.approx(per_sample.mean(), rel=1e-12)
        assert row["energy_ratio_sd"] == pytest.approx(per_sample.std(ddof=1), rel=1e-9)
        assert row["energy_ratio_q05"] == pytest.approx(np.quantile(per_sample, 0.05))
        ratio_of_means = curved["energy_J"].mean() / np.mean(straight)
        assert abs(row["energy_ratio_mean"] / ratio_of_means - 1) > 1e-6
    fig = figures.energy_ratio(data)
    (ax,) = fig.axes
    ((x, y),) = lines_of(ax).values()
    assert x == list(MASSES)
    assert y == list(data.ensemble[data.ensemble["offset_mm"] == 40.5]["energy_ratio_mean"])
    plt.close(fig)
    md = written["report"].read_text()
    row = ens.iloc[3]
    assert (f"| 40.5 | 678 | {SAMPLES} | {row['energy_J_mean'] * 1e6:.1f} ± "
            f"{row['energy_J_sd'] * 1e6:.1f} [{row['energy_J_q05'] * 1e6:.1f}, "
            f"{row['energy_J_q95'] * 1e6:.1f}] | {row['energy_ratio_mean']:.3f} ± ") in md


def test_a_partial_ensemble_lists_its_missing_runs_by_sample(tmp_path):
    """issue 16 item 3: an ensemble stopped before its last sample says so by sample, its
    groups count the samples they have, and its warnings name the nominal points."""
    path = ensemble_store(tmp_path / "part.h5", leave_out_sample=SAMPLES - 1)
    data = report.load(path)
    assert data.completeness.lines()[:2] == [
        f"config synthetic: {4 * SAMPLES} run(s) planned, {4 * (SAMPLES - 1)} stored "
        f"({4 * (SAMPLES - 1)} ok, 0 failed), 4 missing.",
        f"missing by ensemble sample (runs missing): {SAMPLES - 1} (4)"]
    assert (data.ensemble["n_samples"] == SAMPLES - 1).all() and len(data.ensemble) == 4
    # the samples' warnings named by their nominal points, not by each drawn point
    (group,) = data.warning_groups()
    assert group.line().endswith(f"; on {2 * (SAMPLES - 1)} runs (Δ = 40.5 mm: M = 14.1, "
                                 "678 g)")


def test_a_saltelli_store_gets_its_sobol_indices_in_the_report(tmp_path):
    """issue 16 item 3 (report side of item 4): write_report of a store with a Saltelli
    design writes the Sobol' indices (granchain.report.sensitivity) beside the figures and
    shows them in report.md: per point and quantity, the one uncertain input's indices."""
    raw = raw_config((0.0, 40.5), (113.0,), {
        "sensitivity": {"method": "sobol", "samples": 4},
        "uncertainty": {"seed": 2, "inputs": {"striker.masses": {"normal": ["nominal", "5 %"]}}}})
    path = tmp_path / "sobol.h5"
    with StoreWriter(path) as writer:
        for scene in build_config(raw).scenes:
            writer.write(synthetic_result(scene), scene.to_json(),
                         json.dumps(raw, sort_keys=True), scene_meta(scene))
    written = report.write_report(path, tmp_path / "rep")
    indices = pd.read_csv(written["sensitivity"])
    assert set(indices["input"]) == {"striker.masses"}
    assert sorted(zip(indices["offset_mm"], indices["quantity"], strict=True)) == sorted(
        [(0.0, "energy_J"), (0.0, "peak_force_N"), (40.5, "energy_J"),
         (40.5, "energy_ratio"), (40.5, "max_deflection_m"), (40.5, "peak_force_N")])
    assert np.isfinite(indices[["S1", "ST"]].to_numpy()).all()
    charts = [name for name in written if name.startswith("sensitivity_")]
    assert charts and all(written[name].exists() for name in charts)
    md = written["report"].read_text()
    assert "## Sensitivity" in md
    assert all(f"![{name}]({written[name].name})" in md for name in charts)


def test_options_that_leave_no_key_for_the_series_are_one_line(tmp_path):
    """On runs differing in offset and striker mass only, --facet takes one and --x the
    other: no key was left for the series and make_view died of StopIteration (a
    traceback). Now one line naming what each option took, exit 2, nothing written."""
    store = make_store(tmp_path / "classic.h5", (0.0, 40.5), (14.1, 678.0))
    for options, taken in (({"facet": "striker.mass"}, "--facet striker.mass, --x offset"),
                           ({"facet": "offset", "x": "striker.mass"},
                            "--x striker.mass, --facet offset")):
        message = (f"{store}: --series: expected a key the other options leave, got none "
                   f"({taken}; the runs' keys are only offset, striker.mass): leave out "
                   "--facet")
        with pytest.raises(GranchainError) as err:
            report.load(store, **options)
        assert str(err.value) == message
        args = [f"--{k}={v}" for k, v in options.items()]
        out = tmp_path / "r"
        result = CliRunner().invoke(cli, ["report", str(store), *args, "-o", str(out)])
        assert result.exit_code == 2
        assert result.output.strip().splitlines() == [f"granchain: error: {message}"]
        assert not out.exists()
