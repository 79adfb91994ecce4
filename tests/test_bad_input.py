"""Bad input: every malformed config or CLI argument ends in one line, exit 2, no traceback,
and leaves an existing store byte-for-byte unchanged. Hypothesis feeds random configs."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granchain.config import KNOWN_KEYS, ConfigError, build_config, check_runs
from granchain.executors import SerialExecutor
from granchain.sweep import run_sweep, validate
from granchain_cli.main import cli
from granchain_cli.options import one_line

SMOKE = "configs/smoke.yaml"


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    from granchain.config import load_config

    path = tmp_path_factory.mktemp("bad") / "smoke.h5"
    run_sweep(load_config(SMOKE, ["striker.masses=[678 g]"]), path, SerialExecutor())
    return path


def _fingerprint(path: Path) -> tuple[bytes, int]:
    return path.read_bytes(), path.stat().st_mtime_ns


def _assert_one_line_exit_2(result, needle: str = "") -> None:
    assert result.exit_code == 2, result.output
    assert result.output.count("\n") == 1 and result.output.startswith("granchain: error: ")
    assert "Traceback" not in result.output and needle in result.output


BAD_CONFIGS = [
    ("name: [unclosed", "not valid YAML"),
    ("- just\n- a list\n", "expected a mapping of keys"),
    ("beads:\n  count: many\n", "beads.count: expected an integer"),
    ("beads:\n  radius: -1 mm\n", "beads.radius: expected a positive value"),
    ("beads:\n  mass: 0 g\n", "beads.mass: expected a positive value"),
    ("striker:\n  masses: [14.1 g, -3 g]\n", "striker.masses[1]"),
    ("striker:\n  massses: [14.1 g]\n", "did you mean 'striker.masses'"),
    ("beeds: {count: 3}\n", "did you mean"),
    ("materials:\n  steel_440c: {poisson_ratio: 0.6}\n", "Poisson ratio in (-1, 0.5)"),
    ("offsets: [500 mm]\n", "offsets[0]: expected an offset below"),
    ("beads: {count: 2}\noffsets: [5 mm]\n", "the inner guide would fold over itself"),
    ("beads: {count: 1}\noffsets: [0 mm, 40.5 mm]\n",
     "offsets[1]: expected 0 for a single bead (beads.count: 1 has no chain to curve), got "
     "'40.5 mm'"),
    ("analysis: {replicas: -1}\n", "analysis.replicas: expected"),
    ("solver: {max_steps: 0}\n", "solver.max_steps: expected"),
    ("offsets: [0 mm, 11.4 mm]\nsolver: {integrator: takahashi_imada}\n",
     "solver.integrator: expected verlet or dopri5 (takahashi_imada runs on chain1d"),
    ("solver: {integrator: takahashi_imada, model: dem-fe}\n", "with solver.model dem-fe"),
    ("solver:\n  t_end: 0.1 ms\n", "solver.t_end: expected at least"),
    ("solver:\n  dt: 3 kg\n", "solver.dt: expected a time"),
    ("guides:\n  shape: zigzag\n", "one of sine | arc | clamped"),
    ("beads:\n  radius: {a: 1}\n", "beads.radius"),
    # issue 13: decimal commas, stray tokens, run checks at load, names, duplicate keys
    ("striker:\n  masses: [14,1 g]\n", "read like one value with a decimal comma"),
    ("beads:\n  mass: 14,1 g\n", "beads.mass: expected a mass, got '14,1 g': a comma"),
    ("beads:\n  mass: 14.1 g 2\n", "a second number after the first"),
    ("solver:\n  sample_rate: 20 kHz\n", "solver.sample_rate: expected at least 392 kHz"),
    ("solver:\n  dt: 1e-3\n", "solver.dt: expected at most the output interval"),
    ("striker:\n  drop_height: 1e308\n", "striker.drop_height: expected a height whose"),
    ("name: ../../escaped\n", "name: expected a plain file stem"),
    ("name: 2024-01-05\n", "quote it"),
    ("name: a\nname: b\n", "duplicate key 'name' (first on line 1)"),
    ("offsets: [0 mm, 11.4 mm]\nsolver: {model: chain1d}\n", "chain1d needs a straight chain"),
    # dem3d-fe: an imperfection with no bead between the end beads (was: zero, or NaN at one
    # bead, stored under the amplitude)
    ("offsets: [0 mm]\nbeads: {count: 2, out_of_plane: {amplitude: 1 um}}\n"
     "guides: {tubes_per_side: 2, tube_angle: 45 deg}\nsolver: {slow_sample_rate: 100 kHz}\n",
     "beads.out_of_plane.amplitude: expected 0 for beads.count: 2 (the profile sin(k pi s / H) "
     "is zero at both end beads: no bead between them to move out of the plane), got '1 um'"),
    # dem-fe's guide line stands for a side's two tubes: a clearance that lets every bead
    # pass between them is a holder no level models (was: loaded and run in the plane)
    ("offsets: [11.4 mm]\nguides: {tubes_per_side: 2, tube_angle: 80 deg, clearance: 0.1 mm}\n"
     "solver: {model: dem-fe}\n",
     "guides.clearance: expected a clearance below (R + R_G)(1 / sin(theta) - 1) cos(theta) = "
     "0.04254 mm at guides.tube_angle 80 deg (wider, every bead passes between a side's two "
     "tubes, out of the holder), which no level models, got '0.1 mm'"),
    # a taper's beads: q^(N-1) past floating range (was: loaded, a bead of radius inf or 0),
    # a chain whose curved shape cannot be computed (was: a scipy ValueError or an
    # OverflowError traceback from the geometry)
    ("beads:\n  radius: {taper: 1e20, first: 9.53 mm}\noffsets: [0 mm]\n",
     "beads.radius.taper: expected a ratio q giving every bead a positive finite radius "
     "(first q^(k - 1); bead 17 of beads.count = 21 is inf)"),
    ("beads:\n  radius: {taper: 1e-20, first: 9.53 mm}\noffsets: [0 mm]\n",
     "bead 18 of beads.count = 21 is 0.0), got {taper: 1e-20, first: 9.53 mm}"),
    ("beads:\n  radius: {taper: 1e9, first: 9.53 mm}\noffsets: [11.4 mm]\n",
     "beads.radius: expected radii whose beads' masses rho (4/3) pi R^3 are positive and "
     "finite (bead 13's is not; or give beads.mass), got {taper: 1e9, first: 9.53 mm}"),
    ("beads:\n  radius: {taper: 1e9, first: 9.53 mm}\n  mass: 28.2 g\noffsets: [11.4 mm]\n",
     "beads.radius: expected radii whose chain's curved shape can be computed (OverflowError"),
    ("beads:\n  radius: {taper: 3, first: 9.53 mm}\noffsets: [11.4 mm]\n",
     "(note: beads.radius: bead 4 = 0.25731 m (first x taper^3) is outside the plausible range"),
]


def test_a_tapers_beads_outside_the_plausible_range_warn():
    cfg = build_config({"beads": {"count": 5, "radius": {"taper": 0.3, "first": "9.53 mm"}},
                        "offsets": ["0 mm"], "striker": {"masses": ["14.1 g"]}}, "t.yaml")
    assert ("beads.radius: bead 5 = 7.7193e-05 m (first x taper^4) is outside the plausible "
            "range 0.1 mm - 10 cm for this key") in cfg.scenes[0].warnings


@pytest.mark.parametrize("text, needle", BAD_CONFIGS)
def test_malformed_config_is_one_line_and_leaves_the_store(tmp_path, store, text, needle):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    before = _fingerprint(store)
    r = CliRunner().invoke(cli, ["sweep", str(cfg), "-o", str(store), "-j", "1"])
    _assert_one_line_exit_2(r, needle)
    assert _fingerprint(store) == before


def test_binary_and_missing_config_files(tmp_path, store):
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81" * 10)
    for path, needle in ((binary, "bin.yaml"), (tmp_path / "nope.yaml", "config file not found")):
        r = CliRunner().invoke(cli, ["sweep", str(path), "-o", str(store)])
        _assert_one_line_exit_2(r, needle)


BAD_ARGS = [
    (["sweep"], "Missing argument 'CONFIG'"),
    (["sweep", SMOKE, "--bogus"], "No such option '--bogus'"),
    (["sweep", SMOKE, "-j", "0"], "--workers"),
    (["sweep", SMOKE, "-j", "two"], "--workers"),
    (["sweep", SMOKE, "--executor", "gpu"], "--executor"),
    (["sweep", SMOKE, "--set", "no-equals-sign"], "expected KEY=VALUE"),
    (["sweep", SMOKE, "--set", "striker.mass=3 g"], "did you mean 'striker.masses'"),
    (["sweep", SMOKE, "--set", "solver.max_wall_time=-1 s"], "solver.max_wall_time"),
    (["sweep", SMOKE, "--scheduler", "tcp://127.0.0.1:8786"], "only used with --executor dask"),
    (["store", "check"], "Missing argument 'STORE'"),
    (["store", "repair", "x.h5"], "No such command 'repair'"),
    (["store", "check", "/nonexistent/x.h5"], "store not found"),
]


@pytest.mark.parametrize("args, needle", BAD_ARGS)
def test_bad_cli_arguments_are_one_line_exit_2(store, args, needle):
    before = _fingerprint(store)
    args = [a if a != "x.h5" else str(store) for a in args]
    if args[0] == "sweep" and len(args) > 1:
        args += ["-o", str(store)]
    r = CliRunner().invoke(cli, args)
    _assert_one_line_exit_2(r, needle)
    assert _fingerprint(store) == before


# --- property test: random configs ------------------------------------------------------------

SECTIONS = sorted({k.split(".")[0] for k in KNOWN_KEYS} | {"materials"})
LEAVES = [k for k in KNOWN_KEYS if "<name>" not in k]
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["auto", "1 mm", "-3 g", "0", "14.1 g", "2 ms", "1e9 Pa", "sine",
                     "incremental", "lumped", "axial", "1 kHz", "0.3", "nan", "inf s"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=6)
keys = st.one_of(st.sampled_from(LEAVES), st.sampled_from(SECTIONS),
                 st.text(min_size=1, max_size=10).filter(lambda s: "." not in s))


def _nest(pairs: list[tuple[str, object]]) -> dict:
    raw: dict = {}
    for key, value in pairs:
        node = raw
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = node[part] = {}
            node = nxt
        node[parts[-1]] = value
    return raw


random_configs = st.one_of(
    st.lists(st.tuples(keys, values), max_size=6).map(_nest),
    values,  # not even a mapping
)


@settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
@given(raw=random_configs)
def test_random_configs_are_valid_or_one_line_config_errors(raw):
    try:
        cfg = build_config(raw, "fuzz.yaml")
        check_runs(cfg)
        validate(cfg)
    except ConfigError as exc:
        text = one_line(str(exc))  # what the CLI prints (config.py quotes raw keys as given)
        assert text.startswith("fuzz.yaml") and len(text) < 600
        return
    assert cfg.scenes and all(len(s.run_id) == 16 for s in cfg.scenes)


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(raw=random_configs)
def test_random_configs_through_the_cli(raw, tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    cfg = d / "c.yaml"
    try:
        cfg.write_text(yaml.safe_dump(raw))
    except yaml.YAMLError:
        cfg.write_text(repr(raw))
    store = d / "none.h5"
    r = CliRunner().invoke(cli, ["sweep", str(cfg), "-o", str(store), "--dry-run"])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exc_info
    assert r.exit_code in (0, 2), r.output
    assert "Traceback" not in r.output
    if r.exit_code == 2:
        assert r.output.count("\n") == 1 and r.output.startswith("granchain: error: ")
    else:
        assert " to do, " in r.output and " already stored (of " in r.output
    assert not store.exists()  # a dry run writes nothing
