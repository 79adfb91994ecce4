"""Any config key as an axis: matrix:, matrix_zip:, ranges, their columns and listings."""

from __future__ import annotations

import copy
import io
import json
import math

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from granchain.config import ConfigError, build_config, load_config, read_yaml
from granchain.store import Store, StoreWriter, axis_columns
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.helpers_store import synthetic_result

SMOKE = "configs/smoke.yaml"  # straight chain1d, 14.1 g, 28.2 g and 678 g


def _config(tmp_path, **sections) -> str:
    raw = read_yaml(SMOKE) | sections
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return str(path)


def _error(tmp_path, overrides=(), **sections) -> str:
    path = _config(tmp_path, **sections)
    with pytest.raises(ConfigError) as exc:
        load_config(path, overrides)
    return str(exc.value).removeprefix(f"{path}: ")


def test_the_matrix_is_the_product_in_order(tmp_path):
    """issue 16 item 1: offsets x striker.masses x every matrix axis x every zip group, the
    offset slowest; each scene carries its axes' SI values in config order."""
    cfg = load_config(_config(tmp_path, offsets=["0 mm"], matrix={
        "beads.count": [5, 7], "contact.friction.steel_steel": [0.1, 0.2, 0.3]},
        matrix_zip=[{"beads.radius": ["5 mm", "6 mm"], "beads.mass": ["4 g", "7 g"]}]))
    assert len(cfg.scenes) == 3 * 2 * 3 * 2 == len({s.run_id for s in cfg.scenes})
    assert len(cfg.study.points) == 36
    first = cfg.scenes[:12]  # the 14.1 g striker's
    assert {s.striker.mass for s in first} == {0.0141}
    assert [dict(s.axes)["beads.count"] for s in first] == [5] * 6 + [7] * 6
    assert [dict(s.axes)["contact.friction.steel_steel"] for s in first[:6]] == [
        0.1, 0.1, 0.2, 0.2, 0.3, 0.3]
    assert [(s.beads.radius, s.beads.mass) for s in first[:2]] == [(5e-3, 4e-3), (6e-3, 7e-3)]
    s = cfg.scenes[5]
    assert s.axes == (("beads.count", 5), ("contact.friction.steel_steel", 0.3),
                      ("beads.radius", 6e-3), ("beads.mass", 7e-3))
    assert (s.beads.count, s.contact.mu_steel_steel) == (5, 0.3)
    assert s.draws == () and s.sample == -1
    meta = scene_meta(s)
    assert json.loads(meta["axes"]) == dict(s.axes) and meta["sample"] == -1
    assert json.loads(meta["draws"]) == {}


def test_ranges_with_units_give_exact_si_values(tmp_path):
    """issue 16 item 1: linspace and logspace read lo and hi in the key's units; n values
    from lo to hi (logspace evenly in log, between the values), the ends exact."""
    cfg = load_config(_config(tmp_path, striker={"masses": ["28.2 g"]}, matrix={
        "striker.drop_height": {"linspace": ["1 cm", "5 cm", 5]},
        "materials.ptfe.youngs_modulus": {"logspace": ["0.15 GPa", "1.5 GPa", 3]}}))
    heights = list(dict.fromkeys(s.striker.drop_height for s in cfg.scenes))
    assert heights == [0.01, 0.01 + 0.04 / 4, 0.01 + 0.04 / 2, 0.01 + 0.04 * 3 / 4, 0.05]
    moduli = list(dict.fromkeys(s.guides.material.youngs_modulus for s in cfg.scenes))
    assert moduli[0] == 1.5e8 and moduli[2] == 1.5e9
    assert moduli[1] == pytest.approx(1.5e8 * math.sqrt(10.0), rel=1e-15)
    assert [s.striker.impact_velocity for s in cfg.scenes[::3]] == pytest.approx(
        [math.sqrt(2 * 9.81 * h) for h in heights], rel=1e-15)
    ints = load_config(_config(tmp_path, striker={"masses": ["28.2 g"]},
                               matrix={"beads.count": {"linspace": [5, 21, 5]}}))
    assert [s.beads.count for s in ints.scenes] == [5, 9, 13, 17, 21]


def test_a_matrix_of_one_value_per_key_keeps_the_plain_run_ids():
    """issue 16 item 1: run ids do not change: a matrix that sets each key to its plain
    value (the paper's) gives the paper's scenes, ids and order."""
    raw = read_yaml("configs/paper.yaml")
    study = copy.deepcopy(raw) | {"matrix": {"materials.ptfe.youngs_modulus": ["0.46 GPa"],
                                             "beads.count": [21]},
                                  "matrix_zip": [{"striker.drop_height": ["1 cm"]}]}
    plain, axes = build_config(raw), build_config(study)
    assert [s.run_id for s in axes.scenes] == [s.run_id for s in plain.scenes]
    assert len(plain.scenes) == 52 and plain.study is None
    assert axes.scenes[7].axes == (("materials.ptfe.youngs_modulus", 0.46e9),
                                   ("beads.count", 21), ("striker.drop_height", 0.01))


def test_set_on_a_matrix_key(tmp_path):
    """issue 16 item 1: --set matrix.KEY=[...] sets (or adds) one axis, null drops it;
    --set KEY on a key an axis varies is refused, naming the way to set the axis."""
    path = _config(tmp_path, matrix={"beads.count": [5, 7]})
    cfg = load_config(path, ["matrix.beads.count=[9, 11, 13]",
                             "matrix.materials.ptfe.youngs_modulus=[0.3 GPa]"])
    assert [s.beads.count for s in cfg.scenes[:3]] == [9, 11, 13]
    assert {s.guides.material.youngs_modulus for s in cfg.scenes} == {0.3e9}
    assert len(load_config(path, ["matrix.beads.count=null"]).scenes) == 3
    with pytest.raises(ConfigError) as exc:
        load_config(path, ["beads.count=9"])
    assert str(exc.value) == ("--set beads.count=9: beads.count is an axis of this config "
                              "(matrix.beads.count), which gives it its values: set them with "
                              "--set matrix.beads.count=[...]")
    with pytest.raises(ConfigError) as exc:
        load_config(path, ["matrix.beads.count=[5, -1]"])
    assert str(exc.value) == ("--set matrix.beads.count=[5, -1]: matrix.beads.count[1]: "
                              "expected at least 1 bead, got -1")


BAD_AXES = [
    ({"matrix": {"beads.cuont": [5]}},
     "matrix.beads.cuont: unknown key (did you mean 'beads.count'?)"),
    ({"matrix": {"materials.pfte.youngs_modulus": [1e9]}},
     "matrix.materials.pfte.youngs_modulus: unknown material 'pfte' (materials: steel_440c, "
     "ptfe, ptfe_viscoelastic) (did you mean 'ptfe'?)"),
    ({"matrix": {"materials.ptfe.youngs_modulos": [1e9]}},
     "matrix.materials.ptfe.youngs_modulos: unknown key (did you mean "
     "'materials.ptfe.youngs_modulus'?)"),
    ({"matrix": {"materials": {"ptfe": {"density": [4000]}}}},
     "matrix.materials: expected a material's property as materials.<name>.<property> (one "
     "dotted key, e.g. materials.ptfe.youngs_modulus), got 'materials'"),
    ({"matrix": {"contact.friction": [0.1]}},
     "matrix.contact.friction: expected a config key of one value (such as "
     "contact.friction.steel_steel), got the section contact.friction"),
    ({"matrix": {"solver.max_steps": [10, 20]}},
     "matrix.solver.max_steps: solver.max_steps changes no run's result (it is not in the "
     "run id), so it cannot be an axis"),
    ({"matrix": {"offsets": ["1 mm"]}},
     "matrix.offsets: offsets is an axis already: give its values under offsets, not under "
     "matrix"),
    ({"matrix": {"striker.drop_height": ["1 cm", "2 kg"]}},
     "matrix.striker.drop_height[1]: expected a length, got '2 kg': 'kg' is not a unit of "
     "length (m)"),
    ({"matrix": {"beads.count": [5, 5]}},
     "matrix.beads.count[1]: expected values different from each other, got 5, the same as [0]"),
    ({"matrix": {"beads.count": 5}},
     "matrix.beads.count: expected a list of values or {linspace: [lo, hi, n]} / "
     "{logspace: [lo, hi, n]}, got 5"),
    ({"matrix": {"beads.radius": {"logspace": ["0 mm", "5 mm", 3]}}},
     "matrix.beads.radius.logspace[0]: expected a positive value, got '0 mm'"),
    ({"matrix": {"beads.radius": {"linspace": ["1 mm", "5 mm", 0]}}},
     "matrix.beads.radius.linspace[2]: expected a count of values from 1 to 10,000, got 0"),
    ({"matrix": {"guides.shape": {"linspace": [1, 2, 3]}}},
     "matrix.guides.shape: expected a list of values (a range needs a numeric key; "
     "guides.shape is choice), got {linspace: [1, 2, 3]}"),
    ({"matrix_zip": [{"beads.count": [5, 7, 9], "beads.radius": ["5 mm", "6 mm"]}]},
     "matrix_zip[0]: expected lists of one length (they vary together), got beads.count: 3 "
     "values, beads.radius: 2 values"),
    ({"matrix": {"beads.count": [5, 7]}, "matrix_zip": [{"beads.count": [9, 11]}]},
     "matrix_zip[0].beads.count: beads.count is an axis already (matrix.beads.count); give "
     "each key one place"),
    ({"matrix": {"beads.count": {"linspace": [1, 10000, 10000]},
                 "contact.friction.steel_steel": {"linspace": [0, 1, 200]}}},
     "matrix: 1 x 3 x 10000 x 200 = 6,000,000 runs, more than a study can hold (1,000,000); "
     "use fewer values"),
    ({"matrix": {"materials.ptfe_viscoelastic.density": ["4000 kg/m^3", "4500 kg/m^3"]}},
     "matrix.materials.ptfe_viscoelastic.density[0] and matrix.materials.ptfe_viscoelastic."
     "density[1]: expected values that change the runs, got two giving the same run"),
]


@pytest.mark.parametrize(("sections", "message"), BAD_AXES)
def test_bad_axis_keys_and_values_are_one_line_errors(tmp_path, sections, message):
    """issue 16 item 1: a bad axis key gets the usual one-line error naming it (with a
    suggestion); a bad value names matrix.KEY[i]; both exit 2 through the CLI."""
    got = _error(tmp_path, **sections)
    assert got.startswith(message), got
    r = CliRunner().invoke(cli, ["sweep", _config(tmp_path, **sections), "--dry-run", "-o",
                                 str(tmp_path / "s.h5")])
    assert r.exit_code == 2 and r.output.count("\n") == 1, r.output
    assert r.output.startswith("granchain: error: ") and message in r.output


def test_a_point_that_fails_a_check_between_keys_names_the_point(tmp_path):
    """issue 16 item 1: a check between keys that one point fails names that point."""
    got = _error(tmp_path, offsets=["0 mm", "40.5 mm"],
                 matrix={"beads.count": [21, 5]})
    assert got.startswith("offsets[1]: expected an offset below ")
    assert got.endswith("(at the study point matrix.beads.count[1] = 5)")


def test_plausible_range_warnings_name_the_axis_value(tmp_path):
    """issue 16 item 1: an axis value outside its key's plausible range warns under its
    own name, on the scenes of that value only."""
    cfg = load_config(_config(tmp_path, striker={"masses": ["28.2 g"]},
                              matrix={"striker.drop_height": ["1 cm", 20]}))
    assert cfg.scenes[0].warnings == ()
    assert cfg.scenes[1].warnings == (
        "matrix.striker.drop_height[1] = 20 m is outside the plausible range 0.1 mm - 10 m "
        "for this key; a bare number is read in SI (m)",)


def _study_store(tmp_path, sections) -> tuple:
    raw = read_yaml(SMOKE) | sections
    cfg = build_config(raw)
    path = tmp_path / "study.h5"
    with StoreWriter(path) as writer:
        for scene in cfg.scenes:
            writer.write(synthetic_result(scene), scene.to_json(), json.dumps(raw),
                         scene_meta(scene))
    return path, cfg


def test_axis_columns_in_the_summary_and_show(tmp_path):
    """issue 16 item 1: Store.summary, summary_frame and granchain show get one column per
    axis key, named by the dotted key, SI values, the unit in attrs, and sample (-1)."""
    path, cfg = _study_store(tmp_path, {"matrix": {
        "materials.ptfe.youngs_modulus": ["0.3 GPa", "1.2 GPa"], "beads.count": [15, 21]}})
    summary = Store(path).summary
    keys = ["materials.ptfe.youngs_modulus", "beads.count"]
    assert list(summary.columns[-3:]) == [*keys, "sample"]
    assert summary.attrs["units"]["materials.ptfe.youngs_modulus"] == "Pa"
    assert summary.attrs["units"]["beads.count"] == ""
    by_id = summary.set_index("run_id")
    for scene in cfg.scenes:
        row = by_id.loc[scene.run_id]
        assert row["materials.ptfe.youngs_modulus"] == scene.guides.material.youngs_modulus
        assert row["beads.count"] == scene.beads.count and row["sample"] == -1
    assert sorted(set(summary["materials.ptfe.youngs_modulus"])) == [0.3e9, 1.2e9]
    columns = axis_columns(Store(path).run_attrs())
    assert list(columns.columns) == ["run_id", *keys, "sample"]

    out = CliRunner().invoke(cli, ["show", str(path), "--format", "csv"])
    assert out.exit_code == 0, out.output
    shown = pd.read_csv(io.StringIO(out.output)).set_index("run_id")
    assert shown.loc[cfg.scenes[3].run_id, "materials.ptfe.youngs_modulus"] == 1.2e9
    assert shown.loc[cfg.scenes[3].run_id, "beads.count"] == 21
    out = CliRunner().invoke(cli, ["show", str(path)])
    assert out.exit_code == 0, out.output
    assert "materials.ptfe.youngs_modulus Pa" in out.output and "1.2e+09" in out.output
    assert "beads.count" in out.output and " sample" not in out.output


def test_a_store_without_study_runs_reads_as_before(tmp_path):
    """issue 16 item 1: runs without axes (a plain config, or stored before axes) add no
    column; a store mixing both has NaN in a plain run's axis column."""
    plain, _ = _study_store(tmp_path, {})
    assert "sample" not in Store(plain).summary.columns
    attrs = Store(plain).run_attrs()
    for a in attrs.values():
        for name in ("axes", "draws", "sample"):
            a.pop(name)
    assert list(axis_columns(attrs).columns) == ["run_id"]
    mixed = {**attrs, "f" * 16: {"axes": json.dumps({"beads.count": 5}), "sample": -1}}
    table = axis_columns(mixed)
    assert table["beads.count"].isna().sum() == len(attrs)
    assert table.set_index("run_id").loc["f" * 16, "beads.count"] == 5


def test_dry_run_lists_axes_runs_levels_and_estimate(tmp_path):
    """issue 16 item 1: sweep --dry-run lists the axes with their values in units, the run
    count, the runs of each model level with their steps and an estimated wall time."""
    path = _config(tmp_path, offsets=["0 mm", "24.1 mm"], striker={"masses": ["14.1 g"]},
                   matrix={"materials.ptfe.youngs_modulus": {"logspace": ["0.15 GPa",
                                                                            "1.5 GPa", 3]}},
                   guides={"elements": 20}, solver={"t_end": "3 ms"})
    r = CliRunner().invoke(cli, ["sweep", path, "--dry-run", "-j", "2", "-o",
                                 str(tmp_path / "s.h5")])
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[:6] == [
        f"{tmp_path / 's.h5'}: 6 runs to do, 0 already stored (of 6)",
        "axes:",
        "  offsets: 0 mm, 24.1 mm (2 values)",
        "  striker.masses: 14.1 g (1 value)",
        "  materials.ptfe.youngs_modulus: 150 MPa, 474 MPa, 1.5 GPa (3 values)",
        "runs: 2 x 1 x 3 = 6"]
    from granchain.config import run_plan, si_text
    from granchain.sweep import STEP_COST_S

    cfg = load_config(path)
    fe = [s for s in cfg.scenes if s.offset > 0]
    steps = sum(run_plan(s).steps for s in fe)
    size = si_text(sum(run_plan(s).output_bytes for s in fe), "B")
    assert lines[7] == (f"  dem-fe: 3 runs, 3 to do: {steps:.3g} steps, {size} of histories, "
                        f"about {steps * STEP_COST_S['dem-fe']:.2g} s on one worker")
    assert lines[6].startswith("  chain1d: 3 runs, 3 to do: ")
    assert lines[8].startswith("estimate: about ") and "on 2 workers" in lines[8]


def test_a_study_sweep_stores_its_axes(tmp_path):
    """issue 16 item 1: a real sweep of a study stores each run's axes and sample, and a
    second sweep of it runs nothing (resume)."""
    path = _config(tmp_path, striker={"masses": ["28.2 g"]},
                   matrix={"striker.drop_height": ["1 cm", "2 cm"]})
    store = tmp_path / "run.h5"
    args = ["sweep", path, "-o", str(store), "--executor", "serial"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    summary = Store(store).summary
    assert list(summary["striker.drop_height"]) == [0.01, 0.02]
    assert (summary["status"] == "ok").all()
    s = Store(store)
    speeds = [s.run(rid).scene["striker"]["impact_velocity"] for rid in summary["run_id"]]
    assert speeds == [math.sqrt(2 * 9.81 * h) for h in (0.01, 0.02)]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0 and "0 run(s) done, 2 already stored" in r.stdout


def test_an_axis_listing_shows_a_zero_in_the_unit_of_its_other_values(tmp_path):
    """issue 16 item 2: Axis.lines() formats its values as the dry run's offsets line does
    (granchain.study.axes.values_text): a zero in the prefixed unit of the other values
    ("0 us, 1 us"), not "0 s"; the dry run prints the same line."""
    from granchain.study.axes import values_text

    path = _config(tmp_path, offsets=["24.1 mm"], striker={"masses": ["14.1 g"]},
                   matrix={"guides.rayleigh_beta": ["0 s", "1 us", "10 us"]})
    (axis,) = load_config(path).study.axes
    assert axis.lines() == ["guides.rayleigh_beta: 0 us, 1 us, 10 us (3 values)"]
    assert values_text([0.0, 11.4e-3, 40.5e-3], "length") == ["0 mm", "11.4 mm", "40.5 mm"]
    assert values_text([0, 3, 5], "int") == ["0", "3", "5"]  # no unit: nothing to borrow
    r = CliRunner().invoke(cli, ["sweep", path, "--dry-run", "-o", str(tmp_path / "s.h5")])
    assert r.exit_code == 0, r.output
    assert "  guides.rayleigh_beta: 0 us, 1 us, 10 us (3 values)" in r.stdout.splitlines()
