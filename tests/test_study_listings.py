"""The dry run and the listings of a study as a user reads them (issue 22 item 7): values as
a config writes them (never a Python repr), counts in the right number, and the missing
runs of a matrix store named by their axis values."""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from click.testing import CliRunner

from granchain import report
from granchain.config import build_config, read_yaml
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.helpers_store import synthetic_result

SMOKE = "configs/smoke.yaml"  # straight chain1d, 14.1 g, 28.2 g and 678 g


def _dry(tmp_path: Path, raw: dict) -> list[str]:
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    r = CliRunner().invoke(cli, ["sweep", str(path), "--dry-run", "-j", "2", "-o",
                                 str(tmp_path / "s.h5")])
    assert r.exit_code == 0, r.output
    return r.stdout.splitlines()


def test_the_dry_run_shows_values_as_a_config_writes_them_in_the_right_number(tmp_path):
    """issue 22 item 7: the dry run lists true / false and auto as a config writes them
    (at e2f98d4: True, False), one value as "1 value" (not "1 values"), and its counts as
    "4 runs", "2 workers", "1 input", "7 rows repeat" (not "run(s)", "worker(s)", ...)."""
    raw = {"name": "vals", "offsets": ["4 mm"], "striker": {"masses": ["14.1 g"]},
           "beads": {"count": 5}, "guides": {"elements": 20}, "solver": {"t_end": "3 ms"},
           "matrix": {"guides.rigid": [True, False], "solver.dt": ["auto", "0.1 us"],
                      "beads.count": [5]}}
    lines = _dry(tmp_path, raw)
    assert lines[:7] == [f"{tmp_path / 's.h5'}: 4 runs to do, 0 already stored (of 4)",
                         "axes:",
                         "  offsets: 4 mm (1 value)",
                         "  striker.masses: 14.1 g (1 value)",
                         "  guides.rigid: true, false (2 values)",
                         "  solver.dt: auto, 100 ns (2 values)",
                         "  beads.count: 5 (1 value)"]
    assert lines[7] == "runs: 1 x 1 x 2 x 2 x 1 = 4"
    assert lines[8].startswith("  dem2d: 2 runs, 2 to do: ")
    assert lines[-1].startswith("estimate: about ") and " on 2 workers " in lines[-1]
    assert not any("(s)" in line or "True" in line for line in lines)
    one = {"name": "uq", "offsets": ["0 mm", "24.1 mm"], "striker": {"masses": ["14.1 g"]},
           "guides": {"elements": 20}, "solver": {"t_end": "3 ms"},
           "uncertainty": {"seed": 3, "inputs": {
               "offsets": {"uniform": ["-0.5 %", "0.5 %"]}}},
           "sensitivity": {"method": "sobol", "samples": 2}}
    lines = _dry(tmp_path, one)
    assert lines[4] == ("uncertainty: 1 input, Saltelli's design for Sobol' indices (first "
                        "order and total): N = 2, D = 1, N (D + 2) = 6 rows per scene, seed 3")
    assert lines[6] == ("runs: 2 x 1 x 6 rows = 12, 5 distinct (7 rows repeat another row's "
                        "run: the keys they differ in do not enter their scenes)")


def test_the_missing_runs_of_a_matrix_store_are_named_by_their_axis_values(tmp_path):
    """issue 22 item 7: show and report.md list the missing runs of a matrix store by offset
    and striker mass and each missing point's axis values; at e2f98d4 the list named the
    masses alone, one per missing point ("M = 14.1, 14.1, 28.2 g"), so the missing points
    could not be told apart."""
    raw = read_yaml(SMOKE) | {"matrix": {"beads.count": [15, 21],
                                         "materials.ptfe.youngs_modulus": ["0.3 GPa", "1.2 GPa"]}}
    cfg = build_config(raw)
    store = tmp_path / "m.h5"
    with StoreWriter(store) as writer:
        for i, scene in enumerate(cfg.scenes):
            if i not in (1, 2, 7):
                writer.write(synthetic_result(scene), scene.to_json(), json.dumps(raw),
                             scene_meta(scene))
    expected = [
        "missing at Δ = 0 mm, M = 14.1 g: beads.count = 15, materials.ptfe.youngs_modulus = "
        "1.2 GPa; beads.count = 21, materials.ptfe.youngs_modulus = 0.3 GPa",
        "missing at Δ = 0 mm, M = 28.2 g: beads.count = 21, materials.ptfe.youngs_modulus = "
        "1.2 GPa"]
    r = CliRunner().invoke(cli, ["show", str(store)])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    at = lines.index("config smoke: 12 run(s) planned, 9 stored (9 ok, 0 failed), 3 missing.")
    assert lines[at + 1:at + 3] == expected
    report.write_report(store, tmp_path / "report")
    md = (tmp_path / "report" / "report.md").read_text()
    assert all(line in md for line in expected)


def test_the_dry_run_counts_a_per_bead_input_as_a_column_per_bead(tmp_path):
    """issue 23 item 7: the dry run states a per_bead input's columns (one per bead) and
    Saltelli's D and rows from them; the input is listed as written, per_bead with it."""
    raw = {"name": "pb", "offsets": ["0 mm"], "striker": {"masses": ["28.2 g"]},
           "beads": {"count": 4}, "solver": {"t_end": "2 ms"},
           "uncertainty": {"seed": 3, "inputs": {
               "beads.radius": {"normal": ["nominal", "1 %"], "per_bead": True},
               "striker.drop_height": {"normal": ["nominal", "1 %"]}}},
           "sensitivity": {"method": "sobol", "samples": 2}}
    lines = _dry(tmp_path, raw)
    at = next(i for i, line in enumerate(lines) if line.startswith("uncertainty: "))
    assert lines[at:at + 3] == [
        "uncertainty: 2 inputs (5 columns: one per bead of a per_bead input), Saltelli's "
        "design for Sobol' indices (first order and total): N = 2, D = 5, N (D + 2) = 14 "
        "rows per scene, seed 3",
        "  beads.radius: {normal: [nominal, 1 %], per_bead: true}",
        "  striker.drop_height: {normal: [nominal, 1 %]}"]
