"""The Python API (issue 24 item 6): granchain.simulate and granchain.run_sweep, and the
examples of docs/python.md, executed."""

from __future__ import annotations

import json
import math
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

import granchain
from granchain.config import load_config
from granchain.errors import GranchainError
from granchain.schema import ConfigError
from granchain_cli.main import cli

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"
# the paper's chain cut to 9 beads, the heaviest striker, straight (chain1d) and curved
# (dem-fe): two runs of well under a second each once the kernels are compiled
SMALL = {"beads.count": 9, "offsets": ["0 mm", "11.4 mm"], "striker.masses": ["678 g"]}
# what differs between two runs of one scene: when and how long it ran, the kernels' load
# time, whether the settle was taken from this process's cache; the store's digest
TIMING = {"written_at", "wall_time_s", "meta_kernel_load_time_s", "meta_settle_cached", "digest"}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The small config swept into a store by granchain.run_sweep (serial), read back."""
    path = tmp_path_factory.mktemp("api") / "small.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's yield warnings
        store = granchain.run_sweep(PAPER, store=path, set=SMALL, executor="serial")
    return store


def _simulated(offset: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return granchain.simulate(PAPER, set=SMALL, offset=offset, mass="678 g")


@pytest.mark.parametrize("offset", ["0 mm", "11.4 mm"])
def test_simulate_returns_what_a_sweep_of_the_scene_stores(swept, offset):
    """issue 24 item 6 (must show): granchain.simulate of one scene returns the histories a
    sweep of the same scene stores and reads back, bit for bit (values, dtype, shape; on
    chain1d and on dem-fe), every one of them and no other; its attributes are the stored
    run's (run id, model, versions, scene and config JSON, every derived value) but for
    when and how long it ran; its derived values are the stored summary's."""
    ds = _simulated(offset)
    assert ds.attrs["model"] == ("chain1d" if offset == "0 mm" else "dem-fe")
    assert_as_stored(ds, swept)


def assert_as_stored(ds: xr.Dataset, store, other_config: bool = False) -> None:
    """``ds`` holds its run's stored histories bit for bit (every one and no other), the
    stored attributes but for TIMING (and the config's, ``other_config``: a scene chosen
    from a config other than the one swept), and the stored summary's derived values."""
    run = store.run(ds.attrs["run_id"])
    labels = {"contact", "contact_type", "probe", "sensor"}
    assert set(ds.variables) - labels == set(run.arrays)
    for name, stored in run.arrays.items():
        got = ds[name].values
        assert got.dtype == stored.dtype, name
        assert got.reshape(stored.shape).tobytes() == stored.tobytes(), name
    skip = TIMING | ({"config"} if other_config else set())
    stored_attrs = {k: v for k, v in run.attrs.items() if k not in skip}
    mine = {k: v for k, v in ds.attrs.items() if k not in skip | {"run_id", "derived_units"}}
    assert mine.keys() == stored_attrs.keys()
    for key, value in stored_attrs.items():
        same = (isinstance(value, float) and math.isnan(value) and math.isnan(mine[key])) \
            or mine[key] == value
        assert same, key
    row = store.summary.set_index("run_id").loc[ds.attrs["run_id"]]
    derived = json.loads(ds.attrs["derived_units"])
    shared = [k for k in derived if k in row.index]
    assert "peak_force_N" in shared and "max_deflection_m" in shared
    for key in shared:
        assert np.array_equal(ds.attrs[key], row[key], equal_nan=True), key


def test_the_papers_heaviest_striker_at_the_largest_offset_as_a_sweep_stores_it(tmp_path):
    """issue 24 item 6 (must show, the full scene): configs/paper.yaml's 678 g striker at
    40.5 mm, chosen out of the 52 scenes, is the run a sweep of that scene alone stores, bit
    for bit (the same scene JSON; the config attribute is each one's own)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = granchain.simulate(PAPER, offset="40.5 mm", mass="678 g")
        store = granchain.run_sweep(PAPER, store=tmp_path / "heavy.h5", executor="serial",
                                    set={"offsets": ["40.5 mm"], "striker.masses": ["678 g"]})
    assert list(store.summary["run_id"]) == [ds.attrs["run_id"]]
    assert ds.sizes["t"] > 1000 and ds.attrs["model"] == "dem-fe"
    assert_as_stored(ds, store, other_config=True)


def test_units_are_the_stores(swept):
    """issue 24 item 6: every variable's unit is the stored history's, every time base a
    coordinate with its unit, contact_forces on (t, contact) with the contacts numbered 0
    (striker/bead 1) to N (bead N/sensor), max_overlap named by contact type; each derived
    value's unit is the store summary's."""
    ds = _simulated("0 mm")
    run = swept.run(ds.attrs["run_id"])
    for name in run.arrays:
        assert ds[name].attrs["units"] == run.units[name], name
    assert ds["t"].attrs["units"] == "s" and "t" in ds.coords
    assert ds["contact_forces"].dims == ("t", "contact")
    assert ds["contact"].values.tolist() == list(range(10))  # 9 beads: 10 contacts
    assert ds["max_overlap"].dims == ("contact_type",)
    assert ds["contact_type"].values.tolist() == [
        "striker_bead", "bead_bead", "bead_sensor", "bead_guide"]
    assert ds["step_peak_force"].dims == ()
    units = swept.summary.attrs["units"]
    derived = json.loads(ds.attrs["derived_units"])
    assert {k: v for k, v in derived.items() if k in units} == \
        {k: units[k] for k in derived if k in units}
    assert derived["peak_force_N"] == "N" and derived["max_overlap_ratio"] == ""
    curved = _simulated("11.4 mm")
    assert curved["guide_deflection"].dims == ("t_guide",)
    assert curved["t_guide"].attrs["units"] == "s"


PAPER_CHOICES = (
    "configs/paper.yaml: 52 scenes, simulate runs one: choose it with offset= one of 0 mm, "
    "11.4 mm, 24.1 mm, 40.5 mm; mass= one of 14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, "
    "56.5 g, 113 g, 226 g, 339 g, 452 g, 565 g, 678 g")


def test_several_scenes_are_refused_naming_the_choices(monkeypatch):
    """issue 24 item 6: a config of several scenes without the choice is refused in one line
    naming the choices (a ConfigError, a ValueError); a choice narrows them; a value the
    config does not have names the ones it has; a matrix axis is chosen through set."""
    monkeypatch.chdir(ROOT)
    with pytest.raises(ConfigError) as err:
        granchain.simulate("configs/paper.yaml")
    assert str(err.value) == PAPER_CHOICES
    assert isinstance(err.value, ValueError) and err.value.__cause__ is None
    with pytest.raises(ConfigError) as err:
        granchain.simulate("configs/paper.yaml", offset="40.5 mm")
    assert str(err.value) == (
        "configs/paper.yaml: 13 scenes, simulate runs one: choose it with mass= one of "
        "14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, 56.5 g, 113 g, 226 g, 339 g, 452 g, "
        "565 g, 678 g")
    with pytest.raises(ConfigError) as err:
        granchain.simulate("configs/paper.yaml", offset=0.03, mass="678 g")
    assert str(err.value) == ("configs/paper.yaml: offset=: expected one of 0 mm, 11.4 mm, "
                              "24.1 mm, 40.5 mm, got 0.03")
    matrix = {"name": "m", "offsets": ["0 mm"], "striker": {"masses": ["678 g"]},
              "matrix": {"beads.count": [5, 7]}}
    with pytest.raises(ConfigError) as err:
        granchain.simulate(matrix)
    assert str(err.value) == ("<config>: 2 scenes, simulate runs one: choose it with "
                              "set={'matrix.beads.count': [V]} for V one of 5, 7")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        five = granchain.simulate(matrix, set={"matrix.beads.count": [5]})
    assert five.sizes["contact"] == 5 + 1 and json.loads(five.attrs["axes"]) == {
        "beads.count": 5}


def test_choosing_a_scene_picks_the_sweeps_own():
    """issue 24 item 6: offset and mass given as SI numbers or as quantities choose the
    same scene of the config, the one a sweep of it runs (its run id)."""
    from granchain.api import choose_scene

    cfg = load_config(PAPER)
    heavy = [s for s in cfg.scenes if s.offset == 0.0405 and s.striker.mass == 0.678]
    assert len(heavy) == 1
    for offset, mass in [("40.5 mm", "678 g"), (0.0405, 0.678), ("4.05 cm", "0.678 kg")]:
        assert choose_scene(cfg, offset=offset, mass=mass).run_id == heavy[0].run_id


@pytest.mark.parametrize("given, item", [
    ({"beads.count": "many"}, "beads.count=many"),
    ({"beads.count": 2.5}, "beads.count=2.5"),
    ({"beads.cuont": 9}, "beads.cuont=9"),
])
def test_a_set_error_is_the_configs_one_line_message(given, item):
    """issue 24 item 6: a bad ``set`` key or value raises the config's own one-line
    ConfigError, the message ``granchain sweep --set`` prints for the same override."""
    with pytest.raises(ConfigError) as err:
        granchain.simulate(PAPER, set=given, offset=0, mass="678 g")
    with pytest.raises(ConfigError) as cli_err:
        load_config(PAPER, [item])
    assert str(err.value) == str(cli_err.value)
    assert str(err.value).startswith(f"--set {item}: ")
    assert "\n" not in str(err.value)
    r = CliRunner().invoke(cli, ["sweep", str(PAPER), "--set", item, "--dry-run"],
                           prog_name="granchain")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {err.value}\n")


def test_a_mapping_and_a_loaded_config_give_the_files_scene(monkeypatch):
    """issue 24 item 6: the config as a path, as its YAML content (a mapping) and as a
    loaded config give one scene (one run id); a config of another type is refused."""
    import yaml

    from granchain.api import choose_scene
    from granchain.config import config_of, set_items

    items = set_items(SMALL)
    raw = yaml.safe_load(PAPER.read_text())
    ids = {choose_scene(config_of(c, items), offset="11.4 mm").run_id
           for c in (PAPER, str(PAPER), raw, load_config(PAPER))}
    assert len(ids) == 1
    with pytest.raises(ConfigError) as err:
        config_of(42)
    assert str(err.value) == ("config: expected a path, a mapping of keys or a loaded "
                              "config, got a int")
    assert set_items({"solver.t_end": "2 ms", "offsets": [0.0, 0.01], "x": None}) == [
        "solver.t_end=2 ms", "offsets=[0.0, 0.01]", "x=null"]


def test_run_sweep_resumes_as_the_command(swept):
    """issue 24 item 6: run_sweep into a store that holds the config's runs runs nothing
    (a resume) and returns the same store."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = granchain.run_sweep(PAPER, store=swept.path, set=SMALL, executor="serial")
    assert again.path == swept.path
    assert sorted(again.summary["run_id"]) == sorted(swept.summary["run_id"])
    assert len(again.summary) == 2 and set(again.summary["status"]) == {"ok"}


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_the_python_page_runs(tmp_path, monkeypatch):
    """issue 24 item 6: every ```python block of docs/python.md runs, in order, in one
    namespace, in a folder holding the repository's configs (the page's own checks, its
    asserts, hold)."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    blocks = python_blocks((ROOT / "docs" / "python.md").read_text())
    assert len(blocks) >= 4
    namespace: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i, block in enumerate(blocks):
            exec(compile(block, f"docs/python.md block {i + 1}", "exec"), namespace)
    assert (tmp_path / "results" / "smoke.h5").exists()


def test_a_failed_run_raises_its_error(tmp_path):
    """issue 24 item 6: a run that fails raises the error a sweep stores with it (a
    one-line SimulationError), not a Dataset."""
    from granchain.models.base import SimulationError

    guarded = SMALL | {"offsets": ["0 mm"], "solver.energy_tolerance": 1e-12}
    with pytest.raises(SimulationError) as err:
        granchain.simulate(PAPER, set=guarded)
    assert str(err.value).startswith("unstable run: the energy balance drifted by more than "
                                     "1e-12 of the impact energy")
    assert not isinstance(err.value, GranchainError) and "\n" not in str(err.value)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = granchain.run_sweep(PAPER, store=tmp_path / "f.h5", set=guarded,
                                    executor="serial")
    assert store.summary["error"].tolist() == [str(err.value)]


def test_run_sweep_progress_is_off_by_default_and_a_bar_when_asked(tmp_path, capfd):
    """issue 24 item 6: run_sweep prints nothing by default; progress=True draws a bar
    counting the runs to do (on stderr)."""
    one = {"beads.count": 5, "offsets": ["0 mm"], "striker.masses": ["678 g", "14.1 g"]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        granchain.run_sweep(PAPER, store=tmp_path / "quiet.h5", set=one, executor="serial")
        assert capfd.readouterr() == ("", "")
        granchain.run_sweep(PAPER, store=tmp_path / "bar.h5", set=one, executor="serial",
                            progress=True)
    err = capfd.readouterr().err
    assert "0 stored, running" in err and "2/2" in err


def test_a_replica_is_a_choice():
    """issue 24 item 6: a config with replicas needs the replica chosen (the refusal names
    them); replica=1 runs the sweep's replica 1 (its run id, its perturbed impact)."""
    from granchain.api import choose_scene

    replicated = {"beads.count": 5, "offsets": ["0 mm"], "striker.masses": ["678 g"],
                  "analysis.replicas": 1}
    with pytest.raises(ConfigError) as err:
        granchain.simulate(PAPER, set=replicated)
    assert str(err.value) == (f"{PAPER}: 2 scenes, simulate runs one: choose it with "
                              "replica= one of 0, 1")
    cfg = load_config(PAPER, [f"{k}={v}" for k, v in
                              [("beads.count", 5), ("offsets", "[0 mm]"),
                               ("striker.masses", "[678 g]"), ("analysis.replicas", 1)]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = granchain.simulate(cfg, replica=1)
    assert ds.attrs["run_id"] == choose_scene(cfg, replica=1).run_id == cfg.scenes[1].run_id
    assert ds.attrs["replica"] == 1 and ds.attrs["replica_of"] == cfg.scenes[0].run_id


def test_a_study_too_large_to_build_is_narrowed_first(monkeypatch):
    """issue 24 item 6: a study of more than study.FULL_CHECK_POINTS scenes (lowered to 4
    here: 2 offsets x 3 bead counts) is refused naming the axes to narrow with set=; narrowed
    to one scene, it runs."""
    from granchain import study

    monkeypatch.setattr(study, "FULL_CHECK_POINTS", 4)
    big = {"name": "big", "offsets": ["0 mm", "1 mm"], "striker": {"masses": ["678 g"]},
           "matrix": {"beads.count": [5, 6, 7]}}
    with pytest.raises(ConfigError) as err:
        granchain.simulate(big, offset=0)
    assert str(err.value) == ("<config>: 6 scenes, simulate runs one: narrow its axes with "
                              "set= first (offsets, matrix.beads.count)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = granchain.simulate(big, set={"offsets": ["0 mm"], "matrix.beads.count": [6]})
    assert ds.sizes["contact"] == 6 + 1
