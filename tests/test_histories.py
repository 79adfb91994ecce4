"""The histories declared once (granchain.histories): the runs of every level store exactly
the declared histories, with the declared unit and time base; the output-size estimate is the
bytes a run writes; the kernels' columns are the declaration's; a history added to the
declaration reaches the estimate, the packing and the plot choices (issue 23 item 4)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from granchain import histories
from granchain.core import structs
from granchain.core.history_table import ARRAYS, layout, named_column
from granchain.energy import CHANNEL_TOTALS
from granchain.histories import CHAIN1D, DEM2D, DEM3D, HISTORIES, History, Plot
from granchain.models.base import run_plan, simulate
from granchain.models.plan import BYTES_PER_VALUE
from granchain.models.registry import LEVELS
from granchain.report import runs as report_runs
from granchain.scene import level_for
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
from tests.scenes import SENSOR, SLIDER, VISCO, reduced_scene


def _keys(overrides: dict) -> dict:
    return {key.replace(".", "__"): value for key, value in overrides.items()}


# each level's reduced scene with the sensor cap off and on; dem-fe also with every optional
# slow history (viscoelastic guides and a top slider): 13 slow histories plus sensor_signal
CASES = {
    "chain1d": ("chain1d", {}),
    "chain1d+sensor": ("chain1d", SENSOR),
    "dem2d": ("dem2d", {}),
    "dem2d+sensor": ("dem2d", SENSOR),
    "dem-fe": ("dem-fe", {}),
    "dem-fe+sensor": ("dem-fe", SENSOR),
    "dem-fe+all": ("dem-fe", {**SENSOR, **VISCO, **SLIDER}),
    # issue 26 item 4: the sensor cap on the 3-D holder
    "dem3d-fe": ("dem3d-fe", {}),
    "dem3d-fe+sensor": ("dem3d-fe", SENSOR),
    # issue 26 item 1: the top slider on the 3-D holder
    "dem3d-fe+sensor+slider": ("dem3d-fe", {**SENSOR, **SLIDER}),
}


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """case -> (scene, its RunResult, its stored group's datasets: name -> (bytes, units,
    time_base or None))."""
    path = tmp_path_factory.mktemp("histories") / "runs.h5"
    scenes, results = {}, {}
    with StoreWriter(path) as writer:
        for case, (level, extra) in CASES.items():
            scene = reduced_scene(level, **_keys(extra))
            result = simulate(scene)
            scenes[case], results[case] = scene, result
            writer.write(result, scene.to_json(), json.dumps({"case": case}), scene_meta(scene))
    out = {}
    with h5py.File(path, "r") as f:
        for case, scene in scenes.items():
            g = f["runs"][scene.run_id]
            datasets = {name: (g[name].size * g[name].dtype.itemsize, g[name].attrs["units"],
                               g[name].attrs.get("time_base")) for name in g}
            out[case] = (scene, results[case], datasets)
    return out


@pytest.mark.parametrize("case", CASES)
def test_every_stored_history_is_declared_with_its_unit_and_time_base(stored, case):
    """issue 23 item 4: a run of each level stores exactly the histories the declaration
    says it writes, each with the declared unit and time base (a time base and a value over
    every step: no time_base attribute)."""
    scene, _result, datasets = stored[case]
    level = level_for(scene)
    kernel = histories.kernel_of(level)
    declared = histories.written(scene, level)
    assert sorted(datasets) == sorted(h.name for h in declared)
    for h in declared:
        _bytes, unit, base = datasets[h.name]
        assert unit == h.unit, h.name
        want = h.time_base(kernel)
        assert base == (want if want not in (None, h.name) else None), h.name


@pytest.mark.parametrize("case", CASES)
def test_output_size_estimate_is_the_bytes_written(stored, case):
    """issue 23 item 4: config.run_plan's output_bytes (histories.output_values) equals the
    bytes of the datasets the run stored (uncompressed), with the sensor cap off and on, and
    on dem-fe with all 13 slow histories plus sensor_signal (the estimate used to count 11)."""
    scene, _result, datasets = stored[case]
    assert run_plan(scene).output_bytes == sum(b for b, _u, _t in datasets.values())


def test_optional_histories_follow_their_conditions(stored):
    """issue 23 item 4: sensor_signal only with the sensor cap, step_max_deflection only on
    dem-fe's and dem3d-fe's integrated guides, the viscoelastic and top-slider dissipations
    only where the guides have them (the top slider on dem-fe and, issue 26 item 1, on
    dem3d-fe)."""
    names = {case: set(datasets) for case, (_s, _r, datasets) in stored.items()}
    for case in CASES:
        assert ("sensor_signal" in names[case]) == ("sensor" in case or "all" in case)
        assert ("step_max_deflection" in names[case]) == case.startswith(("dem-fe", "dem3d-fe"))
        assert ("energy_dissipated_viscoelastic" in names[case]) == (case == "dem-fe+all")
        assert ("energy_dissipated_top_slider" in names[case]) == (
            case in ("dem-fe+all", "dem3d-fe+sensor+slider"))
    slow = {n for n, (_b, _u, base) in stored["dem-fe+all"][2].items() if base == "t_guide"}
    assert len(slow | {"t_guide"}) == 13


def test_energy_error_is_the_drift_of_the_declared_account(stored):
    """issue 23 item 4: energy_error is the sum of the histories the declaration marks as
    the energy account (the stored ones, gravity from its start), less its first value, on
    every level (chain1d sums the absolute gravity: the same drift to rounding)."""
    for case, (scene, result, _d) in stored.items():
        kernel = histories.kernel_of(level_for(scene))
        h = result.histories
        terms = [h[t.name] for t in histories.energy_terms(kernel) if t.name in h]
        total = np.sum(terms, axis=0)
        scale = max(abs(float(np.max(np.abs(t)))) for t in terms)
        np.testing.assert_allclose(h["energy_error"], total - total[0], rtol=0,
                                   atol=1e-12 * scale, err_msg=case)


def test_the_kernel_columns_are_derived_from_the_declaration():
    """issue 23 item 4: core/structs.py's column constants and array widths are the
    declaration's numbering (history_table.layout), plain ints (numba freezes them); each
    array's columns are 0..width-1, each declared once, its blocks contiguous (the energy and
    dissipation vectors the 2-D kernels copy in); the arrays the kernels fill have those
    widths; and the packing reads every named history from its derived column."""
    constants, columns = layout(HISTORIES)
    for name, value in constants.items():
        assert type(getattr(structs, name)) is int and getattr(structs, name) == value, name
    # the numbering the kernels had when each wrote its own ints (bit-identical paper runs);
    # the 2-D forces are every contact's, contact_force (issue 24 item 2)
    assert (structs.FAST_SIGNAL, structs.FAST_ENTRIES) == (0, 1)
    assert (structs.SLOW_DEFLECTION, structs.SLOW_ENERGY, structs.ENERGY_ENTRIES,
            structs.SLOW_DISSIPATED, structs.DISSIPATED_ENTRIES,
            structs.SLOW_ENTRIES) == (0, 1, 4, 5, 6, 11)
    assert (structs.DISSIPATED_VISCOELASTIC, structs.DISSIPATED_TOP_SLIDER) == (4, 5)
    assert (structs.CHAIN1D_DISSIPATED_ENERGY, structs.CHAIN1D_ENERGY_ENTRIES) == (3, 4)
    assert (structs.EXTREMA_MAX_DEFLECTION, structs.EXTREMA_ENTRIES) == (2, 3)
    for field, (width, prefixes) in ARRAYS.items():
        named = {c for h in HISTORIES for f, c in h.kernels.values()
                 if f == field and named_column(c)}
        assert sorted(columns[c] for c in named) == list(range(constants[width])), field
        start = 0
        for i, prefix in enumerate(prefixes):
            block = sorted(columns[c] for c in named if c.startswith(prefix + "_"))
            assert block == list(range(start, start + len(block))), (field, prefix)
            if i:
                assert constants[f"{prefixes[0]}_{prefix}"] == start
                assert constants[f"{prefix}_ENTRIES"] == len(block)
            start += len(block)
    monitor = structs.dem2d_monitor(-1, 0.0)
    out = structs.dem2d_histories(2, 3, monitor)
    assert out.fast.shape[1] == structs.FAST_ENTRIES and out.slow.shape[1] == structs.SLOW_ENTRIES
    assert out.extrema.shape == (structs.EXTREMA_ENTRIES,)
    samples = structs.chain1d_samples(2, 5)
    assert samples.energy.shape[1] == structs.CHAIN1D_ENERGY_ENTRIES
    assert samples.extrema.shape == (structs.EXTREMA_ENTRIES,)
    assert histories.declared("max_overlap").width == structs.OVERLAP_ENTRIES
    # packing synthetic arrays: each named history is its derived column
    scene, level = reduced_scene("dem-fe", **_keys({**SENSOR, **VISCO, **SLIDER})), LEVELS["dem-fe"]
    fast = np.arange(5.0 * structs.FAST_ENTRIES).reshape(5, -1)
    slow = np.arange(4.0 * structs.SLOW_ENTRIES).reshape(4, -1) ** 2
    extrema = np.arange(1.0, 1.0 + structs.EXTREMA_ENTRIES)
    output = {"fast": fast, "contact_force": np.zeros((5, scene.beads.count + 1)),
              "slow": slow, "extrema": extrema, "max_overlap": np.zeros(4),
              "dissipated_plastic": np.zeros(4), "probe_force": np.zeros((5, 0))}
    packed, _units, _bases = histories.pack(scene, level, output,
                                            {"t": np.arange(5.0), "t_guide": np.arange(4.0)})
    arrays = {"fast": fast, "slow": slow, "extrema": extrema}
    checked = set()
    for h in histories.written(scene, level):
        field, column = h.kernels[DEM2D]
        if named_column(column):
            a = arrays[field]
            want = a[:, columns[column]] if a.ndim == 2 else a[columns[column]:columns[column] + 1]
            np.testing.assert_array_equal(packed[h.name], want - want[0] if h.from_start
                                          else want, err_msg=h.name)
            checked.add(column)
    assert checked == {c for h in HISTORIES for k, (_f, c) in h.kernels.items()
                       if k == DEM2D and named_column(c)}


def test_a_new_column_gets_its_number_and_a_bad_one_is_refused_in_one_line():
    """issue 23 item 4: a history declared with a new constant of the slow array's energy
    block gets the block's next entry, and the dissipation block behind it moves by one (its
    entries keep their numbers, counted from SLOW_DISSIPATED); a constant outside its array's
    blocks, one in two arrays, a field with no layout, or an int column of a numbered array is
    refused naming the history."""
    toy = History("energy_toy", "J", {DEM2D: ("slow", "ENERGY_TOY")}, energy="stored")
    constants, columns = layout((*HISTORIES, toy))
    assert (constants["ENERGY_TOY"], constants["ENERGY_ENTRIES"]) == (4, 5)
    assert (constants["SLOW_DISSIPATED"], constants["SLOW_ENTRIES"]) == (6, 12)
    assert constants["DISSIPATED_TOP_SLIDER"] == structs.DISSIPATED_TOP_SLIDER
    assert columns["ENERGY_TOY"] == 5 and columns["DISSIPATED_NORMAL"] == 6
    bad = {
        ("slow", "TOY_X"): "history 'bad': column 'TOY_X' of 'slow' starts with none of "
                           "SLOW_, ENERGY_, DISSIPATED_",
        ("fast", "ENERGY_KINETIC"): "history 'bad': column 'ENERGY_KINETIC' of 'fast' is "
                                    "already a column of 'slow'",
        ("motion", "MOTION_X"): "history 'bad': column 'MOTION_X' of 'motion', an array with "
                                "no layout (expected one of fast, slow, energy, extrema)",
        ("fast", 1): "history 'bad': column 1 of 'fast': name its constant (columns of 'fast' "
                     "are numbered here)",
    }
    for column, message in bad.items():
        with pytest.raises(ValueError) as err:
            layout((*HISTORIES, History("bad", "N", {DEM2D: column})))
        assert str(err.value) == message


def test_names_are_unique_and_channels_follow_the_declaration():
    """issue 23 item 4: one declaration per name; the by-contact channels' totals
    (granchain.energy) and the plot choices are read from it."""
    names = [h.name for h in HISTORIES]
    assert len(names) == len(set(names))
    # the declaration (core/) names its conditions, which histories.py defines
    assert {h.written_when for h in HISTORIES} <= set(histories.CONDITIONS)
    assert CHANNEL_TOTALS == {"normal": "energy_dissipated_normal",
                              "tangential": "energy_dissipated_tangential",
                              "sliding": "energy_dissipated_sliding"}
    assert histories.channel_totals(CHAIN1D) == {"normal": "energy_dissipated"}
    choices = report_runs.plotted()
    assert list(choices) == ["sensor_force", "striker_force", "guide_deflection",
                             "guide_deflection_out_of_plane", "energy"]
    assert choices["energy"].what == "energy_*"
    assert set(choices["energy"].histories) == {h.name for h in HISTORIES
                                                if h.name.startswith("energy_")}
    from granchain_cli.plot import QUANTITY_CHOICES

    assert QUANTITY_CHOICES == tuple(choices)


def test_a_toy_history_reaches_the_estimate_the_packing_and_the_plot(stored, monkeypatch):
    """issue 23 item 4: one History added to the declaration alone, reading columns the
    kernels already write (named by their constants), is packed from them with its unit and
    time base, counted by the output-size estimate (one value per sample of its time base),
    and offered by ``granchain plot`` as a choice; a toy energy joins the energy plot."""
    toy = History("toy_force", "N", {DEM2D: ("fast", "FAST_SIGNAL")},
                  plot=Plot("toy_force", "toy force (N)", 1.0))
    toy_energy = History("energy_toy", "J", {DEM2D: ("slow", "ENERGY_KINETIC")},
                         plot=histories.declared("energy_kinetic").plot)
    scene, _result, datasets = stored["dem2d"]
    level = LEVELS["dem2d"]
    n_fast, n_slow = (datasets[b][0] // BYTES_PER_VALUE for b in ("t", "t_guide"))
    before = run_plan(scene).output_bytes
    monkeypatch.setattr(histories, "HISTORIES", (*HISTORIES, toy, toy_energy))
    assert run_plan(scene).output_bytes == before + BYTES_PER_VALUE * (n_fast + n_slow)
    fast = np.arange(7.0 * structs.FAST_ENTRIES).reshape(7, structs.FAST_ENTRIES)
    slow = np.arange(3.0 * structs.SLOW_ENTRIES).reshape(3, structs.SLOW_ENTRIES)
    output = {"fast": fast, "contact_force": np.zeros((7, scene.beads.count + 1)),
              "slow": slow, "extrema": np.zeros(3), "max_overlap": np.zeros(4)}
    packed, units, bases = histories.pack(scene, level, output,
                                          {"t": np.arange(7.0), "t_guide": np.arange(3.0)})
    np.testing.assert_array_equal(packed["toy_force"], fast[:, structs.FAST_SIGNAL])
    np.testing.assert_array_equal(packed["energy_toy"],
                                  slow[:, structs.SLOW_ENERGY + structs.ENERGY_KINETIC])
    assert (units["toy_force"], bases["toy_force"]) == ("N", "t")
    assert (units["energy_toy"], bases["energy_toy"]) == ("J", "t_guide")
    choices = report_runs.plotted()
    assert choices["toy_force"].histories == ("toy_force",)
    assert "energy_toy" in choices["energy"].histories


TOY_DECLARATION = '    History("toy_energy", "J", {CHAIN1D: ("energy", "CHAIN1D_TOY_ENERGY")}),\n'
TOY_WRITE = "    energy[row, CHAIN1D_TOY_ENERGY] = kinetic + contact\n"
TOY_RUN = """
import json
import h5py
from granchain.config import apply_overrides, build_config
from granchain.core import structs
from granchain.models import chain1d
from granchain.models.base import run_plan
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
scene = build_config(apply_overrides({"offsets": [0.0]}, ["striker.masses=[113 g]",
                                                         "solver.t_end=0.3 ms"])).scenes[0]
result = chain1d.simulate(scene)
with StoreWriter("runs.h5") as writer:
    writer.write(result, scene.to_json(), json.dumps({}), scene_meta(scene))
with h5py.File("runs.h5", "r") as f:
    g = f["runs"][scene.run_id]
    toy = g["toy_energy"]
    print(json.dumps({
        "constants": [structs.CHAIN1D_TOY_ENERGY, structs.CHAIN1D_ENERGY_ENTRIES],
        "unit": toy.attrs["units"], "time_base": toy.attrs.get("time_base"),
        "toy": toy[()].tolist(), "kinetic": g["energy_kinetic"][()].tolist(),
        "contact": g["energy_contact"][()].tolist(), "t": g["t"].size,
        "estimate": run_plan(scene).output_bytes,
        "stored": sum(g[n].size * g[n].dtype.itemsize for n in g)}))
"""


def test_a_toy_history_of_a_new_kernel_value_is_its_declaration_and_its_write(tmp_path):
    """issue 23 item 4: in a copy of the package, a history of a value the kernel did not
    record is one declaration (core/history_table.py) and one write in the kernel (with its
    import; core/chain1d.py): structs.py, untouched, gives its column (the energy array's
    fifth) and the array's width; a chain1d run stores it with its unit (J) and time base
    (t), its values the kernel's kinetic + contact energy at every sample, and the output-size
    estimate still equals the bytes stored."""
    from tests.test_config import PACKAGE

    shutil.copytree(PACKAGE, tmp_path / "granchain", ignore=shutil.ignore_patterns("__pycache__"))
    core = tmp_path / "granchain" / "core"
    table = core / "history_table.py"
    text = table.read_text()
    anchor = 'dimension="tube node axis"),\n)\n'  # the last declaration
    assert text.count(anchor) == 1
    table.write_text(text.replace(anchor, anchor[:-2] + TOY_DECLARATION + ")\n", 1))
    kernel = core / "chain1d.py"
    text = kernel.read_text()
    write = "    energy[row, CHAIN1D_DISSIPATED_ENERGY] = dissipated\n"
    imported = "    CHAIN1D_DISSIPATED_ENERGY,\n"
    assert text.count(write) == 1 and text.count(imported) == 1
    kernel.write_text(text.replace(write, write + TOY_WRITE, 1)
                      .replace(imported, imported + "    CHAIN1D_TOY_ENERGY,\n", 1))
    assert (core / "structs.py").read_text() == (PACKAGE / "core" / "structs.py").read_text()
    env = {k: v for k, v in os.environ.items() if k not in ("GRANCHAIN_CACHE_DIR",
                                                            "NUMBA_CACHE_DIR")}
    env["PYTHONPATH"] = str(tmp_path)
    r = subprocess.run([sys.executable, "-c", TOY_RUN], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["constants"] == [4, 5]
    assert (got["unit"], got["time_base"]) == ("J", "t")
    assert len(got["toy"]) == got["t"] > 2
    np.testing.assert_array_equal(got["toy"], np.add(got["kinetic"], got["contact"]))
    assert got["estimate"] == got["stored"]


def _table_rows() -> list[str]:
    """docs/store.md's histories table, rendered from the declaration."""
    def base(h: History, kernel: str) -> str:
        if kernel not in h.kernels:
            return "—"
        b = h.time_base(kernel)
        return "its own" if b == h.name else f"`{b}`" if b else "once"

    width = {1: "1", "contacts": "N + 1", "beads": "N",
             "bead_vectors": "N (2-D: N x 2; dem3d-fe: N x 3)",
             "guide_nodes": "2 x (elements + 1) x 2", "tube_nodes": "4 x (elements + 1) x 3"}
    return [f"| `{h.name}` | {h.unit} | {width.get(h.width, str(h.width))} | "
            f"{base(h, CHAIN1D)} | {base(h, DEM2D)} | {base(h, DEM3D)} | "
            f"{histories.CONDITIONS[h.written_when][1]} |" for h in HISTORIES]


def test_store_doc_lists_the_declared_histories():
    """issue 23 item 4: docs/store.md's table of histories is the declaration, row by row
    (name, unit, values per sample, time base on each kernel, dem3d-fe's since issue 26,
    when written)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "store.md").read_text()
    start = text.index("<!-- histories table")
    end = text.index("<!-- end histories table -->")
    rows = [line for line in text[start:end].splitlines() if line.startswith("| `")]
    assert rows == _table_rows()
