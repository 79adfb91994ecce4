"""sweep --dry-run on every config: the axes, the run count, the runs by model level with
their steps and wall time, and what the store already holds (issue 16 item 1)."""

from __future__ import annotations

from pathlib import Path

import yaml
from click.testing import CliRunner

from granchain.config import load_config, run_plan, si_text
from granchain.store import StoreWriter
from granchain.sweep import STEP_COST_S
from granchain_cli.main import cli
from granchain_cli.sweep import clock_text
from tests.helpers_store import make_store, raw_config
from tests.test_store_damage import damage

PAPER = "configs/paper.yaml"
POINTS = dict(offsets_mm=(0.0, 40.5), masses_g=(14.1, 113.0, 678.0))


def _dry(*args: str):
    r = CliRunner().invoke(cli, ["sweep", *args, "--dry-run"])
    assert r.exit_code == 0, r.output
    return r.stdout.splitlines()


def _config(tmp_path: Path) -> str:
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(raw_config(**POINTS)))
    return str(path)


def test_a_plain_config_lists_its_axes_runs_levels_and_estimate(tmp_path):
    """issue 16 item 1: the dry run of configs/paper.yaml (no study section) lists its two
    axes in the units the config gives, 4 x 13 = 52 runs, the 13 straight chain1d runs and
    the 39 curved dem-fe runs with their steps and time, and the wall time on -j 2."""
    store = tmp_path / "paper.h5"
    lines = _dry(PAPER, "-j", "2", "-o", str(store))
    masses = ("14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, 56.5 g, 113 g, 226 g, 339 g, "
              "452 g, 565 g, 678 g")
    assert lines[:5] == [f"{store}: 52 runs to do, 0 already stored (of 52)",
                         "axes:",
                         "  offsets: 0 mm, 11.4 mm, 24.1 mm, 40.5 mm (4 values)",
                         f"  striker.masses: {masses} (13 values)",
                         "runs: 4 x 13 = 52"]
    scenes = load_config(PAPER).scenes
    seconds = 0.0
    for line, level, runs in zip(lines[5:7], ("chain1d", "dem-fe"), (13, 39), strict=True):
        group = [s for s in scenes if (s.offset > 0) == (level == "dem-fe")]
        steps = sum(run_plan(s).steps for s in group)
        size = si_text(sum(run_plan(s).output_bytes for s in group), "B")
        assert len(group) == runs and {run_plan(s).level for s in group} == {level}
        assert line.startswith(f"  {level}: {runs} runs, {runs} to do: {steps:.3g} steps, "
                               f"{size} of histories, about "), line
        seconds += steps * STEP_COST_S[level]  # 21 beads: the cost's own bead count
    assert 5 < seconds / 2 < 60  # so shown in whole seconds
    assert lines[7].startswith(f"estimate: about {clock_text(seconds / 2)} on 2 workers ")
    assert len(lines) == 8 and not store.exists()


def test_the_listing_says_what_the_store_holds_and_what_a_resume_runs(tmp_path):
    """issue 16 item 1: with a store, the dry run says how many of the config's runs it
    holds (ok, failed) and how many a resume runs, per model level too; --retry-failed
    counts the failed ones in."""
    store = make_store(tmp_path / "s.h5", **POINTS, failed=[(40.5, 113.0)],
                       missing=[(0.0, 678.0), (40.5, 678.0)])
    before = store.read_bytes()
    cfg = _config(tmp_path)
    lines = _dry(cfg, "-o", str(store))
    assert lines[0] == (f"{store}: 2 runs to do, 4 already stored (of 6), 1 of them failed "
                        "(run them again with --retry-failed)")
    assert lines[4] == "runs: 2 x 3 = 6"
    assert lines[5].startswith("  chain1d: 3 runs, 1 to do: ")
    assert lines[6].startswith("  dem-fe: 3 runs, 1 to do: ")
    assert lines[7] == "stored: 4 of 6 runs (3 ok, 1 failed); a resume runs 2"
    retry = _dry(cfg, "-o", str(store), "--retry-failed")
    assert retry[6].startswith("  dem-fe: 3 runs, 2 to do: ")
    assert retry[7] == ("stored: 4 of 6 runs (3 ok, 1 failed); a resume runs 3 "
                        "(1 stored as failed, with --retry-failed)")
    full = make_store(tmp_path / "full.h5", **POINTS)
    done = _dry(cfg, "-o", str(full))
    assert done[5:8] == ["  chain1d: 3 runs, 0 to do", "  dem-fe: 3 runs, 0 to do",
                         "stored: 6 of 6 runs (6 ok, 0 failed); a resume runs 0"]
    assert done[8].startswith("estimate: about 0 s on ")
    assert store.read_bytes() == before  # a dry run writes nothing


def test_a_run_whose_data_cannot_be_read_is_not_counted_as_stored(tmp_path):
    """issue 16 item 1: a run whose data is damaged (its index record still reads) is not
    stored for the dry run, as for the sweep's writer, which runs it again."""
    store = make_store(tmp_path / "s.h5", **POINTS)
    lost = damage(store, "data")
    lines = _dry(_config(tmp_path), "-o", str(store))
    assert lines[0] == f"{store}: 1 run to do, 5 already stored (of 6)"
    assert "stored: 5 of 6 runs (5 ok, 0 failed); a resume runs 1 (1 stored but " \
           "unreadable)" in lines
    with StoreWriter(store) as writer:  # what the sweep finds: the same five
        assert len(writer.statuses()) == 5 and not lost & set(writer.statuses())


def _ensemble(tmp_path: Path, **sections) -> str:
    raw = raw_config(offsets_mm=(0.0, 24.1), masses_g=(14.1,), extra={
        "guides": {"elements": 20}, "solver": {"t_end": "3 ms"},
        "uncertainty": {"seed": 3, "inputs": {
            "striker.drop_height": {"normal": ["nominal", "0.5 mm"]},
            "offsets": {"uniform": ["-0.5 %", "0.5 %"]}}}})
    raw["uncertainty"] |= sections.pop("uncertainty", {})
    path = tmp_path / "ensemble.yaml"
    path.write_text(yaml.safe_dump(raw | sections, sort_keys=False))
    return str(path)


def test_an_ensemble_lists_its_nominal_axes_then_its_uncertainty(tmp_path):
    """issue 16 item 1: the dry run of an ensemble lists the offsets and striker masses as
    configured (not the drawn values), then the uncertainty section (inputs with their
    distributions as written, samples, sampling, seed) and the runs as matrix x samples."""
    store = tmp_path / "e.h5"
    path = _ensemble(tmp_path, uncertainty={"samples": 4, "sampling": "lhs"})
    lines = _dry(path, "-o", str(store))
    assert lines[:8] == [f"{store}: 8 runs to do, 0 already stored (of 8)",
                         "axes:",
                         "  offsets: 0 mm, 24.1 mm (2 values)",
                         "  striker.masses: 14.1 g (1 value)",
                         "uncertainty: 2 inputs, 4 samples per scene, sampling lhs, seed 3",
                         "  offsets: {uniform: [-0.5 %, 0.5 %]}",
                         "  striker.drop_height: {normal: [nominal, 0.5 mm]}",
                         "runs: 2 x 1 x 4 samples = 8"]
    assert lines[8].startswith("  chain1d: 4 runs, 4 to do: ")
    assert lines[9].startswith("  dem-fe: 4 runs, 4 to do: ")


def test_a_sensitivity_study_counts_distinct_runs_and_the_rows_that_collapse(tmp_path):
    """issue 16 item 1: with a sensitivity section the listing gives Saltelli's N, D and
    N (D + 2) rows per scene, and the runs as distinct runs: a straight scene ignores the
    offset's draw, so its row that differs from another in the offset's column alone
    (N of them) repeats that row's run."""
    store = tmp_path / "s.h5"
    path = _ensemble(tmp_path, sensitivity={"method": "sobol", "samples": 2}, uncertainty={
        "inputs": {"striker.drop_height": {"normal": ["nominal", "0.5 mm"]},
                   "offsets": {"uniform": ["-0.5 %", "0.5 %"]},
                   "beads.mass": {"normal": ["nominal", "0.1 %"]}}})
    lines = _dry(path, "-o", str(store))
    assert lines[:9] == [f"{store}: 18 runs to do, 0 already stored (of 18)",
                         "axes:",
                         "  offsets: 0 mm, 24.1 mm (2 values)",
                         "  striker.masses: 14.1 g (1 value)",
                         "uncertainty: 3 inputs, Saltelli's design for Sobol' indices "
                         "(first order and total): N = 2, D = 3, N (D + 2) = 10 rows per "
                         "scene, seed 3",
                         "  beads.mass: {normal: [nominal, 0.1 %]}",
                         "  offsets: {uniform: [-0.5 %, 0.5 %]}",
                         "  striker.drop_height: {normal: [nominal, 0.5 mm]}",
                         "runs: 2 x 1 x 10 rows = 20, 18 distinct (2 rows repeat another "
                         "row's run: a straight scene ignores the offset's draw)"]
    assert lines[9].startswith("  chain1d: 8 runs, 8 to do: ")
    assert lines[10].startswith("  dem-fe: 10 runs, 10 to do: ")
    cfg = load_config(path)
    assert len(cfg.study.points) == 20 and len({s.run_id for s in cfg.scenes}) == 18
