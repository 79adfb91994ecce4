"""Calibration (issue 17 item 3): known parameters recovered from synthetic data the model
made itself (noise-free: to a tight tolerance; with seeded noise: within three reported
standard errors), the refusals, a resumed calibration that runs nothing again, and the
calibrated config that reproduces the fitted runs."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from granchain.config import load_config
from granchain.executors import SerialExecutor
from granchain.sweep import run_sweep
from granchain.validation.calibrate import CalibrationError, calibrate
from granchain.validation.compare import compare_with_data
from granchain_cli.main import cli
from tests.helpers_child import counting

# a straight chain1d chain (the paper's, 21 beads): each run takes milliseconds
CONFIG = """\
# a straight chain for the calibration tests
name: cal
offsets: [0 mm]
striker:
  masses: [14.1 g, 678 g]
  drop_height: 1 cm          # v0 = sqrt(2 g h)
contact:
  alpha_n: 0.01
  friction: {steel_steel: 0.099, steel_guide: 0.04}
solver:
  model: chain1d
"""
TRUTH = {"contact.alpha_n": 0.02, "striker.drop_height": 0.015}
FITS = ["contact.alpha_n=0.001:0.1", "striker.drop_height=0.5 cm:3 cm"]
SIDECAR = "analysis: {preload: subtract}\ndefault_uncertainty: {peak_force: 0.01, impulse: 0.01}\n"
HEADER = "quantity,offset_mm,striker_mass_g,value,std,unit,source\n"


def _synthetic(folder, noise_seed: int | None = None):
    """peak_force and impulse of both strikers from the model at TRUTH (1 % uncertainty),
    with seeded Gaussian noise of that size when ``noise_seed`` is given."""
    config = folder / "cal.yaml"
    config.write_text(CONFIG)
    placeholder = folder / "truth.csv"
    placeholder.write_text(HEADER + "".join(f"{q},0,{m},1,,{u},model\n" for q, u in (
        ("peak_force", "N"), ("impulse", "N s")) for m in (14.1, 678)))
    placeholder.with_suffix(".yaml").write_text(SIDECAR)
    truth = load_config(config, [f"{k}={v!r}" for k, v in TRUTH.items()])
    run_sweep(truth, folder / "truth.h5", SerialExecutor())
    rows = compare_with_data(folder / "truth.h5", placeholder, folder / "truth-cmp").rows
    rng = np.random.default_rng(noise_seed) if noise_seed is not None else None
    lines = []
    for r in rows:
        m = r.measurement
        value = r.model + (0.01 * r.model * rng.normal() if rng is not None else 0.0)
        lines.append(f"{m.name},0,{m.striker_mass * 1e3:g},{value / m.scale!r},,{m.unit},model\n")
    data = folder / "synthetic.csv"
    data.write_text(HEADER + "".join(lines))
    data.with_suffix(".yaml").write_text(SIDECAR)
    return config, data


@pytest.fixture(scope="module")
def noise_free(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    config, data = _synthetic(folder)
    result = calibrate(config, data, FITS, folder / "out", SerialExecutor(), figures=False)
    return folder, config, data, result


def test_noise_free_synthetic_data_gives_back_the_parameters(noise_free):
    """issue 17 item 3: two keys (the damping alpha_n and the drop height) recovered from the
    model's own peak forces and impulses to 1e-6, the cost to ~0, from a start half-way off."""
    folder, _, _, result = noise_free
    assert [k.key for k in result.keys] == list(TRUTH)
    for k, value in zip(result.keys, result.values, strict=True):
        assert value == pytest.approx(TRUTH[k.key], rel=1e-6)
    assert [k.start for k in result.keys] == [0.01, 0.01]
    assert result.start.cost > 100.0  # the start is tens of standard uncertainties off
    assert result.final.cost < 1e-10
    assert np.all(np.abs(result.final.residuals) < 1e-5)
    # the Jacobian's standard errors: finite, positive, a correlation in (-1, 1)
    assert np.all(result.standard_errors > 0) and np.all(np.isfinite(result.standard_errors))
    assert abs(result.correlations[0, 1]) < 1 and result.correlations[0, 0] == pytest.approx(1)
    assert result.diff_step == 1e-2
    # every evaluation ran its two scenes, the finite differences 1 % from the point
    assert result.runs_run == 2 * result.evaluations
    # calibration.json: the fitted values and their covariance, in the keys' order
    report = json.loads((folder / "out" / "calibration.json").read_text())
    assert list(report["fitted"]) == list(TRUTH)
    assert [report["fitted"][k]["value"] for k in TRUTH] == list(result.values)
    cov = np.array(report["covariance"])
    assert np.sqrt(np.diag(cov)) == pytest.approx(result.standard_errors, rel=1e-12)


def test_seeded_noise_is_recovered_within_three_standard_errors(tmp_path):
    """issue 17 item 3: data with 1 % Gaussian noise (seeded): each fitted key within three
    of its reported standard errors of the truth."""
    config, data = _synthetic(tmp_path, noise_seed=17)
    with open(data, "a") as fh:  # a measurement this straight chain cannot give: left out
        fh.write("max_deflection,0,678,1.86,0.163,mm,x\n")
    result = calibrate(config, data, FITS, tmp_path / "out", SerialExecutor(), figures=False)
    assert result.excluded == {4: "not computable: chain1d runs have no max_deflection"}
    assert len(result.used) == 4
    for k, value, se in zip(result.keys, result.values, result.standard_errors, strict=True):
        assert abs(value - TRUTH[k.key]) < 3 * se, (k.key, value, se)
        assert abs(value - TRUTH[k.key]) > 1e-4 * TRUTH[k.key]  # the noise moved it
    assert 0 < result.final.cost < result.start.cost


def test_a_second_calibration_resumes_and_runs_nothing(noise_free):
    """issue 17 item 3: the same calibration again, into the same store: the same
    evaluations, each found in the store (same parameters, same run ids): no run."""
    folder, config, data, first = noise_free
    again = calibrate(config, data, FITS, folder / "out", SerialExecutor(), figures=False)
    assert again.runs_run == 0
    assert again.evaluations == first.evaluations
    assert np.array_equal(again.values, first.values)


def test_the_calibrated_config_reproduces_the_fitted_runs(noise_free):
    """issue 17 item 3: calibrated.yaml is the original with the fitted keys set (its
    comments kept, the fit stated on top): its scenes are the final evaluation's runs."""
    folder, _, _, result = noise_free
    path = folder / "out" / "calibrated.yaml"
    text = path.read_text()
    final_ids = {rid for row in result.final.rows for rid in row.run_ids}
    assert {s.run_id for s in load_config(path).scenes} == final_ids
    assert re.search(r"^#   contact\.alpha_n = 0\.02 ± \S+ \(bounds 0\.001 - 0\.1\)$", text, re.M)
    assert re.search(r"^  drop_height: 0\.015\d* m  # calibrated \(was 0\.01 m\); "
                     r"v0 = sqrt\(2 g h\)$", text, re.M)
    assert "# a straight chain for the calibration tests" in text
    assert load_config(path).name == "cal-calibrated"


def test_more_free_keys_than_independent_measurements_is_refused(tmp_path):
    """issue 17 item 3: two keys and one measurement (given twice: a repeat is not
    independent) are refused before anything runs."""
    config = tmp_path / "cal.yaml"
    config.write_text(CONFIG)
    data = tmp_path / "one.csv"
    data.write_text(HEADER + "peak_force,0,14.1,300,,N,a\npeak_force,0,14.1,301,,N,b\n")
    data.with_suffix(".yaml").write_text(SIDECAR)
    with pytest.raises(CalibrationError) as err:
        calibrate(config, data, FITS, tmp_path / "out", SerialExecutor())
    assert str(err.value) == (f"calibrate: 2 free keys but 1 independent measurement(s) of "
                              f"{data} the config's scenes give: a fit needs at least as many "
                              "measurements as keys")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fit, message", [
    ("contact.alpha=0:1", "--fit contact.alpha=0:1: contact.alpha: unknown config key (did you "
                          "mean 'contact.alpha_n'?)"),
    ("contact.alpha_n=0.2:0.1", "--fit contact.alpha_n=0.2:0.1: expected LO < HI, got LO = 0.2 "
                                "and HI = 0.1"),
    ("contact.alpha_n=0.1:0.1", "--fit contact.alpha_n=0.1:0.1: expected LO < HI, got LO = 0.1 "
                                "and HI = 0.1"),
    ("contact.alpha_n=-0.1:0.1", "--fit contact.alpha_n=-0.1:0.1: LO = -0.1 is outside what "
                                 "contact.alpha_n accepts: expected a value >= 0"),
    ("materials.steel_440c.poisson_ratio=0.2:0.6",
     "--fit materials.steel_440c.poisson_ratio=0.2:0.6: HI = 0.6 is outside what "
     "materials.steel_440c.poisson_ratio accepts: expected a Poisson ratio in (-1, 0.5)"),
    ("striker.drop_height=1 kg:2 kg", "--fit striker.drop_height=1 kg:2 kg: LO: expected a "
                                      "length, got '1 kg' ('kg' is not a unit of length (m))"),
    ("contact.alpha_n", "--fit contact.alpha_n: expected KEY=LO:HI, a dotted config key and its "
                        "bounds with their unit (e.g. contact.alpha_n=0.005:0.2 or "
                        "materials.ptfe.youngs_modulus=0.3 GPa:0.7 GPa)"),
    ("striker.masses=1 g:2 g", "--fit striker.masses=1 g:2 g: striker.masses is a matrix key "
                               "(the measurements' own scene key), not a constant to fit"),
    ("materials.wood.density=1:2", "--fit materials.wood.density=1:2: the config's scenes use "
                                   "no material 'wood'"),
    # issue 22 item 7: the article follows the kind ("an int key", not "a int key")
    ("beads.count=10:30", "--fit beads.count=10:30: beads.count is an int key; only a number "
                          "can be fitted"),
])
def test_bad_fits_are_refused_with_one_line(tmp_path, fit, message):
    """issue 17 item 3: an unknown key, LO >= HI, a bound outside the key's checks, a bound
    without its unit's dimension, a matrix key: one line each, before anything runs; issue 22
    item 7: a key's kind with its article ("an int key")."""
    config, data = tmp_path / "cal.yaml", tmp_path / "d.csv"
    config.write_text(CONFIG)
    data.write_text(HEADER + "peak_force,0,14.1,300,3,N,a\nimpulse,0,14.1,0.02,0.001,N s,b\n")
    with pytest.raises(CalibrationError) as err:
        calibrate(config, data, [fit], tmp_path / "out", SerialExecutor())
    assert str(err.value) == message


def test_a_finite_difference_step_below_one_percent_is_refused(tmp_path):
    """issue 17 item 3: the maximum deflection is chaotic at small perturbations (a 1e-9
    change of impact speed moves it by up to 0.74 %): a step below 1e-2 is refused."""
    with pytest.raises(CalibrationError, match=r"^--diff-step: expected a finite relative "
                                               r"step of at least 0\.01 .*got 1e-08$"):
        calibrate("x.yaml", "x.csv", FITS, tmp_path, diff_step=1e-8)
    # inf ran the start, then stepped the key to -inf: "--set contact.alpha_n=-inf: ..."
    for step in ("inf", "nan"):
        r = CliRunner().invoke(cli, ["calibrate", "configs/smoke.yaml", "x.csv", "--fit", FITS[0],
                                     "--diff-step", step, "-o", str(tmp_path / "out")])
        assert r.exit_code == 2
        assert r.output.strip().splitlines() == [
            "granchain: error: --diff-step: expected a finite relative step of at least 0.01 "
            "(the maximum deflection is chaotic at smaller perturbations: docs/validation.md), "
            f"got {step}"]
    assert not list(tmp_path.iterdir())


def test_the_command_line_resumes_and_reports_the_fit(noise_free):
    """issue 17 item 3: `granchain calibrate` prints the fitted values with their standard
    errors, the cost before and after and the residuals; into the noise-free calibration's
    store it runs nothing."""
    folder, config, data, first = noise_free
    result = CliRunner().invoke(cli, ["calibrate", str(config), str(data), "--fit", FITS[0],
                                      "--fit", FITS[1], "-o", str(folder / "out"),
                                      "--executor", "serial"], prog_name="granchain")
    assert result.exit_code == 0, result.output
    out = result.stdout
    se = first.standard_errors
    assert f"  contact.alpha_n = {first.values[0]:.6g} ± {se[0]:.2g}  (start 0.01, bounds " \
           "0.001 - 0.1)" in out
    assert "finite-difference step 0.01 (relative)" in out
    assert f"{first.evaluations} evaluation(s), 0 run(s) run" in out
    assert re.search(r"cost 0\.5 sum z\^2: \S+ at the start -> \S+, chi\^2 / dof = \S+ "
                     r"\(dof 2\)", out)
    assert re.search(r"^evaluation 1: contact\.alpha_n = 0\.01, striker\.drop_height = 0\.01: "
                     r"cost \S+ \(0 of 2 run\(s\) run\)$", result.stderr, re.M)
    assert math.isfinite(first.reduced_chi2)


def test_each_evaluation_runs_exactly_the_scenes_the_data_needs():
    """issue 17 item 3: the paper's config restricted to the data's offsets and masses: the
    paper's measurements need its four scenes at 0 and 40.5 mm for 14.1 and 678 g (run ids
    as in the full matrix), an energy ratio alone its curved scene and the straight partner."""
    from pathlib import Path

    from granchain.validation.calibrate import needed_scenes
    from granchain.validation.data import load_data

    paper = load_config("configs/paper.yaml")
    wanted = {(round(s.offset, 6), round(s.striker.mass, 6)): s.run_id for s in paper.scenes}
    data = load_data(Path(__file__).parent / "data" / "yang2012_measured.csv")
    scenes = needed_scenes("configs/paper.yaml", [], data, [])
    assert sorted(s.run_id for s in scenes.config.scenes) == sorted(
        wanted[key] for key in ((0.0, 0.0141), (0.0, 0.678), (0.0405, 0.0141), (0.0405, 0.678)))
    assert scenes.unmatched == {}
    ratio_only = dataclasses.replace(data, measurements=data.measurements[-1:])
    scenes = needed_scenes("configs/paper.yaml", [], ratio_only, ["contact.alpha_n=0.02"])
    assert sorted((s.offset, s.striker.mass) for s in scenes.config.scenes) == [
        (0.0, 0.678), (0.0405, 0.678)]
    assert {s.contact.alpha_n for s in scenes.config.scenes} == {0.02}


def test_the_calibrated_text_keeps_the_config_and_sets_each_form_of_key():
    """issue 17 item 3: fitted keys written into the paper's config text in place: a block
    key (its comment kept), a flow mapping's entry, one role of a per-role key (the scalar
    becomes a map), a key the config did not have; the text reads as the config with those
    keys set."""
    from granchain.config import apply_overrides, parse_yaml
    from granchain.validation.calibrate import set_in_text

    text = open("configs/paper.yaml").read()
    sets = {"guides.rayleigh_alpha": "3 Hz", "materials.ptfe.youngs_modulus": "5e8 Pa",
            "contact.alpha_n.steel_guide": "0.05", "sensor.stiffness": "1e8 N/m"}
    expected = apply_overrides(parse_yaml(text, "paper"), [f"{k}={v}" for k, v in sets.items()])
    for key, value in sets.items():
        text = set_in_text(text, key.split("."), value, "calibrated", expected)
    assert parse_yaml(text, "paper") == expected
    assert "  rayleigh_alpha: 3 Hz  # calibrated; the paper used no structural damping\n" in text
    assert ("  ptfe: {youngs_modulus: 5e8 Pa, poisson_ratio: 0.46, density: 4302 kg/m^3}  "
            "# youngs_modulus calibrated\n") in text
    assert "  alpha_n: {steel_guide: 0.05, steel_steel: 0.01}  # steel_guide calibrated\n" in text
    assert "sensor:\n  material: steel_440c\n  stiffness: 1e8 N/m  # calibrated\n" in text
    assert text.startswith("# The full experiment of Yang, Dunatunga & Daraio")


# each chain1d run ~0.2 s (t_end 60 ms): a calibration lasts long enough to be stopped
SLOW = ["--set", "solver.t_end=60 ms", "--set", "solver.sample_rate=500 kHz"]
EVALUATION = re.compile(r"^(evaluation \d+: .*): cost \S+ \((\d+) of (\d+) run\(s\) run\)$")


def test_a_calibration_stopped_by_sigterm_resumes_and_runs_nothing_twice(tmp_path):
    """issue 17 item 3: SIGTERM mid-calibration (as `kill`, `scancel` send it) stops it as
    it stops a sweep: the store committed (no journal left), one line saying how to resume,
    no traceback, exit 143. The same command then finds every run the stopped one finished:
    its evaluations run nothing again, and the runs of the two together are the store's
    runs, each once."""
    import shlex
    import signal
    import subprocess

    from granchain.store import Store, journal_dir
    from tests.test_sweep_resume import GRANCHAIN

    config, data = _synthetic(tmp_path)
    out = tmp_path / "out"
    store = out / "calibration.h5"
    args = ["calibrate", str(config), str(data), "--fit", FITS[0], "--fit", FITS[1], "-o",
            str(out), "--executor", "serial", "--max-evaluations", "3", *SLOW]
    proc = subprocess.Popen([GRANCHAIN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    finished = []
    try:
        while len(finished) < 2 and (line := proc.stderr.readline()):
            if found := EVALUATION.match(line.rstrip("\n")):
                finished.append(found)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(finished) == 2 and proc.returncode == 143, err
    assert "Traceback" not in err
    assert err.splitlines()[-1] == (f"terminated: every finished run is saved in {store}; "
                                    f"resume with: granchain {shlex.join(args)}")
    assert not journal_dir(store).exists()
    stored = set(Store(store).run_ids())
    assert len(stored) >= sum(int(f.group(2)) for f in finished) > 0
    resumed = CliRunner().invoke(cli, args, prog_name="granchain")
    assert resumed.exit_code == 0, resumed.output
    again = [EVALUATION.match(line) for line in resumed.stderr.splitlines()
             if line.startswith("evaluation ")]
    assert [(f.group(1), f.group(2)) for f in again[:2]] == [(f.group(1), "0") for f in finished]
    ran = sum(int(f.group(2)) for f in again)
    assert len(set(Store(store).run_ids())) == len(stored) + ran


def test_the_evaluation_limit_counts_every_evaluation_and_returns_the_best(tmp_path):
    """issue 17 item 3: --max-evaluations 4 with two keys is exactly four evaluations of the
    model: the start, the two Jacobian columns (each key 1 % up), one step; each ran its two
    scenes. The fit stops there, saying so, its result the evaluation of least cost; the
    command line into the same store reports the same, running nothing."""
    config, data = _synthetic(tmp_path)
    seen = []
    result = calibrate(config, data, FITS, tmp_path / "out", SerialExecutor(),
                       max_evaluations=4, on_evaluation=seen.append, figures=False)
    assert [e.number for e in seen] == [1, 2, 3, 4]
    assert result.evaluations == 4 and result.runs_run == 8
    start, up_alpha, up_height = ([e.values[k] for k in TRUTH] for e in seen[:3])
    assert start == [0.01, 0.01]
    assert up_alpha == pytest.approx([0.0101, 0.01], rel=1e-12)
    assert up_height == pytest.approx([0.01, 0.0101], rel=1e-12)
    best = min(seen, key=lambda e: e.cost)
    assert result.final is best and best.number == 4 and best.cost < result.start.cost
    assert list(result.values) == [best.values[k] for k in TRUTH]
    assert result.message == ("stopped at the evaluation limit (4 evaluations): the result "
                              "is the evaluation of least cost so far (evaluation 4), its "
                              "standard errors from the last Jacobian")
    assert np.all(np.isfinite(result.standard_errors))
    report = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert report["message"] == result.message and report["evaluations"] == 4
    cli_run = CliRunner().invoke(cli, ["calibrate", str(config), str(data), "--fit", FITS[0],
                                       "--fit", FITS[1], "-o", str(tmp_path / "cli"),
                                       "--store", str(tmp_path / "out" / "calibration.h5"),
                                       "--executor", "serial", "--max-evaluations", "4"],
                                 prog_name="granchain")
    assert cli_run.exit_code == 0, cli_run.output
    assert f"4 evaluation(s), 0 run(s) run (the rest read from {tmp_path}" in cli_run.stdout
    assert "relative); stopped at the evaluation limit (4 evaluations)" in cli_run.stdout
    assert len([line for line in cli_run.stderr.splitlines()
                if line.startswith("evaluation ")]) == 4


def test_the_cost_tolerance_is_scipys_ftol(tmp_path):
    """issue 17 item 3: on the seeded noisy data (a cost that does not go to 0) a coarse
    cost tolerance, 0.5, stops on scipy's ftol after fewer evaluations than the default
    1e-3 (which also recovers the noise-free parameters to 1e-6: the test above); one
    outside (0, 1) is refused in one line before anything runs."""
    config, data = _synthetic(tmp_path, noise_seed=17)
    store = tmp_path / "calibration.h5"
    fine = calibrate(config, data, FITS, tmp_path / "fine", SerialExecutor(),
                     store_path=store, figures=False)
    coarse = calibrate(config, data, FITS, tmp_path / "coarse", SerialExecutor(),
                       store_path=store, figures=False, cost_tolerance=0.5)
    assert coarse.message == "`ftol` termination condition is satisfied."
    assert coarse.evaluations < fine.evaluations and coarse.runs_run == 0
    assert coarse.final.cost >= fine.final.cost
    for bad in (0.0, 1.0, -1e-3):
        with pytest.raises(CalibrationError) as err:
            calibrate(config, data, FITS, tmp_path / "bad", cost_tolerance=bad)
        assert str(err.value) == ("--cost-tolerance: expected a relative change of the cost "
                                  f"in (0, 1), got {bad:g}")
    assert not (tmp_path / "bad").exists()


# --- issue 22 item 3: what the data cannot determine ---------------------------------------

NO_EFFECT = "contact.friction.steel_guide=0.01:0.2"  # a straight chain1d chain has no guides


def test_a_key_with_no_effect_on_the_data_is_not_determined_and_not_written(tmp_path):
    """issue 22 item 3: the guides' friction moves nothing a straight chain1d run computes:
    its Jacobian column is 0, the scaled Jacobian's smallest singular value 0 (condition
    number infinite). It is reported as not determined, with its direction and no standard
    error (pinv(JᵀJ) printed '± 0'); calibrated.yaml is not written, the command exits 1
    saying so, and writes it only with --allow-undetermined. The key the data fix (alpha_n,
    from the seeded noisy data, the drop height set to the truth's) keeps its standard
    error, the truth within three of it (a coarse cost tolerance: fewer evaluations)."""
    config, data = _synthetic(tmp_path, noise_seed=17)
    config.write_text(CONFIG.replace("drop_height: 1 cm", "drop_height: 1.5 cm"))
    fits = [FITS[0], NO_EFFECT]
    result = calibrate(config, data, fits, tmp_path / "out", SerialExecutor(), figures=False,
                       cost_tolerance=0.5)
    assert result.undetermined == ["contact.friction.steel_guide"]
    d = result.determined
    assert d.singular_values[0] > 0 and d.singular_values[1] == 0.0
    assert d.condition == math.inf
    assert [(value, list(v)) for value, v in d.directions] == [(0.0, [0.0, 1.0])]
    se = result.standard_errors
    assert se[0] > 0 and math.isnan(se[1])
    assert abs(result.values[0] - TRUTH["contact.alpha_n"]) < 3 * se[0]
    assert "  contact.friction.steel_guide = 0.04 (not determined by these data: no standard " \
           "error)  (start 0.04, bounds 0.01 - 0.2)" in result.lines
    assert "  near-null direction (singular value 0): +1 contact.friction.steel_guide" in \
        result.lines
    assert any(line.startswith("scaled Jacobian (d z / d (value / start value)) at the "
                               "solution: singular values ") and line.endswith(
        ", 0; condition number inf") for line in result.lines)
    assert not any("± 0 " in line or line.endswith("± 0") for line in result.lines)
    out = tmp_path / "out"
    assert not (out / "calibrated.yaml").exists()
    assert [p.name for p in result.files] == ["calibration.md", "calibration.json",
                                              "data_comparison.csv", "data_comparison.md"]
    report = json.loads((out / "calibration.json").read_text())
    steel_guide = report["fitted"]["contact.friction.steel_guide"]
    assert (steel_guide["standard_error"], steel_guide["determined"]) == (None, False)
    assert report["fitted"]["contact.alpha_n"]["standard_error"] == result.standard_errors[0]
    assert report["condition_number"] is None and report["calibrated_config_written"] is False
    assert report["undetermined"] == [{"singular_value": 0.0, "direction": {
        "contact.alpha_n": 0.0, "contact.friction.steel_guide": 1.0}}]
    assert "| contact.friction.steel_guide | 0.04 | not determined by these data |" in \
        (out / "calibration.md").read_text()

    def cli_run(*extra):
        return CliRunner().invoke(cli, ["calibrate", str(config), str(data),
                                        *(a for f in fits for a in ("--fit", f)), "-o",
                                        str(out), "--executor", "serial",
                                        "--cost-tolerance", "0.5", *extra],
                                  prog_name="granchain")

    allowed = cli_run("--allow-undetermined")  # the same store: nothing runs again
    assert allowed.exit_code == 0, allowed.output
    text = (out / "calibrated.yaml").read_text()
    assert "#   contact.friction.steel_guide = 0.04 (not determined by these data: no " \
           "standard error) (bounds 0.01 - 0.2)\n" in text
    assert "# Written with --allow-undetermined: contact.friction.steel_guide not determined " \
           "by these data" in text
    refused = cli_run()
    assert refused.exit_code == 1
    assert refused.stderr.splitlines()[-1] == (
        "calibrate: contact.friction.steel_guide not determined by these data: "
        f"{out / 'calibrated.yaml'} not written (the report says which directions; fit fewer "
        "keys, add measurements that move them, or give --allow-undetermined to write it)")
    assert not (out / "calibrated.yaml").exists()  # the earlier one is not left standing
    assert "Traceback" not in refused.output


def test_singular_values_below_1e_6_of_the_largest_are_the_undetermined_directions():
    """issue 22 item 3: the scaled Jacobian's singular values decide: two keys that move the
    residuals only together (proportional columns, or to 1e-9) are one near-null direction
    naming both, with no standard error for either; a third key the data fix keeps its
    covariance; a well-conditioned Jacobian has none and (JᵀJ)⁻¹ as its covariance."""
    from granchain.validation.calibrate import FitKey, determination, direction_text

    a = np.array([1.0, 2.0, 3.0, 4.0])
    c = np.array([2.0, -1.0, 0.0, 0.0])  # orthogonal to a: its variance is 1 / |c|^2
    scale = np.array([2.0, 0.5, 10.0])
    keys = [FitKey(k, "dimensionless", 0.0, 1.0, 0.5, "") for k in ("a", "b", "c")]
    for tilt in (0.0, 1e-9):
        jac = np.column_stack([a, 2.0 * a + tilt * np.array([0, 1, 0, -1]), c])
        d = determination(jac, scale)
        assert d.undetermined == (0, 1)
        ((value, v),) = d.directions
        assert value < 1e-6 * d.singular_values[0]
        assert v == pytest.approx(np.array([2.0, -1.0, 0.0]) / math.sqrt(5.0), abs=1e-6)
        assert direction_text(keys, v) == "+0.894 a -0.447 b"
        assert d.condition > 1e6
        assert np.isnan(d.covariance[:2]).all() and np.isnan(d.covariance[:, :2]).all()
        assert d.covariance[2, 2] == pytest.approx(scale[2] ** 2 / (c @ c), rel=1e-9)
    well = np.column_stack([a, c])
    d = determination(well, scale[:2])
    assert d.directions == [] and d.undetermined == ()
    assert d.condition == pytest.approx(np.linalg.cond(well), rel=1e-12)
    assert d.covariance == pytest.approx(np.linalg.inv(well.T @ well) * np.outer(scale[:2],
                                                                                scale[:2]),
                                         rel=1e-10)
    # 10^5 residuals (issue 22 item 6: data at any size): V whole, U not 10^5 x 10^5
    tall = np.random.default_rng(22).normal(size=(100_000, 2))
    assert determination(tall, scale[:2]).directions == []


def test_a_key_on_its_bound_with_an_error_wider_than_its_range_is_not_fixed(tmp_path):
    """issue 22 item 3: alpha_n fitted within 0.0100 - 0.0101 to data made at 0.02 ends on a
    bound with a standard error (about 1e-3) ten times the bounds' range: it is reported as
    'at its bound, not fixed by the data' with that standard error, and written."""
    config, data = _synthetic(tmp_path)
    result = calibrate(config, data, ["contact.alpha_n=0.0100:0.0101"], tmp_path / "out",
                       SerialExecutor(), figures=False)
    assert result.at_bound == ["contact.alpha_n"] and result.undetermined == []
    se = result.standard_errors[0]
    assert se > 0.0101 - 0.0100
    assert result.state(0) == "at its bound, not fixed by the data"
    v = result.values[0]
    assert f"  contact.alpha_n = {v:.6g} ± {se:.2g}  (start 0.01, bounds 0.01 - 0.0101) (at its " \
           "bound, not fixed by the data)" in result.lines
    text = (tmp_path / "out" / "calibrated.yaml").read_text()
    assert f"#   contact.alpha_n = {v:.6g} ± {se:.2g} (bounds 0.01 - 0.0101) at its bound, not " \
           "fixed by the data\n" in text
    report = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert report["fitted"]["contact.alpha_n"]["state"] == "at its bound, not fixed by the data"
    assert report["fitted"]["contact.alpha_n"]["standard_error"] == se


def test_calibrate_bookkeeping_is_per_distinct_scene_not_per_row(tmp_path, monkeypatch):
    """issue 22 item 6: the same calibration (alpha_n, three evaluations) on the synthetic
    data's four measurements repeated 25 and 250 times: the same runs, the same number of
    scene-value comparisons and model evaluations (before: every row matched against every
    scene and evaluated in every evaluation), the same fitted value."""
    from granchain.validation import compare

    config, data = _synthetic(tmp_path)
    text = data.read_text().splitlines(keepends=True)
    counts: dict[str, int] = {}


    monkeypatch.setattr(compare, "same_value", counting(counts, "same_value", compare.same_value))
    monkeypatch.setattr(compare.Evaluator, "value",
                        counting(counts, "model values", compare.Evaluator.value))
    seen = []
    for repeats in (25, 250):
        many = tmp_path / f"many{repeats}.csv"
        many.write_text(text[0] + "".join(text[1:]) * repeats)
        many.with_suffix(".yaml").write_text(SIDECAR)
        counts.clear()
        result = calibrate(config, many, [FITS[0]], tmp_path / f"out{repeats}",
                           SerialExecutor(), store_path=tmp_path / "cal.h5", max_evaluations=3,
                           figures=False)
        assert len(result.used) == 4 * repeats
        seen.append((dict(counts), result.evaluations, list(result.values)))
    assert seen[0] == seen[1]
    assert seen[0][0]["model values"] == 4 * 3  # four measurements, three evaluations


def test_an_output_folder_that_would_replace_the_config_is_refused(tmp_path):
    """`calibrate DIR/calibrated.yaml data.csv -o DIR` (calibrating again from a calibrated
    config, as configs/calibrated.yaml) replaced the config it was given with its result,
    and deleted it where it wrote none (an undetermined key). Now one line before anything
    runs, exit 2, the config byte for byte, no store made."""
    config = tmp_path / "calibrated.yaml"
    config.write_text(Path("configs/smoke.yaml").read_text())
    data = tmp_path / "data.csv"
    data.write_text("quantity,offset_mm,striker_mass_g,value,std,unit\n"
                    "peak_force,0,14.1,234,10,N\n")
    before = config.read_bytes()
    r = CliRunner().invoke(cli, ["calibrate", str(config), str(data), "--fit",
                                 "contact.alpha_n=0.005:0.2", "-o", str(tmp_path)],
                           prog_name="granchain")
    assert r.exit_code == 2
    assert r.stderr == (f"granchain: error: -o {tmp_path}: expected a folder whose outputs "
                        f"replace none of the inputs, got the folder of CONFIG {config} (its "
                        "calibrated.yaml is one of the outputs); give another folder\n")
    assert config.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibrated.yaml", "data.csv"]
