"""What running a config would do, checked at load (config.check_runs) before anything is
built: output rates, the analysis window, dt, step counts, the store's size, the level; and the
loading itself: bounded YAML, duplicate keys, --set named in its errors, name a file stem."""

from __future__ import annotations

import math
import time

import pytest
from click.testing import CliRunner

from granchain.assembly import hertz_contact_time, reduced_mass
from granchain.config import (
    MAX_YAML_NODES,
    ConfigError,
    build_config,
    load_config,
    minimum_sample_rate,
    run_plan,
    shortest_contact,
)
from granchain.models import dem_plan
from granchain.models.base import max_contact_frequency
from granchain.models.dem_plan import guide_bending_period
from granchain.scene import force_window_end
from granchain_cli.main import cli

PAPER = "configs/paper.yaml"
SMOKE = "configs/smoke.yaml"


def refusal(overrides: list[str], config: str = SMOKE) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(config, overrides)
    return str(info.value)


# --- item 1: output rates and the store's size ------------------------------------------------


def test_sample_rate_below_twenty_samples_per_shortest_contact_is_refused():
    """issue 13 item 1: 20 kHz reported 231 N for 304 N, 1 kHz the preload, both "ok"."""
    paper = load_config(PAPER).scenes
    light = paper[0]  # 14.1 g: the shortest contact of the paper, the striker on the top bead
    b = light.beads
    t_c = hertz_contact_time(reduced_mass(14.1e-3, b.mass), b.radius, 0.5 * 200e9 / (1 - 0.28**2),
                             math.sqrt(2 * 9.81 * 0.01))
    assert shortest_contact(light)[0] == pytest.approx(t_c, rel=1e-12)
    assert t_c == pytest.approx(51.1e-6, rel=1e-2)
    need = max(minimum_sample_rate(s) for s in paper)
    assert need == pytest.approx(20 / t_c) and 380e3 < need < 400e3 < 1e6  # paper: 1 MHz
    message = refusal(["solver.sample_rate=20kHz"])
    assert message == (
        "--set solver.sample_rate=20kHz: solver.sample_rate: expected at least 392 kHz (20 "
        "samples across the shortest contact, 51 us: the 14.1 g striker on the top bead at "
        "0.443 m/s; scene 0: offset 0 mm, striker 14.1 g), got '20kHz'")
    assert "expected at least 392 kHz" in refusal(["solver.sample_rate=1 kHz"])
    load_config(SMOKE, ["solver.sample_rate=400 kHz"])  # just above: accepted


def test_a_heavy_striker_is_bounded_by_the_bead_on_bead_contact_it_drives():
    """A 678 g striker throws the top bead at up to 2 M v / (M + m): that bead's impact on the
    next is shorter than the striker's own contact."""
    heavy = build_config({"striker": {"masses": ["678 g"]}}).scenes[0]
    duration, what = shortest_contact(heavy)
    assert what.startswith("a bead on the next at 0.851 m/s")
    b = heavy.beads
    striker_on_bead = hertz_contact_time(reduced_mass(0.678, b.mass), b.radius,
                                         0.5 * 200e9 / (1 - 0.28**2), 0.443)
    assert duration < striker_on_bead


def test_slow_sample_rate_below_twenty_per_guide_bending_period_is_refused():
    """issue 13 item 1: guide deflection and energies are sampled at solver.slow_sample_rate;
    at least 20 samples per first bending period of the guides (dem-fe)."""
    curved = load_config(PAPER).scenes[13]
    period = guide_bending_period(curved)
    assert period == pytest.approx(62.9e-3, rel=1e-2)  # the FE model's: 63.6 - 70.4 ms
    message = refusal(["solver.slow_sample_rate=100 Hz"], PAPER)
    assert message.startswith("--set solver.slow_sample_rate=100 Hz: solver.slow_sample_rate: "
                              "expected at least 318 Hz (20 samples per first bending period of "
                              "the guides, estimated 62.9 ms), got '100 Hz'")
    load_config(SMOKE, ["solver.slow_sample_rate=100 Hz"])  # a straight chain has no guides


def test_a_store_larger_than_max_output_size_is_refused_unless_raised():
    """issue 13 item 1: a 1 GHz rate wrote its histories without a word."""
    paper = load_config(PAPER).scenes
    total = sum(run_plan(s).output_bytes for s in paper)
    # the paper store holds 25.4 MB: 10.5 MB before the 2-D levels stored contact_forces
    assert 25e6 < total < 26e6
    # chain1d 14.1 g: exact, as stored (issue 23 item 4: 483_120 before, the extrema left out)
    assert run_plan(paper[0]).output_bytes == 483_168
    message = refusal(["solver.sample_rate=1 GHz"])
    assert message == (
        "configs/smoke.yaml: solver.max_output_size: expected at least 1.41 GB, the histories "
        "this sweep would store (3 runs at solver.sample_rate = 1 GHz, solver.slow_sample_rate "
        "= 20 kHz; raise it, or lower the rates or solver.t_end), got 1e+09 B (the default) "
        "(note: solver.sample_rate = 1 GHz is outside the plausible range 10 kHz - 100 MHz for "
        "this key)")
    load_config(SMOKE, ["solver.sample_rate=1 GHz", "solver.max_output_size=2 GB"])


# --- item 4: the analysis window against t_end -------------------------------------------------


def test_an_explicit_t_end_before_the_analysis_window_closes_is_refused():
    """issue 13 item 4: t_end = 0.8 ms passed the transit check and stored NaN energies."""
    scenes = load_config(SMOKE).scenes
    end = max(force_window_end(s) for s in scenes)
    assert end == pytest.approx(2.013e-3, rel=1e-3)
    message = refusal(["solver.t_end=0.8ms"])
    assert message == (
        "--set solver.t_end=0.8ms: solver.t_end: expected at least 2.01 ms, where the force "
        "analysis window closes (1.5 x the wave's transit estimate + analysis.window - "
        "analysis.arrival_at + 0.1 ms; scene 0: offset 0 mm, striker 14.1 g), got '0.8ms'")
    assert load_config(SMOKE, [f"solver.t_end={end * 1.001}"]).scenes[0].solver.t_end > end


# --- item 7: the guard and dt ------------------------------------------------------------------


def test_an_energy_guard_effectively_off_warns():
    """issue 13 item 7: energy_tolerance = 1e300 let an energy error of 6.8e19 pass as ok."""
    cfg = load_config(SMOKE, ["solver.energy_tolerance=1e300"])
    assert cfg.warnings == (
        "solver.energy_tolerance = 1e300 turns the energy guard effectively off: a run fails "
        "only once its energy has grown by more than 1e+300 times the impact energy (above 1, "
        "more than the impact brought in; the default is 0.05)",)
    assert all(s.warnings == cfg.warnings for s in cfg.scenes)
    assert load_config(SMOKE, ["solver.energy_tolerance=1"]).warnings == ()


def test_a_dt_past_the_output_interval_or_the_verlet_limit_is_refused_unless_unchecked():
    """issue 13 item 7: solver.dt = 1e-3 ran and ended ok."""
    assert refusal(["solver.dt=1e-3"]) == (
        "--set solver.dt=1e-3: solver.dt: expected at most the output interval 1 / "
        "solver.sample_rate = 1 us (or solver.dt_check: off), got '1e-3'")
    scenes = load_config(SMOKE).scenes
    limit = min(2.0 / max_contact_frequency(s) for s in scenes)
    # 2 / omega_max is ~ a quarter of the shortest contact: a rate above the floor of 20
    # samples per contact keeps any dt within the output interval inside it too
    assert 10e-6 < limit < 15e-6
    dt, rate = 1.01 * limit, 0.99 / limit
    message = refusal([f"solver.dt={dt!r}", f"solver.sample_rate={rate!r}"])
    assert message.startswith(f"--set solver.dt={dt!r}: solver.dt: expected at most "
                              f"{limit:.3g} s, the stability limit 2 / omega_max of verlet on "
                              "the stiffest contact oscillator (scene 2: offset 0 mm, striker "
                              "678 g) (or solver.dt_check: off)")
    for unchecked in (["solver.dt_check=off"], ["solver.integrator=dopri5"]):  # DOPRI5 adapts
        assert "solver.sample_rate: expected at least" in refusal(
            [f"solver.dt={dt!r}", f"solver.sample_rate={rate!r}", *unchecked])
    cfg = load_config(SMOKE, ["solver.dt=1e-3", "solver.dt_check=off"])
    assert cfg.scenes[0].solver.dt_check is False


# --- item 8: derived values and level compatibility -----------------------------------------


def test_an_infinite_impact_speed_is_refused_with_the_drop_height():
    """issue 13 item 8: drop_height = 1e308 failed inside the run with ZeroDivisionError."""
    assert refusal(["striker.drop_height=1e308"]) == (
        "--set striker.drop_height=1e308: striker.drop_height: expected a height whose "
        "free-fall speed sqrt(2 g h) is finite, got '1e308'")


def test_the_step_estimate_matches_the_levels_and_refuses_before_building():
    """issue 13 item 8: a 100,000-element mesh spent 28 s building before max_steps refused."""
    paper = load_config(PAPER).scenes
    chain = run_plan(paper[0])
    assert (chain.steps, chain.dt) == (48288, pytest.approx(4.1667e-8, rel=1e-4))  # as stored
    # 11.4 mm, 14.1 g: the level takes 71,668 steps (317,337 in one step throughout)
    curved = run_plan(paper[13])
    assert curved.level == "dem-fe" and 0.95 * 71_668 < curved.steps <= 71_668
    start = time.perf_counter()
    message = refusal(["guides.elements=100000"], PAPER)
    assert time.perf_counter() - start < 10
    assert message.startswith(
        "--set guides.elements=100000: guides.elements: expected a value giving at most "
        "solver.max_steps = 500,000,000 steps (scene 13: offset 11.4 mm, striker 14.1 g "
        "needs about")
    assert message.endswith("the guides' finest element sets dt: use fewer guides.elements), "
                            "got 100000")
    # an explicit dt is named as such; dt: auto by its safety factor
    assert refusal(["solver.dt=1e-12"]).startswith(
        "--set solver.dt=1e-12: solver.dt: expected a value giving at most solver.max_steps")
    assert "set a larger solver.dt or a shorter solver.t_end), got '1e-12'" in refusal(
        ["solver.dt=1e-12"])
    assert refusal(["solver.max_steps=1000"]).startswith(
        "configs/smoke.yaml: solver.dt_safety: expected a value giving at most solver.max_steps "
        "= 1,000 steps (scene 0: offset 0 mm, striker 14.1 g needs about 4.83e+04")


def test_the_beam_frequency_estimate_is_irons_bound_of_the_level():
    """The estimate of models.dem's beam limit, for a straight guide: Irons' bound of the
    frame (core.beam) with elements ELEMENT_LENGTH_MARGIN longer."""
    from scipy.linalg import eigh

    from granchain.core.beam import mass_consistent_local, mass_lumped_local, stiffness_local

    for mass, matrix in (("lumped", mass_lumped_local), ("consistent", mass_consistent_local)):
        bending = eigh(stiffness_local(0.0, 1.0, 1.0), matrix(1.0, 1.0), eigvals_only=True)
        axial = eigh(stiffness_local(1.0, 0.0, 1.0), matrix(1.0, 1.0), eigvals_only=True)
        assert dem_plan.IRONS_BENDING[mass] == pytest.approx(bending.max(), rel=1e-9)
        assert dem_plan.IRONS_AXIAL[mass] == pytest.approx(axial.max(), rel=1e-9)


def test_a_straight_only_level_with_an_offset_is_refused_before_anything_runs():
    """issue 13 item 8: solver.model chain1d with an offset was stored as a failed run."""
    message = refusal(["solver.model=chain1d", "offsets=[0 mm, 11.4 mm]"])
    assert message == (
        "--set solver.model=chain1d: solver.model: expected auto or a level that runs a "
        "curved chain (dem2d, dem-fe or dem3d-fe; chain1d needs a straight chain) for offsets[1] = "
        "'11.4 mm', got 'chain1d'")
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "--set", "solver.model=chain1d", "--set",
                                 "offsets=[11.4 mm]", "--dry-run", "-o", "/nonexistent/x.h5"])
    assert r.exit_code == 2 and "needs a straight chain" in r.output
    # build_config (tests, stored configs) leaves it to the level, which refuses each run
    assert build_config({"solver": {"model": "chain1d"}, "offsets": ["11.4 mm"]}).scenes


# --- item 9: messages --------------------------------------------------------------------------


def test_set_errors_name_the_set_item_not_the_file(tmp_path):
    """issue 13 item 9."""
    assert refusal(["beads.radius=3 kg"]).startswith(
        "--set beads.radius=3 kg: beads.radius: expected a length, got '3 kg'")
    assert refusal(["striker.mass=3 g"]).startswith("--set striker.mass=3 g: striker.mass: "
                                                    "unknown key (did you mean")
    # a key the file gave is still named with the file, beside an unrelated --set
    cfg = tmp_path / "c.yaml"
    cfg.write_text("beads:\n  radius: 3 kg\n")
    assert refusal(["beads.count=5"], str(cfg)).startswith(f"{cfg}: beads.radius: expected")
    assert refusal(["beads={radius: 2 kg}"], str(cfg)).startswith(
        "--set beads={radius: 2 kg}: beads.radius: expected a length, got '2 kg'")


def test_a_set_value_that_is_not_yaml_is_reported_as_such():
    """issue 13 item 9: it was silently taken as a string."""
    assert refusal(["striker.masses=[14.1 g"]) == (
        "--set striker.masses=[14.1 g: not valid YAML (line 1, column 8): expected ',' or "
        "']', but got '<stream end>' (VALUE is read as YAML: quote a value with ':', '#', '[' "
        "or '{' in it)")


def test_cross_key_errors_echo_values_as_typed():
    """issue 13 item 9: the SI float (0.007) was shown for '7 mm'."""
    with pytest.raises(ConfigError) as info:
        build_config({"guides": {"radius": "6.35 mm", "wall": "7 mm"}}, "cfg.yaml")
    assert str(info.value) == ("cfg.yaml: guides.wall: expected a wall thinner than "
                               "guides.radius ('6.35 mm'), got '7 mm'")


def test_duplicate_keys_a_directory_and_a_date_name(tmp_path):
    """issue 13 item 9."""
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: x\nstriker:\n  masses: [14.1 g]\nstriker:\n  diameter: 1 cm\n")
    with pytest.raises(ConfigError) as info:
        load_config(dup)
    assert str(info.value) == (f"{dup}: not valid YAML (line 4, column 1): duplicate key "
                               "'striker' (first on line 2)")
    with pytest.raises(ConfigError, match="a directory, not a config file"):
        load_config(tmp_path)
    from granchain.config import parse_yaml

    with pytest.raises(ConfigError, match=r"duplicate key 'a' \(first on line 1\)"):
        parse_yaml("{a: 1, a: 2}", "f")  # on one line too
    merged = parse_yaml("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  x: 3\n", "f")
    assert merged["other"] == {"x": 3, "y": 2}  # a merge key's values may be overridden
    dated = tmp_path / "d.yaml"
    dated.write_text("name: 2024-01-05\n")
    with pytest.raises(ConfigError) as info:
        load_config(dated)
    assert str(info.value) == (f'{dated}: name: expected a non-empty string, got 2024-01-05 '
                               f'(YAML reads it as a date: quote it, "2024-01-05")')
    dated.write_text('name: "2024-01-05"\n')
    assert load_config(dated).name == "2024-01-05"


# --- item 10: name, YAML bombs, excerpts ---------------------------------------------------------


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs", "two\nlines", ".hidden", "a b",
                                  "x" * 101, ""])
def test_name_is_a_plain_file_stem(name):
    """issue 13 item 10: '../../escaped' wrote outside results/."""
    with pytest.raises(ConfigError) as info:
        build_config({"name": name}, "cfg.yaml")
    text = str(info.value)
    assert text.startswith("cfg.yaml: name: expected a ")
    assert len(text) < 250
    for ok in ("paper", "run-2.v3_x", "x" * 100):
        assert build_config({"name": ok}).name == ok


def _laughs(levels: int) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + f"\nname: *a{levels}\n"


@pytest.mark.parametrize("levels", [5, 9])
def test_a_billion_laughs_is_refused_quickly_in_one_short_line(tmp_path, levels):
    """issue 13 item 10: 9 levels took 48 s and a MemoryError, 5 levels an 8 MB error."""
    cfg = tmp_path / "lol.yaml"
    cfg.write_text(_laughs(levels))
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    assert time.perf_counter() - start < 2
    assert str(info.value).startswith(f"{cfg}: the YAML expands to ")
    assert str(info.value).endswith(f"nodes through its aliases, more than a config can hold "
                                    f"({MAX_YAML_NODES})")


def test_an_oversized_config_is_refused_before_parsing(tmp_path):
    """issue 13 item 10."""
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * 1_100_000 + "\n")
    with pytest.raises(ConfigError, match=r"big.yaml: 1.1 MB, more than a config can be"):
        load_config(big)


def test_every_message_shows_at_most_an_excerpt_of_a_value():
    """issue 13 item 10."""
    huge = "9" * 10_000
    for raw in ({"beads": {"radius": huge + " parsec"}}, {"name": huge},
                {"guides": {"shape": huge}}, {huge: 1}, {"beads": {"radius": [huge] * 50}}):
        with pytest.raises(ConfigError) as info:
            build_config(raw, "cfg.yaml")
        assert len(str(info.value)) < 300, str(info.value)[:400]


# --- keys that loaded silently at absurd values ---------------------------------------------

UNUSUAL = [  # (--set, the warning): a contact or a step unusual, not outside the model
    ("contact.alpha_n=1e30", "contact.alpha_n = 1e+30 is outside the plausible range 0 - 1"),
    ("contact.alpha_n={steel_guide: 5}",
     "contact.alpha_n.steel_guide = 5 is outside the plausible range 0 - 1"),
    ("contact.alpha_t_ratio=1e6",
     "contact.alpha_t_ratio = 1e+06 is outside the plausible range 0 - 100"),
    ("contact.friction.steel_steel=2",
     "contact.friction.steel_steel = 2 is outside the plausible range 0 - 1"),
    ("contact.friction.steel_guide=1e9",
     "contact.friction.steel_guide = 1e+09 is outside the plausible range 0 - 1"),
    ("contact.sphere_cylinder_lambda=0.1",
     "contact.sphere_cylinder_lambda = 0.1 is outside the plausible range 0.2 - 1"),
    ("solver.max_overlap_ratio=0.5",
     "solver.max_overlap_ratio = 0.5 is outside the plausible range 0.001 - 0.2"),
    ("solver.slow_dt_factor=1000000000",
     "solver.slow_dt_factor = 1e+09 is outside the plausible range 1 - 100"),
    ("solver.dt_safety=100", "solver.dt_safety = 100 is outside the plausible range 0.01 - 30"),
]


@pytest.mark.parametrize(("item", "warning"), UNUSUAL, ids=[u[0].split("=")[0] for u in UNUSUAL])
def test_an_unusual_contact_or_step_value_warns_naming_the_key(item, warning):
    """These keys loaded silently at any value >= 0 (alpha_n 1e30, mu 1e9, a slow-step factor
    of 1e9). Each is still a model (more damping, a contact that seldom slides, a step the
    stability limits cap), so a value past its plausible range warns, naming the key, and
    leaves the run ids alone; the defaults warn of nothing."""
    cfg = load_config(SMOKE, [item])
    assert cfg.warnings == (f"{warning} for this key",)
    plain = load_config(SMOKE)
    assert plain.warnings == ()
    if not item.startswith("solver.max_overlap_ratio"):  # unhashed: the same runs
        return
    assert [s.run_id for s in cfg.scenes] == [s.run_id for s in plain.scenes]


def test_a_value_outside_the_models_validity_is_refused_naming_the_key():
    """solver.max_overlap_ratio = 1e9 switched the overlap guard off: a run outside Hertz's
    small strain was stored as ok; sphere_cylinder_lambda 1e9 described no sphere on a tube.
    Both are one line naming the key; 1 (the contact radius at the effective radius; a flat
    guide) still loads."""
    assert refusal(["solver.max_overlap_ratio=1e9"]) == (
        "--set solver.max_overlap_ratio=1e9: solver.max_overlap_ratio: expected a fraction of "
        "the effective radius in (0, 1] (at 1 the contact radius reaches the effective "
        "radius: no Hertz contact is left; the default 0.05 keeps small strain), got '1e9'")
    assert refusal(["contact.sphere_cylinder_lambda=1e9"]) == (
        "--set contact.sphere_cylinder_lambda=1e9: contact.sphere_cylinder_lambda: expected a "
        "factor in (0, 1] (1: a flat guide), got '1e9'")
    for item in ("solver.max_overlap_ratio=1", "contact.sphere_cylinder_lambda=1"):
        load_config(SMOKE, [item])


def test_a_state_rate_that_records_only_the_start_is_refused_with_the_rate_that_does():
    """solver.state_sample_rate = 10 Hz loaded: every k = 100,000th force sample of a 2 ms
    record is t = 0 alone. Now refused with the rate giving two state samples in every
    scene, rounded up so that the rate shown loads."""
    message = refusal(["solver.state_sample_rate=10 Hz"], PAPER)
    assert message.startswith("--set solver.state_sample_rate=10 Hz: solver.state_sample_rate: "
                              "expected at least 528 Hz, two state samples over the 1.9 ms "
                              "force record the state is sampled on (scene 11: ")
    assert message.endswith("below it the state at t = 0 alone), got '10 Hz'")
    cfg = load_config(PAPER, ["solver.state_sample_rate=528 Hz"])
    assert min(run_plan(s).samples["t_state"] for s in cfg.scenes) == 2


def test_a_dt_safety_past_the_stability_limit_is_refused_naming_the_key():
    """solver.dt_safety = 1e9 with a stiff sensor cap (whose oscillator the contact times
    behind the sample rate leave out) loaded with dt = 1 us, five times Verlet's limit 2 /
    omega_max: refused as an explicit dt past it is. The output interval caps dt, so on the
    paper's scenes the same dt_safety only warns."""
    cap = ["sensor.stiffness=1e11 N/m", "sensor.cap_mass=1 g"]
    assert refusal([*cap, "solver.dt_safety=1e9"]) == (
        "--set solver.dt_safety=1e9: solver.dt_safety: expected a smaller value: dt = 1e-06 s "
        "passes the stability limit 2 / omega_max = 2e-07 s of verlet on the stiffest contact "
        "oscillator (scene 0: offset 0 mm, striker 14.1 g; the default 1 keeps dt at most "
        "1/200 of its period, chain1d's 1/1000), got '1e9'")
    load_config(SMOKE, cap)
    assert load_config(SMOKE, ["solver.dt_safety=1e9"]).warnings == (
        "solver.dt_safety = 1e+09 is outside the plausible range 0.01 - 30 for this key",)
