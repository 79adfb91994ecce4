"""The histories declared once (granchain.histories): the runs of every level store exactly
the declared histories, with the declared unit and time base; the output-size estimate is the
bytes a run writes; the kernels' columns are the declaration's; a history added to the
declaration reaches the estimate, the packing and the plot choices (issue 23 item 4)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from granchain import histories
from granchain.core import structs
from granchain.energy import CHANNEL_TOTALS
from granchain.histories import CHAIN1D, DEM2D, HISTORIES, History, Plot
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
    dem-fe's integrated guides, the viscoelastic and top-slider dissipations only where the
    guides have them."""
    names = {case: set(datasets) for case, (_s, _r, datasets) in stored.items()}
    for case in CASES:
        assert ("sensor_signal" in names[case]) == ("sensor" in case or "all" in case)
        assert ("step_max_deflection" in names[case]) == case.startswith("dem-fe")
        for slow in ("energy_dissipated_viscoelastic", "energy_dissipated_top_slider"):
            assert (slow in names[case]) == (case == "dem-fe+all")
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


def test_kernel_columns_are_the_structs_constants():
    """issue 23 item 4: each declared kernel column is the structs.py constant the kernels
    write, and each column of a kernel's sampled arrays is declared once."""
    s = structs
    want = {
        (DEM2D, "sensor_force"): ("fast", s.FAST_SENSOR),
        (DEM2D, "striker_force"): ("fast", s.FAST_STRIKER),
        (DEM2D, "sensor_signal"): ("fast", s.FAST_SIGNAL),
        (DEM2D, "guide_deflection"): ("slow", s.SLOW_DEFLECTION),
        (DEM2D, "energy_kinetic"): ("slow", s.SLOW_ENERGY + s.ENERGY_KINETIC),
        (DEM2D, "energy_contact"): ("slow", s.SLOW_ENERGY + s.ENERGY_CONTACT),
        (DEM2D, "energy_guide_strain"): ("slow", s.SLOW_ENERGY + s.ENERGY_STRAIN),
        (DEM2D, "energy_gravity"): ("slow", s.SLOW_ENERGY + s.ENERGY_GRAVITY),
        (DEM2D, "energy_dissipated_normal"): ("slow", s.SLOW_DISSIPATED + s.DISSIPATED_NORMAL),
        (DEM2D, "energy_dissipated_tangential"): ("slow", s.SLOW_DISSIPATED
                                                  + s.DISSIPATED_TANGENTIAL),
        (DEM2D, "energy_dissipated_sliding"): ("slow", s.SLOW_DISSIPATED
                                               + s.DISSIPATED_SLIDING),
        (DEM2D, "energy_dissipated_structural"): ("slow", s.SLOW_DISSIPATED
                                                  + s.DISSIPATED_STRUCTURAL),
        (DEM2D, "energy_dissipated_viscoelastic"): ("slow", s.SLOW_DISSIPATED
                                                    + s.DISSIPATED_VISCOELASTIC),
        (DEM2D, "energy_dissipated_top_slider"): ("slow", s.SLOW_DISSIPATED
                                                  + s.DISSIPATED_TOP_SLIDER),
        (DEM2D, "step_max_deflection"): ("extrema", s.EXTREMA_MAX_DEFLECTION),
        (CHAIN1D, "sensor_force"): ("contact_force", s.CHAIN1D_SENSOR_CONTACT),
        (CHAIN1D, "striker_force"): ("contact_force", s.CHAIN1D_STRIKER_CONTACT),
        (CHAIN1D, "energy_kinetic"): ("energy", s.CHAIN1D_KINETIC_ENERGY),
        (CHAIN1D, "energy_contact"): ("energy", s.CHAIN1D_CONTACT_ENERGY),
        (CHAIN1D, "energy_gravity"): ("energy", s.CHAIN1D_GRAVITY_ENERGY),
        (CHAIN1D, "energy_dissipated"): ("energy", s.CHAIN1D_DISSIPATED_ENERGY),
        **{(k, "step_peak_force"): ("extrema", s.EXTREMA_PEAK_FORCE) for k in (CHAIN1D, DEM2D)},
        **{(k, "step_peak_time"): ("extrema", s.EXTREMA_PEAK_TIME) for k in (CHAIN1D, DEM2D)},
    }
    got = {(k, h.name): col for h in HISTORIES for k, col in h.kernels.items()
           if isinstance(col[1], int)}
    assert got == want
    entries = {(DEM2D, "fast"): s.FAST_ENTRIES, (DEM2D, "slow"): s.SLOW_ENTRIES,
               (CHAIN1D, "energy"): s.CHAIN1D_ENERGY_ENTRIES}
    for (kernel, field), n in entries.items():
        columns = sorted(c for (k, _name), (f, c) in got.items() if (k, f) == (kernel, field))
        assert columns == list(range(n)), (kernel, field)
    assert histories.declared("max_overlap").width == s.OVERLAP_ENTRIES


def test_names_are_unique_and_channels_follow_the_declaration():
    """issue 23 item 4: one declaration per name; the by-contact channels' totals
    (granchain.energy) and the plot choices are read from it."""
    names = [h.name for h in HISTORIES]
    assert len(names) == len(set(names))
    assert CHANNEL_TOTALS == {"normal": "energy_dissipated_normal",
                              "tangential": "energy_dissipated_tangential",
                              "sliding": "energy_dissipated_sliding"}
    assert histories.channel_totals(CHAIN1D) == {"normal": "energy_dissipated"}
    choices = report_runs.plotted()
    assert list(choices) == ["sensor_force", "striker_force", "guide_deflection", "energy"]
    assert choices["energy"].what == "energy_*"
    assert set(choices["energy"].histories) == {h.name for h in HISTORIES
                                                if h.name.startswith("energy_")}
    from granchain_cli.plot import QUANTITY_CHOICES

    assert QUANTITY_CHOICES == tuple(choices)


def test_a_toy_history_reaches_the_estimate_the_packing_and_the_plot(stored, monkeypatch):
    """issue 23 item 4: one History added to the declaration is packed from its kernel
    column with its unit and time base, counted by the output-size estimate (one value per
    sample of its time base), and offered by ``granchain plot`` as a choice; a toy energy
    joins the energy plot."""
    toy = History("toy_force", "N", {DEM2D: ("fast", structs.FAST_STRIKER)},
                  plot=Plot("toy_force", "toy force (N)", 1.0))
    toy_energy = History("energy_toy", "J", {DEM2D: ("slow", structs.SLOW_ENERGY)},
                         plot=histories.declared("energy_kinetic").plot)
    scene, _result, datasets = stored["dem2d"]
    level = LEVELS["dem2d"]
    n_fast, n_slow = (datasets[b][0] // BYTES_PER_VALUE for b in ("t", "t_guide"))
    before = run_plan(scene).output_bytes
    monkeypatch.setattr(histories, "HISTORIES", (*HISTORIES, toy, toy_energy))
    assert run_plan(scene).output_bytes == before + BYTES_PER_VALUE * (n_fast + n_slow)
    fast = np.arange(21.0).reshape(7, structs.FAST_ENTRIES)
    slow = np.arange(3.0 * structs.SLOW_ENTRIES).reshape(3, structs.SLOW_ENTRIES)
    output = {"fast": fast, "slow": slow, "extrema": np.zeros(3), "max_overlap": np.zeros(4)}
    packed, units, bases = histories.pack(scene, level, output,
                                          {"t": np.arange(7.0), "t_guide": np.arange(3.0)})
    np.testing.assert_array_equal(packed["toy_force"], fast[:, structs.FAST_STRIKER])
    np.testing.assert_array_equal(packed["energy_toy"], slow[:, structs.SLOW_ENERGY])
    assert (units["toy_force"], bases["toy_force"]) == ("N", "t")
    assert (units["energy_toy"], bases["energy_toy"]) == ("J", "t_guide")
    choices = report_runs.plotted()
    assert choices["toy_force"].histories == ("toy_force",)
    assert "energy_toy" in choices["energy"].histories


def _table_rows() -> list[str]:
    """docs/store.md's histories table, rendered from the declaration."""
    def base(h: History, kernel: str) -> str:
        if kernel not in h.kernels:
            return "—"
        b = h.time_base(kernel)
        return "its own" if b == h.name else f"`{b}`" if b else "once"

    width = {1: "1", "contacts": "N + 1"}
    return [f"| `{h.name}` | {h.unit} | {width.get(h.width, str(h.width))} | "
            f"{base(h, CHAIN1D)} | {base(h, DEM2D)} | "
            f"{histories.CONDITIONS[h.written_when][1]} |" for h in HISTORIES]


def test_store_doc_lists_the_declared_histories():
    """issue 23 item 4: docs/store.md's table of histories is the declaration, row by row
    (name, unit, values per sample, time base on each kernel, when written)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "store.md").read_text()
    start = text.index("<!-- histories table")
    end = text.index("<!-- end histories table -->")
    rows = [line for line in text[start:end].splitlines() if line.startswith("| `")]
    assert rows == _table_rows()
