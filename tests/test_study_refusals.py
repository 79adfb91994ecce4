"""Studies that refuse what they cannot mean, and huge matrices that answer at once (issue 22
item 2): a key drawn and swept, a per-role map as an axis value, repeated offsets or masses,
the size refusal before any point is made, the dry run of a 10^6-point matrix in seconds and
bounded memory, and the checks that need every run id done by the sweep past
study.FULL_CHECK_POINTS."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from granchain import study
from granchain.config import ConfigError, _StudyBase, build_config, load_config, read_yaml, run_plan
from granchain.store import Store
from granchain.sweep import run_sweep
from granchain_cli.main import cli
from tests.helpers_child import run_measured

SMOKE = "configs/smoke.yaml"  # straight chain1d, 14.1 g, 28.2 g and 678 g
# a reduced chain (tests/scenes.py): five beads, 1 ms, straight (chain1d): runs in ms
SMALL = {"name": "small", "offsets": ["0 mm"], "striker": {"masses": ["56.5 g"]},
         "beads": {"count": 5}, "solver": {"t_end": "1 ms"},
         "analysis": {"window": "0.4 ms", "arrival_at": "0.1 ms"}}


def _write(tmp_path: Path, raw: dict, name: str = "study.yaml") -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return str(path)


def _smoke(tmp_path: Path, **sections) -> str:
    return _write(tmp_path, read_yaml(SMOKE) | sections)


def _refused(path: str, *args: str) -> str:
    """The one line a dry run and a sweep of ``path`` are refused with (exit 2, no
    traceback, no store written), without the "granchain: error: PATH: " prefix."""
    store = Path(path).with_suffix(".h5")
    for extra in (["--dry-run"], []):
        r = CliRunner().invoke(cli, ["sweep", path, "-o", str(store), *args, *extra])
        assert r.exit_code == 2 and r.output.count("\n") == 1, r.output
        assert r.output.startswith(f"granchain: error: {path}: "), r.output
        assert not store.exists()
    return r.output.strip().removeprefix(f"granchain: error: {path}: ")


# --- what a study cannot mean ------------------------------------------------------------


def test_a_key_drawn_and_swept_is_refused_in_one_line(tmp_path):
    """issue 22 item 2: a key that is both an uncertainty input and a matrix axis (or a role
    of one, or the whole per-role key of an axis's role) is refused in one line; at e2f98d4
    it was accepted and each draw replaced the axis value, so the ensemble statistics came
    out as one group per draw with no spread. offsets and striker.masses, the matrix's own
    axes, are still drawn about each of their values."""
    uq = {"samples": 4, "seed": 1, "inputs": {
        "striker.drop_height": {"normal": ["nominal", "1 mm"]}}}
    path = _smoke(tmp_path, matrix={"striker.drop_height": ["20 mm", "30 mm"]}, uncertainty=uq)
    assert _refused(path) == (
        "uncertainty.inputs.striker.drop_height: expected a key no axis varies, got "
        "striker.drop_height, which matrix.striker.drop_height sweeps (each draw would "
        "replace the axis value): draw it about one value, or sweep it, not both")
    role = {"samples": 4, "seed": 1, "inputs": {
        "contact.alpha_n.steel_guide": {"uniform": [0.03, 0.05]}}}
    path = _smoke(tmp_path, matrix_zip=[{"contact.alpha_n": [0.02, 0.04],
                                          "beads.count": [19, 21]}], uncertainty=role)
    assert _refused(path) == (
        "uncertainty.inputs.contact.alpha_n.steel_guide: expected a key no axis varies, got "
        "contact.alpha_n.steel_guide, which matrix_zip[0].contact.alpha_n sweeps (each draw "
        "would replace the axis value): draw it about one value, or sweep it, not both")
    own = {"samples": 2, "seed": 1, "inputs": {"striker.masses": {"normal": ["nominal",
                                                                             "0.1 %"]}}}
    cfg = load_config(_smoke(tmp_path, matrix={"beads.count": [19, 21]}, uncertainty=own))
    drawn = sorted({dict(s.draws)["striker.masses"] for s in cfg.scenes})
    assert len(cfg.scenes) == 3 * 2 * 2 and len(drawn) == 3 * 2  # each mass, each sample


def test_a_per_role_map_or_a_list_as_an_axis_value_is_refused_in_one_line(tmp_path):
    """issue 22 item 2: an axis value that is a per-role map (contact.alpha_n: [{steel_steel:
    0.01, steel_guide: 0.02}, ...]) or a list of numbers (a loss band) is refused in one line
    naming the value and what works; at e2f98d4 it was swept and stored, and then show,
    report and every other reader raised "TypeError: unhashable type". One role as its own
    axis is swept, stored and shown."""
    maps = [{"steel_steel": 0.01, "steel_guide": 0.02}, {"steel_steel": 0.02, "steel_guide": 0.02}]
    path = _write(tmp_path, SMALL | {"matrix": {"contact.alpha_n": maps}})
    assert _refused(path) == (
        "matrix.contact.alpha_n[0]: expected one value (a per-role map cannot be an axis value "
        "yet: give each role its own axis, e.g. matrix.contact.alpha_n.steel_steel), got "
        "{steel_steel: 0.01, steel_guide: 0.02}")
    path = _write(tmp_path, SMALL | {"matrix_zip": [{
        "materials.ptfe_viscoelastic.loss_band": [["1 Hz", "10 kHz"], ["2 Hz", "10 kHz"]],
        "beads.count": [5, 6]}]})
    assert _refused(path) == (
        "matrix_zip[0].materials.ptfe_viscoelastic.loss_band[0]: expected one value (a value "
        "made of several numbers cannot be an axis value yet "
        "(materials.ptfe_viscoelastic.loss_band is frequency_band)), got [1 Hz, 10 kHz]")
    path = _write(tmp_path, SMALL | {"matrix": {"contact.alpha_n.steel_steel": [0.01, 0.02]}})
    store = tmp_path / "role.h5"
    r = CliRunner().invoke(cli, ["sweep", path, "-o", str(store)])
    assert r.exit_code == 0, r.output
    shown = CliRunner().invoke(cli, ["show", str(store), "--format", "csv"])
    assert shown.exit_code == 0, shown.output
    assert "contact.alpha_n.steel_steel" in shown.output.splitlines()[0].split(",")
    assert sorted(Store(store).summary["contact.alpha_n.steel_steel"]) == [0.01, 0.02]


@pytest.mark.parametrize(("section", "message"), [
    ({"offsets": ["0 mm", "11.4 mm", "11.4 mm"]},
     "offsets[2]: expected values different from each other, got '11.4 mm', the same as [1]"),
    ({"striker": {"masses": ["14.1 g", "0.0141 kg"]}},
     "striker.masses[1]: expected values different from each other, got '0.0141 kg', the same "
     "as [0]"),
])
def test_repeated_offsets_or_masses_are_refused_like_repeated_axis_values(tmp_path, section,
                                                                           message):
    """issue 22 item 2: a value given twice in offsets or striker.masses (equal in SI: 14.1 g
    and 0.0141 kg) is refused as a repeated axis value is, in a plain config and in a study;
    at e2f98d4 the dry run crashed (AttributeError) and the sweep merged them silently."""
    assert _refused(_smoke(tmp_path, **section)) == message
    assert _refused(_smoke(tmp_path, **section, matrix={"beads.count": [19, 21]})) == message
    with pytest.raises(ConfigError) as exc:
        build_config(read_yaml(SMOKE) | section)
    assert str(exc.value) == f"<config>: {message}"


# --- huge matrices -----------------------------------------------------------------------



HUGE = SMALL | {"solver": {"t_end": "auto", "max_output_size": "10 TB"}, "matrix": {
    "striker.drop_height": {"linspace": ["10 mm", "100 mm", 1000]},
    "beads.count": {"linspace": [5, 1004, 1000]}}}


def test_the_dry_run_of_a_million_points_answers_in_seconds_in_bounded_memory(tmp_path):
    """issue 22 item 2: the dry run of a 1000 x 1000 matrix (10^6 points, the documented
    maximum) answers in seconds (at most a minute), in less than 400 MB (at e2f98d4: nothing
    in ten minutes, 10 GB), with the count, the axes and what the points at the axes'
    extremes bound: each run's steps and histories (between those of the 4 extreme points,
    computed here from a plain 2 x 2 matrix of them) and the totals (10^6 times those), and
    says that the checks that need every run id are the sweep's."""
    path = _write(tmp_path, HUGE)
    store = tmp_path / "huge.h5"
    code, lines, seconds, peak_mb = run_measured("sweep", path, "-o", str(store), "--dry-run", "-j",
                                           "2")
    assert code == 0, lines
    assert seconds < 60 and peak_mb < 400, (seconds, peak_mb)
    assert lines[0] == (f"{store}: 1,000,000 runs planned, a matrix of more than 10,000 points: "
                        "the checks that need every run id (distinct runs, runs already "
                        "stored, two points giving one run, the store's exact size) are done "
                        "by the sweep, before it runs any (docs/config.md, section 5)")
    assert lines[1:6] == [
        "axes:", "  offsets: 0 m (1 value)", "  striker.masses: 56.5 g (1 value)",
        "  striker.drop_height: 10 mm, 10.09 mm, 10.18 mm, 10.27 mm, 10.36 mm, 10.45 mm, "
        "10.54 mm, ..., 100 mm (1,000 values)",
        "  beads.count: 5, 6, 7, 8, 9, 10, 11, ..., 1004 (1,000 values)"]
    assert lines[6] == "runs: 1 x 1 x 1000 x 1000 = 1,000,000"
    corners = load_config(_write(tmp_path, HUGE | {"matrix": {
        "striker.drop_height": ["10 mm", "100 mm"], "beads.count": [5, 1004]}}, "c.yaml"))
    plans = [run_plan(s) for s in corners.scenes]
    steps = min(p.steps for p in plans), max(p.steps for p in plans)
    size = min(p.output_bytes for p in plans), max(p.output_bytes for p in plans)
    from granchain.config import si_text

    assert lines[7].startswith("bounds: from the 4 points at the axes' extremes, built and "
                               "checked")
    assert lines[8].startswith(f"  chain1d: {steps[0]:.3g} to {steps[1]:.3g} steps, "
                               f"{si_text(size[0], 'B')} to {si_text(size[1], 'B')} of "
                               "histories, about "), lines[8]
    assert lines[9] == (f"in all: {steps[0] * 1e6:.3g} to {steps[1] * 1e6:.3g} steps, "
                        f"{si_text(size[0] * 1e6, 'B')} to {si_text(size[1] * 1e6, 'B')} of "
                        "histories (solver.max_output_size: 10 TB; the sweep refuses the "
                        "study if they come to more)")
    assert lines[10].startswith("estimate: about ") and len(lines) == 11
    assert not store.exists()


def test_a_study_past_the_maximum_is_refused_from_its_sizes_alone(tmp_path):
    """issue 22 item 2: the count refusal (more than MAX_POINTS scenes) counts an ensemble's
    samples and comes before any point is made (at e2f98d4 the samples were left out: 10^6
    points x 2 samples were made, and the dry run did not answer); a child checks it
    answers in seconds."""
    uq = {"samples": 2, "seed": 1, "inputs": {"beads.mass": {"normal": ["nominal", "0.1 %"]}}}
    path = _write(tmp_path, HUGE | {"uncertainty": uq})
    code, lines, seconds, _ = run_measured("sweep", path, "--dry-run", "-o", str(tmp_path / "s.h5"),
                                     timeout=60)
    assert (code, lines) == (2, [
        f"granchain: error: {path}: matrix: 1 x 1 x 1000 x 1000 x 2 samples = 2,000,000 runs, "
        "more than a study can hold (1,000,000); use fewer values or samples"])
    assert seconds < 30
    alone = SMALL | {"striker": {"masses": ["56.5 g", "113 g"]},
                     "uncertainty": uq | {"samples": 10 ** 6, "sampling": "lhs"}}
    with pytest.raises(ConfigError) as exc:
        build_config(alone)
    assert str(exc.value) == ("<config>: uncertainty.samples: 1 x 2 x 1000000 samples = "
                              "2,000,000 runs, more than a study can hold (1,000,000); use "
                              "fewer samples")


def test_the_store_size_is_refused_before_the_study_is_built(tmp_path, monkeypatch):
    """issue 22 item 2: a 100 x 100 matrix whose smallest runs alone exceed
    solver.max_output_size is refused having built only the 4 points at the axes' extremes
    (at e2f98d4: all 10^4, 21 s before refusing)."""
    builds = []
    original = _StudyBase._build
    monkeypatch.setattr(_StudyBase, "_build",
                        lambda self, *a: builds.append(1) or original(self, *a))
    raw = SMALL | {"solver": {"t_end": "auto"}, "matrix": {
        "striker.drop_height": {"linspace": ["10 mm", "100 mm", 100]},
        "beads.count": {"linspace": [21, 120, 100]}}}
    with pytest.raises(ConfigError) as exc:
        load_config(_write(tmp_path, raw))
    assert "solver.max_output_size: expected at least " in str(exc.value)
    assert "(10000 runs at solver.sample_rate = 1 MHz" in str(exc.value)
    assert len(builds) == 4


# --- past FULL_CHECK_POINTS: the sweep checks every run ----------------------------------

# a zip group whose points 0 and 2 give one run (ptfe_viscoelastic is in no scene), its
# extremes (points 0 and 3) two runs: found only by checking every run
SAME = SMALL | {"striker": {"masses": ["56.5 g", "113 g"]}, "matrix_zip": [{
    "beads.count": [5, 7, 5, 9],
    "materials.ptfe_viscoelastic.density": ["2000 kg/m^3", "2100 kg/m^3", "2200 kg/m^3",
                                            "2300 kg/m^3"]}]}
SAME_RUN = ("matrix_zip[0].beads.count[0] and matrix_zip[0].beads.count[2]: expected values "
            "that change the runs, got two giving the same run (")


def test_past_full_check_points_the_sweep_checks_every_run_before_it_runs_any(tmp_path,
                                                                             monkeypatch):
    """issue 22 item 2: a study of more than FULL_CHECK_POINTS scenes is checked at load at
    its axes' extremes only; the dry run says which checks the sweep does, and the sweep
    refuses two points giving one run before it runs any (nothing stored), with the message
    the load gives a smaller study. (FULL_CHECK_POINTS lowered to 4 for an 8-point study.)"""
    path = _write(tmp_path, SAME)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert str(exc.value).startswith(f"{path}: {SAME_RUN}")
    monkeypatch.setattr(study, "FULL_CHECK_POINTS", 4)
    cfg = load_config(path)
    assert cfg.deferred and len(cfg.scenes) == 8
    assert [s.beads.count for s in cfg.checked_scenes] == [5, 9, 5, 9]  # the extremes
    store = tmp_path / "same.h5"
    r = CliRunner().invoke(cli, ["sweep", path, "-o", str(store), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert r.output.startswith(f"{store}: 8 runs planned, a matrix of more than 4 points: the "
                               "checks that need every run id ")
    assert "bounds: from the 4 points at the axes' extremes" in r.output
    with pytest.raises(ConfigError) as exc:
        run_sweep(cfg, store)
    assert str(exc.value).startswith(f"{path}: {SAME_RUN}") and not store.exists()
    r = CliRunner().invoke(cli, ["sweep", path, "-o", str(store)])
    assert r.exit_code == 2 and not store.exists(), r.output
    assert r.output.splitlines() == [
        f"{store}: 8 runs of a matrix of more than 4 points: building and checking every one "
        "before running any (docs/config.md, section 5)",
        f"granchain: error: {exc.value}"]


def test_a_deferred_study_has_the_scenes_and_runs_of_a_built_one(tmp_path, monkeypatch):
    """issue 22 item 2: past FULL_CHECK_POINTS the points are computed on demand and the
    scenes built in chunks, with the same scenes, run ids and order (samples, draws and
    replicas too) as the study built at load; its sweep stores every run, and a resume
    runs none."""
    raw = SMALL | {"offsets": ["0 mm", "4 mm"], "guides": {"rigid": True},
                   "analysis": SMALL["analysis"] | {"replicas": 1},
                   "matrix": {"beads.count": [5, 6]},
                   "uncertainty": {"samples": 2, "seed": 2, "inputs": {
                       "striker.drop_height": {"normal": ["nominal", "5 %"]},
                       "offsets": {"normal": ["nominal", "0.02 mm"]}}}}
    built = build_config(raw)
    monkeypatch.setattr(study, "FULL_CHECK_POINTS", 3)
    monkeypatch.setattr("granchain.config.CHUNK_POINTS", 3)  # chunks that split the samples
    lazy = build_config(raw)
    assert not built.deferred and lazy.deferred and len(lazy.scenes) == len(built.scenes) == 16
    assert list(lazy.scenes) == list(built.scenes)
    assert lazy.scenes[13] == built.scenes[13] and lazy.scenes[2:5] == list(built.scenes[2:5])
    assert list(lazy.study.points) == list(built.study.points)
    store = tmp_path / "lazy.h5"
    outcome = run_sweep(load_config(_write(tmp_path, raw)), store)
    assert outcome.total == 16 and len(outcome.done) == 16 and not outcome.failed
    assert set(Store(store).summary["run_id"]) == {s.run_id for s in built.scenes}
    again = run_sweep(load_config(_write(tmp_path, raw)), store)
    assert (again.total, again.skipped, again.done) == (16, 16, [])
    stored = json.loads(next(iter(Store(store).run_attrs().values()))["config"])
    assert stored["matrix"] == {"beads.count": [5, 6]}


def test_a_dry_run_past_max_corners_bounds_nothing_and_says_so(tmp_path, monkeypatch):
    """issue 22 item 2: when the axes' extremes are more points than a dry run builds
    (MAX_CORNERS, lowered to 2 here), the dry run bounds nothing and says so; it builds and
    checks the first and the last point and lists what they take; with a store it says how
    many runs the store holds and that the sweep finds which are this config's."""
    monkeypatch.setattr(study, "FULL_CHECK_POINTS", 4)
    monkeypatch.setattr(study, "MAX_CORNERS", 2)
    path = _write(tmp_path, SMALL | {"matrix": {"beads.count": [5, 6, 7],
                                                "striker.drop_height": ["20 mm", "30 mm"]}})
    cfg = load_config(path)
    assert [s.beads.count for s in cfg.checked_scenes] == [5, 7]
    store = tmp_path / "small.h5"
    CliRunner().invoke(cli, ["sweep", _write(tmp_path, SMALL, "plain.yaml"), "-o", str(store)])
    r = CliRunner().invoke(cli, ["sweep", path, "-o", str(store), "--dry-run"])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[6] == "runs: 1 x 1 x 3 x 2 = 6"
    assert lines[7] == ("bounds: none; the axes' extremes make 4 points, more than a dry run "
                        "builds (2); the first and the last point, built and checked, take:")
    plans = [run_plan(s) for s in cfg.checked_scenes]  # t_end and dt fixed: the same steps
    assert {p.steps for p in plans} == {plans[0].steps}
    assert lines[8].startswith(f"  chain1d: {plans[0].steps:.3g} steps, ")
    assert lines[9:] == ["stored: the store holds 1 run; which of this config's are among "
                         "them, the sweep finds before it runs any"]


def test_a_large_plain_matrix_is_counted_and_deferred_with_the_paper_run_ids(tmp_path,
                                                                             monkeypatch):
    """issue 22 item 2: a config without a study section is a matrix too: past
    FULL_CHECK_POINTS its offsets x striker.masses are counted, refused past MAX_POINTS and
    built on demand as a study without axes (at e2f98d4 a 100 x 1000 plain matrix's dry
    run had not answered after a minute); forced down that path, configs/paper.yaml keeps
    its 52 scenes and the run ids pinned from e2f98d4."""
    path = _write(tmp_path, {"name": "plain", "offsets": [f"{i} mm" for i in range(2000)],
                             "striker": {"masses": [f"{14 + i / 10:.1f} g" for i in range(1000)]}})
    code, lines, seconds, _ = run_measured("sweep", path, "--dry-run", "-o", str(tmp_path / "p.h5"),
                                     timeout=60)
    assert (code, lines) == (2, [
        f"granchain: error: {path}: offsets, striker.masses: 2000 x 1000 = 2,000,000 runs, "
        "more than a study can hold (1,000,000); use fewer values"])
    assert seconds < 30
    from granchain import scene as scene_module
    from tests.test_run_ids import PAPER_RUN_IDS

    monkeypatch.setattr(scene_module, "NUMERICS_VERSION", 4)  # e2f98d4's (test_run_ids)
    plain = build_config(read_yaml("configs/paper.yaml")).scenes
    monkeypatch.setattr(study, "FULL_CHECK_POINTS", 10)
    cfg = load_config("configs/paper.yaml")
    assert cfg.deferred and len(cfg.scenes) == 52
    got = {(round(s.offset * 1e3, 4), round(s.striker.mass * 1e3, 4)): s.run_id
           for s in cfg.scenes}
    assert got == PAPER_RUN_IDS
    assert list(cfg.scenes) == list(plain)
