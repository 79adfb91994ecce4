"""The command line as a new user meets it (issue 13 item 9, the CLI half): one error style,
-h, -v, `granchain` alone, a directory where a store file is expected, the config's warnings."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
from click.testing import CliRunner, Result

from granchain_cli.main import cli

SMOKE = "configs/smoke.yaml"

# Every command, as typed after `granchain`, and the arguments that make it run at all.
COMMANDS = [
    ([], "[COMMAND] [ARGS]..."),
    (["sweep"], "CONFIG"),
    (["converge"], "CONFIG"),
    (["calibrate"], "CONFIG DATA"),
    (["compare"], "STORE OTHER"),
    (["plot"], "STORE RUN_IDS..."),
    (["animate"], "STORE RUN_ID"),
    (["report"], "STORE"),
    (["show"], "STORE [RUN_ID]"),
    (["export"], "STORE [RUN_ID]"),
    (["store"], "COMMAND [ARGS]..."),
    (["store", "check"], "STORE"),
]
IDS = [" ".join(c) or "granchain" for c, _ in COMMANDS]


def run(args: list[str]) -> Result:
    """The CLI in-process, named as the installed entry point names it."""
    return CliRunner().invoke(cli, args, prog_name="granchain")


def _one_line(result, line: str) -> None:
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert result.stderr == line + "\n"


@pytest.mark.parametrize("words, usage", COMMANDS, ids=IDS)
def test_h_is_help_on_every_command(words, usage):
    """issue 13 item 9: `-h` is `--help`, on the group and every command."""
    short = run([*words, "-h"])
    long = run([*words, "--help"])
    assert short.exit_code == 0 and long.exit_code == 0, short.output
    path = " ".join(["granchain", *words])
    first = short.stdout.splitlines()[0]
    assert first.startswith(f"Usage: {path} [OPTIONS] ") and first.endswith(usage)
    assert short.stdout == long.stdout
    assert re.search(r"^  -h, --help +Show this message and exit\.$", short.stdout, re.M)


@pytest.mark.parametrize("words, usage", COMMANDS, ids=IDS)
def test_unknown_option_is_one_line_on_every_command(words, usage):
    """issue 13 item 9: every command's usage errors in the one-line form, exit 2."""
    r = run([*words, "--bogus"])
    path = " ".join(["granchain", *words])
    hint = " Did you mean '--verbose'?" if not words else ""
    _one_line(r, f"granchain: error: {path}: No such option '--bogus'.{hint} "
                 f"(see: {path} --help)")


MISSING = [(["sweep"], "CONFIG"), (["converge"], "CONFIG"), (["calibrate"], "CONFIG"),
           (["report"], "STORE"),
           (["show"], "STORE"), (["export"], "STORE"), (["store", "check"], "STORE")]


@pytest.mark.parametrize("words, missing", MISSING, ids=[" ".join(w) for w, _ in MISSING])
def test_missing_argument_is_one_line_on_every_command(words, missing):
    """issue 13 item 9: a missing argument, same one-line form on every command (on main,
    report, show, export and converge printed click's usage block)."""
    r = run(words)
    path = " ".join(["granchain", *(w for w in words if not w.endswith(".h5"))])
    _one_line(r, f"granchain: error: {path}: Missing argument '{missing}'. "
                 f"(see: {path} --help)")


@pytest.mark.parametrize("words", [[], ["store"]], ids=["granchain", "granchain store"])
def test_a_group_alone_prints_its_help(words):
    """issue 13 item 9: `granchain` alone (and `granchain store` alone) print the help on
    stdout and exit 0, not an error."""
    alone = run(words)
    assert alone.exit_code == 0, alone.output
    assert alone.stderr == ""
    assert alone.stdout == run([*words, "--help"]).stdout
    assert "Commands:" in alone.stdout


def test_verbose_turns_the_one_line_error_into_the_traceback(tmp_path):
    """issue 13 item 9: `granchain -v CMD ...` prints the full traceback, then the same one
    line; without -v the line alone."""
    missing = str(tmp_path / "nope.yaml")
    line = f"granchain: error: {missing}: config file not found"
    plain = run(["sweep", missing])
    _one_line(plain, line)
    for flag in ("-v", "--verbose"):
        loud = run([flag, "sweep", missing])
        assert loud.exit_code == 2 and loud.stdout == ""
        lines = loud.stderr.splitlines()
        assert lines[0] == "Traceback (most recent call last):"
        # ConfigError's home since issue 23 item 6: granchain.schema (config re-exports it)
        assert lines[-2] == f"granchain.schema.ConfigError: {missing}: config file not found"
        assert lines[-1] == line
        assert any("load_config" in s for s in lines)  # where it was raised, not re-raised


def test_verbose_on_a_bad_group_option():
    """issue 13 item 9: -v is honoured even when the group's own options are what failed."""
    r = run(["-v", "--bogus"])
    assert r.exit_code == 2 and r.stderr.startswith("Traceback (most recent call last):")
    assert r.stderr.splitlines()[-1] == ("granchain: error: granchain: No such option "
                                         "'--bogus'. Did you mean '--verbose'? (see: granchain "
                                         "--help)")


def _directory_cases(d: str) -> list[tuple[list[str], str, str]]:
    """(args, command path, parameter) for every store argument or option."""
    return [
        (["show", d], "granchain show", "'STORE'"),
        (["report", d], "granchain report", "'STORE'"),
        (["export", d, "abc", "--csv", "x.csv"], "granchain export", "'STORE'"),
        (["store", "check", d], "granchain store check", "'STORE'"),
        (["store", "check", "missing.h5", "--salvage", d], "granchain store check",
         "'--salvage'"),
        (["sweep", SMOKE, "-o", d], "granchain sweep", "'-o' / '--output'"),
    ]


@pytest.mark.parametrize("case", range(6))
def test_a_directory_given_as_a_store_says_so(tmp_path, case):
    """issue 13 item 9: a directory where a store file is expected is named as a directory,
    in the one-line form (before anything is read or run)."""
    d = str(tmp_path)
    args, path, param = _directory_cases(d)[case]
    r = run(args)
    _one_line(r, f"granchain: error: {path}: Invalid value for {param}: expected an HDF5 store "
                 f"file (such as results/paper.h5), got the directory {d!r} (see: {path} "
                 f"--help)")


def test_a_trailing_slash_store_is_a_directory(tmp_path):
    """issue 13 item 9: `-o results/new/` names a directory even before it exists."""
    d = str(tmp_path / "new") + "/"
    r = run(["sweep", SMOKE, "-o", d, "--dry-run"])
    assert r.exit_code == 2 and f"got the directory {d!r}" in r.stderr
    assert not Path(d).exists()


def test_a_text_file_given_as_a_store_is_named_as_text_and_left_alone(tmp_path):
    """`sweep -o data.csv`, `calibrate --store data.csv`, `show data.csv`: a text file is no
    damaged store, so not "truncated or corrupted; see what can be saved with: granchain
    store check"; and the writer made data.csv.lock beside it, calibrate an empty output
    folder, before refusing; `store check --salvage` of it wrote an empty store. Now one
    line, exit 2, nothing beside the file, the file kept."""
    data = tmp_path / "data.csv"
    data.write_text("quantity,offset_mm,striker_mass_g,value,std,unit\n"
                    "peak_force,0,14.1,234,10,N\n")
    text = data.read_bytes()
    line = (f"granchain: error: {data}: not a granchain store (a text file; a store is an "
            "HDF5 file such as results/paper.h5)")
    for args in (["sweep", SMOKE, "-o", str(data)], ["sweep", SMOKE, "-o", str(data), "--dry-run"],
                 ["show", str(data)], ["report", str(data), "-o", str(tmp_path / "r")],
                 ["calibrate", SMOKE, str(data), "--fit", "contact.alpha_n=0.005:0.2",
                  "--store", str(data), "-o", str(tmp_path / "cal")],
                 ["store", "check", str(data)],  # was: exit 1, "save the intact runs with"
                 ["store", "check", str(data), "--salvage", str(tmp_path / "new.h5")],
                 ["store", "pack", str(data), str(tmp_path / "p.h5")]):
        _one_line(run(args), line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv"]
    assert data.read_bytes() == text
    empty, binary = tmp_path / "empty.h5", tmp_path / "cut.h5"
    empty.touch()
    binary.write_bytes(bytes(range(256)) * 4)  # garbled bytes: store check is the advice
    _one_line(run(["show", str(binary)]),
              f"granchain: error: {binary}: not a readable HDF5 file (truncated or corrupted); "
              f"see what can be saved with: granchain store check {binary}")
    _one_line(run(["show", str(empty)]),
              f"granchain: error: {empty}: not a readable HDF5 file (empty); see what can be "
              f"saved with: granchain store check {empty}")


WARNINGS = ("striker.masses[0]: 14.1 kg is implausible beside beads of 28 g",
            "solver.energy_tolerance = 1e+300: the energy guard is effectively off")


@pytest.fixture
def warned_config(monkeypatch):
    """load_config whose scenes carry config warnings: the first on every scene, the second
    on the last one only (the sweep must print their union, each once, in order)."""
    import granchain.config as config

    real = config.load_config

    def load(path, overrides=()):
        cfg = real(path, overrides)
        scenes = [s.replace(warnings=WARNINGS[:1]) for s in cfg.scenes]
        scenes[-1] = scenes[-1].replace(warnings=WARNINGS)
        return dataclasses.replace(cfg, scenes=tuple(scenes))

    monkeypatch.setattr(config, "load_config", load)


def test_sweep_prints_the_config_warnings_once_before_running(tmp_path, warned_config):
    """issue 13 item 9: SweepConfig.warnings, each once on its own stderr line, before the
    first run, in a real sweep and in --dry-run."""
    store = tmp_path / "w.h5"
    expected = [f"warning: {w}" for w in WARNINGS]
    dry = run(["sweep", SMOKE, "-o", str(store), "--dry-run",
                                   "--set", "striker.masses=[678 g]"])
    assert dry.exit_code == 0, dry.output
    assert dry.stderr.splitlines() == expected
    assert dry.stdout.splitlines()[0] == f"{store}: 1 run to do, 0 already stored (of 1)"
    r = run(["sweep", SMOKE, "-o", str(store), "--executor", "serial",
                                 "--set", "striker.masses=[678 g]"])
    assert r.exit_code == 0, r.output
    lines = r.stderr.splitlines()
    assert lines[:2] == expected and len(lines) > 2  # then the progress of the run
    assert r.stderr.count("warning: ") == 2


EXECUTOR_OPTIONS = ("workers", "executor", "scheduler")


def test_sweep_and_calibrate_share_their_executor_options():
    """issue 16 item 4: --workers/-j, --executor and --scheduler are one definition
    (options.executor_options) on both commands that run scenes: the same flags, types,
    defaults and help; a --scheduler without --executor dask is the same one line on both."""
    from granchain_cli import calibrate, sweep

    def described(command) -> list[tuple]:
        params = {p.name: p for p in command.params}
        return [(params[n].opts, params[n].secondary_opts, repr(params[n].type),
                 params[n].default, params[n].help) for n in EXECUTOR_OPTIONS]

    assert described(sweep.command) == described(calibrate.command)
    assert described(sweep.command)[0][0] == ["--workers", "-j"]
    for words in (["sweep", SMOKE], ["calibrate", SMOKE, "data.csv", "--fit", "k=0:1"]):
        r = run([*words, "--scheduler", "tcp://127.0.0.1:8786"])
        _one_line(r, f"granchain: error: granchain {words[0]}: --scheduler is only used "
                     "with --executor dask")
