"""The model against measured data (issue 17 item 2): each measurement matched to its run by
the scene keys, its quantity recomputed from the stored histories under the data's
conventions, the unmatched listed, the energy ratio over the curved run's straight partner."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from granchain import analysis
from granchain.config import build_config
from granchain.executors import SerialExecutor
from granchain.quantities import AnalysisInputs, derive
from granchain.store import Store
from granchain.sweep import match_key, run_sweep
from granchain.validation.compare import (
    Candidate,
    RunHistories,
    compare_rows,
    compare_with_data,
)
from granchain.validation.data import load_data
from tests.helpers_child import counting
from tests.scenes import make_scene

HEADER = "quantity,offset_mm,striker_mass_g,value,std,unit,source\n"
ROWS = ("peak_force,0,14.1,234,12,N,a\nimpulse,0,14.1,0.0155,0.001,N s,b\n"
        "peak_force,0,678,1301,65,N,c\nimpulse,0,678,0.36,0.02,N s,d\n")


@pytest.fixture(scope="module")
def straight_store(tmp_path_factory):
    """Two straight chain1d runs (the paper's chain, 14.1 g and 678 g strikers)."""
    path = tmp_path_factory.mktemp("store") / "s.h5"
    raw = {"name": "s", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g", "678 g"]},
           "solver": {"model": "chain1d"}}
    run_sweep(build_config(raw), path, SerialExecutor())
    return path


def write(tmp_path, rows: str, sidecar: str | None):
    path = tmp_path / "data.csv"
    path.write_text(HEADER + rows)
    if sidecar is not None:
        path.with_suffix(".yaml").write_text(sidecar)
    else:
        path.with_suffix(".yaml").unlink(missing_ok=True)
    return path


def _by_mass(store_path) -> dict[float, tuple[str, dict, dict]]:
    """striker mass (kg, rounded) -> (run id, attributes, histories) of each stored run."""
    with Store(store_path) as store:
        return {round(attrs["striker_mass_kg"], 6): (rid, attrs, store.run(rid).arrays)
                for rid, attrs in store.run_attrs().items()}


def test_preload_subtract_is_analysis_on_the_histories_minus_f0(straight_store, tmp_path):
    """issue 17 item 2: under the data's `preload: subtract` the peak is the stored peak (of
    F with its preload) minus F(0), and the impulse is the integral of F - F(0) over the
    data's window placed on the run's arrival: recomputed from the histories, not re-run."""
    path = write(tmp_path, ROWS, "analysis: {preload: subtract, window: 1.0 ms, "
                                 "arrival_at: 0.3 ms}\n")
    result = compare_with_data(straight_store, path, tmp_path / "out")
    runs = _by_mass(straight_store)
    for row in result.rows:
        rid, attrs, arrays = runs[round(row.measurement.striker_mass, 6)]
        t, force = arrays["t"], arrays["sensor_force"]
        f0 = force[0]
        assert f0 > 5.0  # the settled chain's weight: subtracting it matters
        assert (row.status, row.run_ids) == ("ok", (rid,))
        if row.measurement.name == "peak_force":
            assert row.model == pytest.approx(attrs["peak_force_N"] - attrs["preload_N"],
                                              rel=1e-13)
        else:
            t_i, t_f = analysis.analysis_window(attrs["arrival_s"], 1.0e-3, 0.3e-3)
            assert row.model == pytest.approx(analysis.impulse(t, force - f0, t_i, t_f),
                                              rel=1e-13)
            assert row.model < attrs["impulse_Ns"] - 0.9e-3 * f0  # F(0) x about 1 ms less
        z = (row.model - row.measurement.value) / row.measurement.std
        assert row.residual == pytest.approx(z, rel=1e-13)


def test_without_conventions_the_stored_values_come_back(straight_store, tmp_path):
    """issue 17 item 2: data without a sidecar is compared under each run's own analysis:
    the recomputed values are the stored ones."""
    result = compare_with_data(straight_store, write(tmp_path, ROWS, None), tmp_path / "out")
    runs = _by_mass(straight_store)
    for row in result.rows:
        _, attrs, _ = runs[round(row.measurement.striker_mass, 6)]
        key = "peak_force_N" if row.measurement.name == "peak_force" else "impulse_Ns"
        assert row.model == pytest.approx(attrs[key], rel=1e-13)


def test_impulse_over_the_whole_record(straight_store, tmp_path):
    """issue 17 item 2: `impulse_window: run` integrates F - F(0) over every sample."""
    result = compare_with_data(straight_store, write(
        tmp_path, "impulse,0,678,0.36,0.02,N s,d\n",
        "analysis: {preload: subtract}\nimpulse_window: run\n"), tmp_path / "out")
    (row,) = result.rows
    _, _, arrays = _by_mass(straight_store)[0.678]
    t, force = arrays["t"], arrays["sensor_force"]
    assert row.model == pytest.approx(np.trapezoid(force - force[0], t), rel=1e-12)


def test_unmatched_measurements_are_listed_not_dropped(straight_store, tmp_path):
    """issue 17 item 2: a measurement with no run keeps its row in the table, with why; the
    printed table lists it."""
    rows = ROWS + "peak_force,40.5,14.1,202,10,N,e\npeak_force,0,99,500,10,N,f\n"
    result = compare_with_data(straight_store, write(tmp_path, rows, None), tmp_path / "out")
    assert [r.status for r in result.rows] == ["ok"] * 4 + ["no run"] * 2
    assert result.rows[4].why == "no run at offset 40.5 mm (the runs have offset 0 mm)"
    assert result.rows[5].why == ("no run at striker 99 g (those at offset 0 mm have striker "
                                  "14.1 g; striker 678 g)")
    with open(tmp_path / "out" / "data_comparison.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["offset_mm"], r["striker_mass_g"], r["status"]) for r in table] == [
        ("0", "14.1", "ok"), ("0", "14.1", "ok"), ("0", "678", "ok"), ("0", "678", "ok"),
        ("40.5", "14.1", "no run"), ("0", "99", "no run")]
    assert table[0]["model"] != "" and table[4]["model"] == ""
    assert "2 measurement(s) not compared:" in result.lines
    assert ("  row 6 (line 7): peak_force at Δ 0 mm, M 99 g: no run: no run at striker 99 g "
            "(those at offset 0 mm have striker 14.1 g; striker 678 g)") in result.lines
    assert [p.name for p in result.files] == [
        "data_comparison.csv", "data_comparison.md", "data_peak_force.png",
        "data_impulse.png", "data_residuals.png"]


# --- the energy ratio and ambiguity, on runs made up from real scenes (no simulation) ---------

T = np.linspace(0.0, 3e-3, 3001)


def _histories(amplitude: float, arrival: float, preload: float = 5.8) -> dict:
    pulse = amplitude * np.exp(-(((T - arrival - 0.2e-3) / 0.1e-3) ** 2))
    return {"t": T, "sensor_force": preload + pulse}


def _candidate(scene, status: str = "ok") -> Candidate:
    return Candidate(scene.run_id, scene.to_dict(), status, match_key(scene))


def test_energy_ratio_over_the_curved_runs_straight_partner(tmp_path):
    """issue 17 item 2: the energy ratio of a measurement is Ψ̄ of the matched curved run
    over Ψ̄ of its straight partner (the run its match_key names), both under the data's
    conventions; a straight run of another striker is not its partner."""
    curved = make_scene({"solver.model": "dem2d", "guides.rigid": True}, mass=14.1e-3,
                        offset=4e-3)
    straight = curved.replace(offset=0.0)
    other = make_scene({"solver.model": "dem2d", "guides.rigid": True}, mass=678e-3)
    runs = {curved.run_id: _histories(150.0, 0.5e-3), straight.run_id: _histories(220.0, 0.4e-3),
            other.run_id: _histories(900.0, 0.3e-3)}

    def read(run_id):
        scene = {s.run_id: s for s in (curved, straight, other)}[run_id]
        return RunHistories(runs[run_id], scene.to_json(), "dem2d")

    candidates = [_candidate(s) for s in (curved, straight, other)]
    for sidecar, preload in (("analysis: {preload: subtract}\n", "subtract"), (None, "keep")):
        data = load_data(write(tmp_path, "energy_ratio,4,14.1,0.7,0.05,1,x\n", sidecar))
        (row,) = compare_rows(data, candidates, read)
        energies = []
        for scene in (curved, straight):
            inputs = AnalysisInputs.of_scene(scene)
            inputs = type(inputs)(**{**inputs.__dict__, "preload": preload})
            energies.append(derive(runs[scene.run_id], inputs)["energy_J"])
        assert row.status == "ok" and row.run_ids == (curved.run_id,)
        assert row.model == pytest.approx(energies[0] / energies[1], rel=1e-13)
        assert 0.3 < row.model < 0.9
    # without its partner the ratio cannot be formed, and says why
    (row,) = compare_rows(data, [candidates[0], candidates[2]], read)
    assert row.status == "not computable"
    assert row.why == (f"no straight partner (run {straight.run_id}, offset 0) of run "
                       f"{curved.run_id} for the energy ratio")


def test_several_scenes_at_one_offset_and_mass_are_ambiguous_until_a_column_picks(tmp_path):
    """issue 17 item 2: two runs at the data's offset and mass that differ in another key
    are not averaged: the row says which key to add; with that column it matches one."""
    a = make_scene({"solver.model": "chain1d"}, mass=14.1e-3)
    b = make_scene({"solver.model": "chain1d", "contact.alpha_n": 0.02}, mass=14.1e-3)
    runs = {s.run_id: (s, _histories(200.0, 0.4e-3)) for s in (a, b)}

    def read(run_id):
        scene, hist = runs[run_id]
        return RunHistories(hist, scene.to_json(), "chain1d")

    candidates = [_candidate(a), _candidate(b)]
    data = load_data(write(tmp_path, "peak_force,0,14.1,234,12,N,x\n", None))
    (row,) = compare_rows(data, candidates, read)
    assert (row.status, row.why) == ("ambiguous", "2 different scenes match (they differ in "
                                                  "contact.alpha_n: add a column for it)")
    path = tmp_path / "keyed.csv"
    path.write_text("quantity,offset_mm,striker_mass_g,contact.alpha_n,value,std,unit\n"
                    "peak_force,0,14.1,0.02,234,12,N\n")
    (row,) = compare_rows(load_data(path), candidates, read)
    assert (row.status, row.run_ids) == ("ok", (b.run_id,))
    assert row.model == pytest.approx(205.8, rel=1e-12)  # the pulse's peak on the preload
    assert json.loads(b.to_json())["contact"]["alpha_n"] == 0.02


def test_granchain_compare_with_a_csv_prints_the_table_and_writes_it(straight_store, tmp_path):
    """issue 17 item 2: `granchain compare STORE DATA.csv -o DIR` prints the comparison's
    short table (the unmatched listed) and writes the table; a bad data file is one line,
    exit 2."""
    from click.testing import CliRunner

    from granchain_cli.main import cli

    rows = ROWS + "peak_force,40.5,14.1,202,10,N,e\n"
    data = write(tmp_path, rows, "analysis: {preload: subtract}\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["compare", str(straight_store), str(data), "-o", str(out)],
                                prog_name="granchain")
    assert result.exit_code == 0, result.output
    expected = compare_with_data(straight_store, data, tmp_path / "again").lines
    printed = result.stdout.splitlines()
    assert printed[:-1] == expected[:-1]  # the last line names the files written (DIR)
    assert printed[-1] == expected[-1].replace(str(tmp_path / "again"), str(out))
    assert "  row 5 (line 6): peak_force at Δ 40.5 mm, M 14.1 g: no run: no run at offset " \
           "40.5 mm (the runs have offset 0 mm)" in printed
    with open(out / "data_comparison.csv") as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["ok"] * 4 + ["no run"]
    data.write_text(HEADER + "peak_forse,0,14.1,234,12,N,x\n")
    bad = CliRunner().invoke(cli, ["compare", str(straight_store), str(data), "-o", str(out)],
                             prog_name="granchain")
    assert bad.exit_code == 2
    assert bad.stderr == (f"granchain: error: {data}: row 1 (line 2), column quantity: unknown "
                          "quantity 'peak_forse', expected one of peak_force, impulse, energy, "
                          "energy_ratio, max_deflection, arrival, peak_time, preload (did you "
                          "mean 'peak_force'?)\n")


# --- issue 22 item 6: measured data at any size ----------------------------------------------

QUANTITY_CYCLE = (("peak_force", "N", 234.0), ("impulse", "N s", 0.0155), ("energy", "J", 1e-3))


def many_rows(tmp_path, n: int):
    """``n`` measurements of three quantities on the store's two scenes (a few scenes, many
    repeats: a long measurement campaign), values spread by up to 1 %."""
    lines = []
    for i in range(n):
        q, unit, v = QUANTITY_CYCLE[i % 3]
        value = v * (1 + 0.01 * ((i * 7919) % 1000) / 1000)
        lines.append(f"{q},0,{(14.1, 678)[i % 2]},{value!r},{v * 0.05!r},{unit},r{i}\n")
    path = tmp_path / f"rows{n}.csv"
    path.write_text(HEADER + "".join(lines))
    return path


def test_compare_does_per_distinct_scene_what_it_did_per_row(straight_store, tmp_path,
                                                             monkeypatch):
    """issue 22 item 6: 100 and 1,000 rows on the same two scenes cost the same number of
    scene-value comparisons, model evaluations and unit parses (before: each row filtered
    against every run, evaluated and parsed its unit again), and draw the same number of
    artists in figures of the same size (before: an errorbar per row, and a residual
    figure 0.17 in taller per row)."""
    import matplotlib.figure

    from granchain.validation import compare, data

    counts: dict[str, int] = {}


    monkeypatch.setattr(compare, "same_value", counting(counts, "same_value", compare.same_value))
    monkeypatch.setattr(data, "_unit_scale", counting(counts, "unit parses", data._unit_scale))
    monkeypatch.setattr(compare.Evaluator, "value",
                        counting(counts, "model values", compare.Evaluator.value))
    drawn = []
    save = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        ax = fig.axes[0]
        drawn.append((path.name, len(ax.lines) + len(ax.collections) + len(ax.containers),
                      tuple(fig.get_size_inches())))
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    seen = []
    for n in (100, 1000):
        counts.clear()
        drawn.clear()
        result = compare_with_data(straight_store, many_rows(tmp_path, n), tmp_path / f"o{n}")
        assert [r.status for r in result.rows] == ["ok"] * n
        seen.append((dict(counts), list(drawn)))
    # the printed table: the header, 50 rows, how many more, the files written
    assert len(result.lines) == 53
    assert result.lines[51] == ("... 950 more row(s) (1000 in all, 1000 compared): every row "
                                "is in data_comparison.csv and data_comparison.md")
    with open(tmp_path / "o1000" / "data_comparison.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 1000
    (small, small_figures), (large, large_figures) = seen
    assert large == small
    assert small["model values"] == 6  # 3 quantities x 2 scenes
    assert small["unit parses"] == 3  # N, N s, J
    assert small["same_value"] <= 4 * 2  # per distinct scene: its two keys, two runs each
    assert large_figures == small_figures
    assert [name for name, _, _ in large_figures] == [
        "data_peak_force.png", "data_impulse.png", "data_energy.png", "data_residuals.png"]
    assert large_figures[-1][2] == (5.0, 3.0)


def test_compare_time_per_row_does_not_grow_with_the_rows(straight_store, tmp_path):
    """issue 22 item 6: compare (tables and figures) of 1,000 and of 10,000 rows: the time
    per row at 10,000 at most that at 1,000 (whose fixed costs, the figures' layout, are
    shared by fewer rows) times 1.5, and below 2 ms (before: about 20 ms a row; the 1,000
    rows alone then took 20-40 s, so the test stops there when they take more than 15)."""
    import time

    compare_with_data(straight_store, many_rows(tmp_path, 30), tmp_path / "warm")  # imports
    per_row = {}
    for n in (1000, 10000):
        data = many_rows(tmp_path, n)
        start = time.perf_counter()
        compare_with_data(straight_store, data, tmp_path / f"t{n}")
        per_row[n] = (time.perf_counter() - start) / n
        assert per_row[n] * n < 15.0, f"{n} rows: {per_row[n] * n:.1f} s"
    assert per_row[10000] < 2e-3, f"{per_row[10000] * 1e3:.2f} ms a row at 10,000 rows"
    assert per_row[10000] <= 1.5 * per_row[1000], per_row


def test_compare_says_which_argument_must_be_the_store(straight_store, tmp_path):
    """issue 22 item 6: two CSV files, or the data first and the store second, were read as
    a damaged store ('not a readable HDF5 file ... granchain store check'): one line now
    says that STORE, the first argument, must be the store; exit 2."""
    from click.testing import CliRunner

    from granchain_cli.main import cli

    data = write(tmp_path, ROWS, None)
    other = tmp_path / "other.csv"
    other.write_text(HEADER + ROWS)
    cases = {
        (data, other): f"compare: both arguments are CSV files ({data}, {other}): the first, "
                       f"STORE, must be a granchain store (.h5), the measured data second: "
                       f"granchain compare STORE.h5 {other}",
        (data, straight_store): f"compare: {data} is a CSV file and {straight_store} a store: "
                                "STORE, the first argument, must be the store, the measured "
                                f"data second: granchain compare {straight_store} {data}",
    }
    for (first, second), message in cases.items():
        r = CliRunner().invoke(cli, ["compare", str(first), str(second), "-o",
                                     str(tmp_path / "o")], prog_name="granchain")
        assert (r.exit_code, r.stderr) == (2, f"granchain: error: {message}\n")
    assert not (tmp_path / "o").exists()


def test_compare_names_a_device_or_a_fifo_and_does_not_block(straight_store, tmp_path):
    """issue 22 item 6: a FIFO as OTHER blocked `compare` for ever (is_hdf5 opened it to
    read its signature), /dev/null as STORE was 'store not found': each is one line naming
    what the file is, exit 2 (run as a process with a timeout, so that a block fails)."""
    import os
    import subprocess

    from tests.test_sweep_resume import GRANCHAIN

    fifo = tmp_path / "other.h5"
    os.mkfifo(fifo)
    data = write(tmp_path, ROWS, None)
    cases = [([str(straight_store), str(fifo)], f"{fifo}: a FIFO (named pipe), not a granchain "
                                                "store or a measured-data .csv file"),
             (["/dev/null", str(data)], "/dev/null: a character device, not a granchain store")]
    for args, message in cases:
        r = subprocess.run([GRANCHAIN, "compare", *args, "-o", str(tmp_path / "o")],
                           capture_output=True, text=True, timeout=120)
        assert (r.returncode, r.stderr) == (2, f"granchain: error: {message}\n")


def test_matching_against_many_runs_is_an_index_lookup(tmp_path, monkeypatch):
    """issue 22 item 6: 2,000 measurements, each at its own striker mass, against 4,000 runs
    (2,000 masses at two offsets): each finds its one run with a handful of exact
    comparisons (before: every row compared with every run, 8 million), and a mass no run
    has still says what the runs hold."""
    import copy

    from granchain.validation import compare
    from granchain.validation.data import scene_key

    base = make_scene({"solver.model": "chain1d"}, mass=14.1e-3).to_dict()
    mass_path = scene_key("striker.masses").path.split(".")
    candidates = []
    for i in range(2000):
        for offset in (0.0, 0.0405):
            scene = copy.deepcopy(base)
            scene["offset"] = offset
            node = scene
            for part in mass_path[:-1]:
                node = node[part]
            node[mass_path[-1]] = (10.0 + i) * 1e-3
            candidates.append(Candidate(f"run{i}-{offset}", scene))
    rows = "".join(f"peak_force,40.5,{10.0 + i:g},234,12,N,x\n" for i in range(2000))
    data = load_data(write(tmp_path, rows + "peak_force,40.5,5000.5,234,12,N,x\n", None))
    calls = []
    exact = compare.same_value
    monkeypatch.setattr(compare, "same_value", lambda a, b: calls.append(1) or exact(a, b))
    found = compare.match_all(data.measurements, candidates)
    assert [[c.run_id for c in f.runs] for f in found[:-1]] == [
        [f"run{i}-0.0405"] for i in range(2000)]
    assert len(calls) <= 4 * 2001
    assert found[-1].why.startswith("no run at striker 5000.5 g (those at offset 40.5 mm "
                                    "have striker 10 g; striker 11 g; ")


def test_compare_refuses_a_folder_whose_table_would_replace_the_data(straight_store, tmp_path):
    """`compare STORE DIR/data_comparison.csv -o DIR` (comparing again against a table it
    wrote, or a data file so named) renamed its table over the measured data. Now one line
    before anything is read, exit 2, the data byte for byte."""
    from click.testing import CliRunner

    from granchain_cli.main import cli

    folder = tmp_path / "out"
    folder.mkdir()
    data = folder / "data_comparison.csv"
    data.write_text(HEADER + ROWS)
    before = data.read_bytes()
    r = CliRunner().invoke(cli, ["compare", str(straight_store), str(data), "-o", str(folder)],
                           prog_name="granchain")
    assert (r.exit_code, r.stderr) == (
        2, f"granchain: error: -o {folder}: expected a folder whose outputs replace none of "
           f"the inputs, got the folder of OTHER {data} (its data_comparison.csv is one of the "
           "outputs); give another folder\n")
    assert data.read_bytes() == before and sorted(p.name for p in folder.iterdir()) == [
        "data_comparison.csv"]
