"""show and export: run-id prefixes, selection by offset and mass, --format; exact floats in
export; Store as a context manager and its complete, ordered, unit-carrying summary."""

from __future__ import annotations

import io
import itertools
import json
import os
import warnings

import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from granchain import report
from granchain.config import build_config
from granchain.models.base import RunResult
from granchain.store import Store, StoreWriter
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.helpers_store import make_store, synthetic_result

OFFSETS = (0.0, 11.4, 40.5)
MASSES = (14.1, 113.0, 678.0)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return make_store(tmp_path_factory.mktemp("show") / "full.h5", OFFSETS, MASSES)


@pytest.fixture(scope="module")
def table(store):
    return report.summary_table(Store(store))


def _id_at(table, offset_mm: float, mass_g: float) -> str:
    return table.query(f"offset_mm == {offset_mm} and striker_mass_g == {mass_g}")[
        "run_id"].iloc[0]


def _shared_prefix(ids: list[str]) -> tuple[str, list[str]]:
    """The longest prefix two or more run ids share, and those ids."""
    best = ""
    for a, b in itertools.combinations(ids, 2):
        common = os.path.commonprefix([a, b])
        best = max(best, common, key=len)
    return best, [rid for rid in ids if rid.startswith(best)]


def test_show_and_export_take_a_unique_run_id_prefix(store, table, tmp_path):
    """issue 13 item 12: a unique prefix is the run; an ambiguous or unknown one is one
    line listing the candidates, exit 2."""
    runner = CliRunner()
    ids = sorted(table["run_id"])
    rid = ids[0]
    prefix = next(rid[:n] for n in range(1, 17)
                  if sum(other.startswith(rid[:n]) for other in ids) == 1)
    out = runner.invoke(cli, ["show", str(store), prefix.upper()])
    assert out.exit_code == 0, out.output
    assert out.output.startswith(f"run {rid}\n")
    exp = runner.invoke(cli, ["export", str(store), prefix, "--csv", str(tmp_path / "p.csv")])
    assert exp.exit_code == 0, exp.output
    assert str(tmp_path / "p.csv") in exp.output

    shared, candidates = _shared_prefix(ids)
    assert shared and len(candidates) >= 2
    for command in (["show", str(store), shared],
                    ["export", str(store), shared, "--csv", str(tmp_path / "x.csv")]):
        bad = runner.invoke(cli, command)
        assert bad.exit_code == 2 and bad.output.count("\n") == 1, bad.output
        assert (f"run id prefix {shared!r} matches {len(candidates)} runs: "
                f"{', '.join(candidates)}; give more digits") in bad.output
    unknown = runner.invoke(cli, ["show", str(store), "zz"])
    assert unknown.exit_code == 2 and unknown.output.count("\n") == 1
    assert f"no run id starts with 'zz'; it holds 9 run(s): {', '.join(ids[:8])}, ... " \
           "(1 more)" in unknown.output
    near = runner.invoke(cli, ["show", str(store), rid[0] + "zz"])
    assert near.exit_code == 2
    assert f"nearest: {', '.join(i for i in ids if i[0] == rid[0])}" in near.output
    assert not (tmp_path / "x.csv").exists()


def test_a_run_is_chosen_by_offset_and_striker_mass(store, table, tmp_path):
    """issue 13 item 12: --offset and --mass choose a run, in the units the config reads
    (a bare number is SI); a point with no run names what is there, exit 2."""
    runner = CliRunner()
    rid = _id_at(table, 40.5, 14.1)
    for offset, mass in (("40.5mm", "14.1g"), ("40.5 mm", "14.1 g"), ("0.0405", "0.0141"),
                         ("4.05 cm", "1.41e-2 kg")):
        out = runner.invoke(cli, ["show", str(store), "--offset", offset, "--mass", mass])
        assert out.exit_code == 0, out.output
        assert out.output.startswith(f"run {rid}\n")
    path = tmp_path / "sel.csv"
    out = runner.invoke(cli, ["export", str(store), "--offset", "40.5mm", "--mass", "14.1g",
                              "--csv", str(path)])
    assert out.exit_code == 0, out.output
    assert pd.read_csv(path)["t [s]"].size == Store(store).run(rid).arrays["t"].size

    cases = [
        (["--offset", "40.5mm", "--mass", "20g"],
         "no run at Δ = 40.5 mm, M = 20 g; striker masses at Δ = 40.5 mm: 14.1, 113, 678 g"),
        (["--offset", "5mm", "--mass", "14.1g"],
         "no run at Δ = 5 mm, M = 14.1 g; offsets stored: 0, 11.4, 40.5 mm"),
        (["--offset", "40.5mm", "--mass", "14.1 kg/m"], "Invalid value for '--mass'"),
        (["--offset", "40.5mm", "--mass", "14.1g", "abcd"], "give RUN_ID or --offset/--mass"),
    ]
    for extra, message in cases:
        bad = runner.invoke(cli, ["show", str(store), *extra])
        assert bad.exit_code == 2 and bad.output.count("\n") == 1, bad.output
        assert message in bad.output, bad.output
    bad = runner.invoke(cli, ["export", str(store), "--offset", "40.5mm", "--csv", str(path)])
    assert bad.exit_code == 2 and "give a run id, or both an offset and a striker mass" \
        in bad.output
    # one of the two alone filters the summary
    out = runner.invoke(cli, ["show", str(store), "--mass", "678g", "--format", "csv"])
    assert out.exit_code == 0, out.output
    shown = pd.read_csv(io.StringIO(out.output))
    assert list(shown["striker_mass_g"]) == [678.0] * 3
    assert list(shown["offset_mm"]) == list(OFFSETS)


def test_show_formats(store, table):
    """issue 13 item 12: show --format csv is summary.csv's table, --format json its
    records (NaN as null), and one run as JSON holds its derived values and warnings."""
    runner = CliRunner()
    out = runner.invoke(cli, ["show", str(store), "--format", "csv"])
    assert out.exit_code == 0, out.output
    csv = pd.read_csv(io.StringIO(out.output), keep_default_na=False,
                      na_values=[""])
    assert list(csv.columns) == list(table.columns)
    numbers = table.select_dtypes("number").columns
    np.testing.assert_array_equal(csv[numbers].to_numpy(float), table[numbers].to_numpy(float))

    out = runner.invoke(cli, ["show", str(store), "--format", "json"])
    assert out.exit_code == 0, out.output
    records = json.loads(out.output)
    assert [r["run_id"] for r in records] == list(table["run_id"])
    straight = records[0]
    assert straight["offset_mm"] == 0.0 and straight["max_deflection_mm"] is None
    assert straight["energy_J"] == table["energy_J"].iloc[0]  # exact: JSON floats are repr

    rid = _id_at(table, 40.5, 678.0)
    out = runner.invoke(cli, ["show", str(store), rid, "--format", "json"])
    assert out.exit_code == 0, out.output
    one = json.loads(out.output)
    run = Store(store).run(rid)
    assert one["run_id"] == rid and one["warnings"] == []
    assert one["derived"]["energy_J"] == run.attrs["energy_J"]
    assert one["attrs"]["status"] == "ok" and one["scene"]["offset"] == 0.0405
    assert one["histories"]["guide_deflection"] == {
        "units": "m", "shape": list(run.arrays["guide_deflection"].shape),
        "time_base": "t_guide"}
    out = runner.invoke(cli, ["show", str(store), rid, "--format", "csv"])
    row = pd.read_csv(io.StringIO(out.output))
    assert list(row["run_id"]) == [rid] and list(row.columns) == list(table.columns)
    assert row["energy_ratio"].iloc[0] == table.set_index("run_id").loc[rid, "energy_ratio"]


def test_export_writes_the_shortest_exact_float(tmp_path):
    """issue 13 item 12: every exported value is repr(float): the shortest text that reads
    back to the same float, bit for bit (0.1 as '0.1', not '0.10000000000000001')."""
    scene = build_config({"name": "x", "offsets": ["0 mm"],
                          "striker": {"masses": ["14.1 g"]}}).scenes[0]
    t = np.array([0.0, 0.1, 0.2, 0.1 + 0.2, 1 / 3, 5e-324, 1.7976931348623157e308])
    rng = np.random.default_rng(13)
    force = np.concatenate([[np.nan, np.inf, -0.0, 2.5], rng.normal(size=3) * 300])
    res = RunResult(run_id=scene.run_id, model="chain1d", status="ok",
                    histories={"t": t, "sensor_force": force},
                    units={"t": "s", "sensor_force": "N"}, time_bases={"sensor_force": "t"})
    with StoreWriter(tmp_path / "s.h5") as w:
        w.write(res, scene.to_json(), "{}", scene_meta(scene))
    path = tmp_path / "e.csv"
    out = CliRunner().invoke(cli, ["export", str(tmp_path / "s.h5"), scene.run_id[:6],
                                   "--csv", str(path)])
    assert out.exit_code == 0, out.output
    lines = path.read_text().splitlines()
    assert lines[0] == "t [s],sensor_force [N]"
    cells = [line.split(",") for line in lines[1:]]
    assert [c[0] for c in cells] == [repr(float(v)) for v in t]
    assert [c[0] for c in cells][:4] == ["0.0", "0.1", "0.2", "0.30000000000000004"]
    assert [c[1] for c in cells] == [repr(float(v)) for v in force]
    back_t = np.array([float(c[0]) for c in cells])
    back_f = np.array([float(c[1]) for c in cells])
    assert back_t.view(np.uint64).tolist() == t.view(np.uint64).tolist()
    assert back_f.view(np.uint64).tolist() == force.view(np.uint64).tolist()  # NaN, -0.0
    frame = pd.read_csv(path)
    np.testing.assert_array_equal(frame["sensor_force [N]"].to_numpy(), force)


# Store.summary's columns as summary.csv's per-run columns, in SI: the first sixteen and
# the last eight (a quantity added later joins between them, as in summary.csv).
STORE_HEAD = [
    "run_id", "offset_m", "striker_mass_kg", "model", "status", "peak_force_N", "arrival_s",
    "impulse_Ns", "energy_J", "energy_ratio", "max_deflection_m", "window_start_s",
    "window_end_s", "preload_N", "energy_error_rel", "peak_time_s"]
STORE_TAIL = ["dt_s", "n_steps", "wall_time_s", "match_key", "error", "replica",
              "replica_of", "n_warnings"]


def _si_name(column: str) -> str:
    """A summary.csv column's name in SI (the store's)."""
    from granchain.quantities import QUANTITIES

    by_column = {q.column: q.name for q in QUANTITIES}
    return {"offset_mm": "offset_m", "striker_mass_g": "striker_mass_kg"}.get(
        column, by_column.get(column, column))


def test_store_summary_is_complete_ordered_and_carries_units(store, table):
    """issue 13 item 12: Store.summary holds every per-run summary column (the energy ratio
    and energy error included) in summary.csv's order, rows by offset then striker mass;
    it and /summary carry their units."""
    s = Store(store)
    summary = s.summary
    columns = list(summary.columns)
    assert columns[:16] == STORE_HEAD and columns[-8:] == STORE_TAIL
    per_run = [_si_name(c) for c in table.columns if _si_name(c) in columns]
    assert per_run == columns  # every per-run column, in summary.csv's order
    points = list(zip(summary["offset_m"], summary["striker_mass_kg"], strict=True))
    assert points == sorted(points) and len(points) == 9
    by_id = summary.set_index("run_id")
    for col in table.columns:
        name, scale = _si_name(col), (1e-3 if col.endswith(("_mm", "_ms", "_g")) else 1.0)
        if name in columns and name != "run_id" and table[col].dtype.kind == "f":
            np.testing.assert_allclose(by_id.loc[table["run_id"], name].to_numpy() / scale,
                                       table[col].to_numpy(), rtol=1e-14)
    curved = summary[summary["offset_m"] > 0]
    assert ((curved["energy_ratio"] > 0) & (curved["energy_ratio"] < 1)).all()
    assert (summary["energy_error_rel"] > 0).all()
    units = summary.attrs["units"]
    assert units["offset_m"] == "m" and units["striker_mass_kg"] == "kg"
    assert units["arrival_s"] == "s" and units["impulse_Ns"] == "N s"
    assert units["energy_ratio"] == "" and units["status"] == ""
    with h5py.File(store, "r") as f:
        d = f["summary"]
        stored = json.loads(d.attrs["units"])
        assert list(stored) == list(d.dtype.names)
        assert stored["peak_force_N"] == "N" and stored["max_deflection_m"] == "m"
        rows = list(zip(d["offset_m"], d["striker_mass_kg"], strict=True))
        assert rows == points


def test_store_is_a_context_manager_that_sees_later_commits(tmp_path):
    """issue 13 item 12: ``with Store(path) as s`` reads through one open file, and still
    finds a run committed by the writer while it is open."""
    raw = {"name": "x", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g", "28.2 g"]}}
    first, second = build_config(raw).scenes
    path = tmp_path / "ctx.h5"
    with StoreWriter(path, commit_interval=0) as w:
        w.write(synthetic_result(first), first.to_json(), "{}", scene_meta(first))
    with Store(path) as s:
        assert s.run_ids() == [first.run_id]
        held = s._held
        assert held is not None and held.id.valid
        assert s.run(first.run_id).status == "ok" and s._held is held  # one open file
        with StoreWriter(path, commit_interval=0) as w:  # a commit replaces the file
            w.write(synthetic_result(second), second.to_json(), "{}", scene_meta(second))
        assert s.run(second.run_id).attrs["striker_mass_kg"] == pytest.approx(28.2e-3)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert len(s.summary) == 2
        assert s._held is not held and s.run_ids() == sorted([first.run_id, second.run_id])
    assert not held.id.valid and s._held is None  # closed on leaving the block
    assert Store(path).run(first.run_id).status == "ok"


def test_show_filtered_to_no_stored_point_says_what_is_stored(store):
    """--offset or --mass alone filters the summary; at no stored point it printed
    "(no runs stored)" for a store of 9 runs, exit 0. Now one line naming the point asked
    for and what is stored, exit 2, in every format."""
    runner = CliRunner()
    cases = [
        (["--offset", "5mm"], "no run at Δ = 5 mm; offsets stored: 0, 11.4, 40.5 mm"),
        (["--mass", "20g", "--format", "csv"],
         "no run at M = 20 g; striker masses stored: 14.1, 113, 678 g"),
        (["--mass", "0.02", "--format", "json"],
         "no run at M = 20 g; striker masses stored: 14.1, 113, 678 g"),
    ]
    for extra, message in cases:
        bad = runner.invoke(cli, ["show", str(store), *extra])
        assert bad.exit_code == 2, bad.output
        assert bad.output.strip().splitlines() == [f"granchain: error: {store}: {message}"]
    out = runner.invoke(cli, ["show", str(store), "--offset", "11.4mm"])
    assert out.exit_code == 0 and "(no runs stored)" not in out.output, out.output


def test_an_export_over_a_store_is_refused_and_nothing_stored_is_lost(tmp_path):
    """export renames its file over what is there: `export S --netcdf S` replaced the
    store's index with the netCDF file (show: "not a granchain store"), `--csv` onto a shard
    lost its runs. An output that is the store, its shard, journal run or lock, or another
    store, is refused in one line, exit 2, every file left byte for byte."""
    s = make_store(tmp_path / "s.h5", (0.0,), (14.1, 113.0))
    other = make_store(tmp_path / "other.h5", (0.0,), (678.0,))
    (tmp_path / "link.h5").symlink_to("s.h5")
    with Store(s) as st:
        ids = sorted(st.run_attrs())
    shard = sorted((tmp_path / "s.h5.shards").iterdir())[0]
    lock = tmp_path / "s.h5.lock"
    lock.touch()
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    why = "(writing there would replace its runs)"
    cases = [
        (["export", s, "--netcdf", s], f"--netcdf {s}", f"the store {s} itself"),
        (["export", s, ids[0], "--csv", s], f"--csv {s}", f"the store {s} itself"),
        (["export", tmp_path / "link.h5", "--netcdf", s], f"--netcdf {s}",
         f"the store {tmp_path / 'link.h5'} itself"),
        (["export", s, ids[0], "--csv", shard], f"--csv {shard}", f"a shard of the store {s}"),
        (["export", s, ids[0], "--csv", lock], f"--csv {lock}",
         f"the lock file of the store {s}"),
        (["export", s, "--netcdf", other], f"--netcdf {other}",
         f"the granchain store file {other}"),
    ]
    runner = CliRunner()
    for args, given, what in cases:
        bad = runner.invoke(cli, [str(a) for a in args])
        assert bad.exit_code == 2, bad.output
        assert bad.output.strip().splitlines() == [
            f"granchain: error: {given}: expected a file that is no part of a granchain "
            f"store, got {what} {why}"]
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    with Store(s) as st:
        assert sorted(st.run_attrs()) == ids and st.run(ids[0]).arrays["t"].size
    ok = runner.invoke(cli, ["export", str(s), "--netcdf", str(tmp_path / "s.nc")])
    assert ok.exit_code == 0, ok.output  # a new file, and again over the export it wrote
    assert runner.invoke(cli, ["export", str(s), "--netcdf", str(tmp_path / "s.nc")]
                         ).exit_code == 0


def test_replica_without_offset_and_mass_is_refused_not_ignored(store, table, tmp_path):
    """--replica chooses among the replicas of an --offset/--mass point; with RUN_ID, or
    with neither or one of them, it was silently ignored (`show S --replica 3` listed every
    run, `export S ID --replica 3` exported ID). Now one line, exit 2, nothing written."""
    runner = CliRunner()
    rid = _id_at(table, 40.5, 14.1)
    out = tmp_path / "r.csv"
    for command, extra in (("show", ["--replica", "3"]), ("show", [rid, "--replica", "3"]),
                           ("show", ["--mass", "14.1g", "--replica", "0"]),
                           ("export", [rid, "--replica", "3", "--csv", str(out)]),
                           ("export", ["--replica", "1", "--netcdf", str(tmp_path / "r.nc")])):
        r = runner.invoke(cli, [command, str(store), *extra])
        given = extra[extra.index("--replica") + 1]
        assert r.exit_code == 2, r.output
        assert r.output.strip().splitlines() == [
            f"granchain: error: granchain {command}: --replica {given}: expected with both "
            "--offset and --mass (it chooses a replica of their point), got it without them "
            f"(see: granchain {command} --help)"]
    assert not list(tmp_path.iterdir())
    ok = runner.invoke(cli, ["show", str(store), "--offset", "40.5mm", "--mass", "14.1g",
                             "--replica", "0"])
    assert ok.exit_code == 0 and ok.output.startswith(f"run {rid}\n"), ok.output


def test_a_replica_the_point_does_not_have_names_the_replicas_it_has(tmp_path):
    """`show S --offset X --mass M --replica N` at a stored point without replica N listed
    the stored offsets (as if the point were missing): now one line naming the replicas
    stored at that point, exit 2 (show and export)."""
    path = make_store(tmp_path / "replicas.h5", (0.0, 40.5), (14.1,),
                      extra={"analysis": {"replicas": 2}})
    runner = CliRunner()
    for command in (["show"], ["export"]):
        extra = ["--csv", str(tmp_path / "r.csv")] if command == ["export"] else []
        r = runner.invoke(cli, [*command, str(path), "--offset", "40.5mm", "--mass", "14.1g",
                                "--replica", "5", *extra])
        assert r.exit_code == 2, r.output
        assert r.output.strip().splitlines() == [
            f"granchain: error: {path}: no run at Δ = 40.5 mm, M = 14.1 g, replica 5; "
            "replicas stored at that point: 0, 1, 2"]
    ok = runner.invoke(cli, ["show", str(path), "--offset", "40.5mm", "--mass", "14.1g",
                             "--replica", "2"])
    assert ok.exit_code == 0 and ok.output.startswith("run "), ok.output
    missing = runner.invoke(cli, ["show", str(path), "--offset", "5mm", "--mass", "14.1g",
                                  "--replica", "1"])
    assert "no run at Δ = 5 mm, M = 14.1 g, replica 1; offsets stored: 0, 40.5 mm" \
        in missing.output
