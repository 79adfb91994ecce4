"""Reproducible installs (issue 22 item 9): a lock file of exact versions that make install
(and so CI's make test) installs and make lock refreshes; scipy and llvmlite stored with every
run beside numpy, numba and h5py, and every one of them shown by ``show``; the study's and the
Makefile's words about where the measured data are read from are the code's."""

from __future__ import annotations

import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import llvmlite
import numba
import numpy as np
import scipy
import tomllib
from click.testing import CliRunner
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from granchain import __version__
from granchain.core import KERNEL_SOURCE_HASH
from granchain.scene import NUMERICS_VERSION
from granchain.store import VERSION_KEYS, Store, shards_dir
from granchain_cli.main import cli
from tests.helpers_store import as_layout_1, make_store

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
TOOLING = {"pip", "setuptools", "wheel"}  # what installs, not what runs

LIBRARY_VERSIONS = {"numpy_version": np.__version__, "scipy_version": scipy.__version__,
                    "numba_version": numba.__version__,
                    "llvmlite_version": llvmlite.__version__,
                    "h5py_version": h5py.__version__}
VERSIONS_LINE = (f"granchain {__version__}, numerics {NUMERICS_VERSION}, run ids 2, kernel "
                 f"{KERNEL_SOURCE_HASH}, numpy {np.__version__}, scipy {scipy.__version__}, "
                 f"numba {numba.__version__}, llvmlite {llvmlite.__version__}, "
                 f"h5py {h5py.__version__}")


def _lock() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([A-Za-z0-9.+!-]+)", line)
        assert m, f"requirements.lock: {line!r} is not one exact pin (name==version)"
        pins[canonicalize_name(m[1])] = m[2]
    return pins


def test_the_lock_pins_every_dependency_exactly_and_the_tests_run_on_it():
    """issue 22 item 9: requirements.lock holds one exact version per package (nothing
    resolved at install time), every requirement of pyproject.toml (the dependencies and
    every extra) among them at a version its specifier allows, and this environment (make
    install's, which make test and CI run in) has every locked package at its locked
    version."""
    pins = _lock()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = [*project["dependencies"],
              *(r for extra in project["optional-dependencies"].values() for r in extra)]
    for text in wanted:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"pyproject.toml needs {req.name}, requirements.lock lacks it"
        assert req.specifier.contains(pins[name], prereleases=True), (text, pins[name])
        for extra in req.extras:  # dask[distributed]: its extra's packages are pinned too
            assert extra == "distributed" and "distributed" in pins
    assert TOOLING <= set(pins)  # pip and the build backend too
    installed = {canonicalize_name(d.metadata["Name"]): d.version
                 for d in importlib.metadata.distributions()}
    off = {name: (version, installed.get(name)) for name, version in pins.items()
           if name not in TOOLING and installed.get(name) != version}
    assert not off, f"not the locked versions (locked, installed): {off}"
    for lib in ("numpy", "scipy", "numba", "llvmlite", "h5py"):
        assert pins[lib] == LIBRARY_VERSIONS[f"{lib}_version"]


def _make_n(target: str) -> str:
    """The commands make would run for ``target`` (-n: printed, not run; -B: as if nothing
    were built yet, as on a fresh clone)."""
    env = {k: v for k, v in os.environ.items()  # also when make test runs the tests
           if k not in ("MAKELEVEL", "MAKEFLAGS", "MFLAGS", "PYTHON")}
    return subprocess.run(["make", "--no-print-directory", "-n", "-B", target], cwd=ROOT,
                          env=env, capture_output=True, text=True, check=True).stdout


def test_make_install_installs_the_lock_and_ci_uses_it():
    """issue 22 item 9: make install (and make test, CI's command: .ci/run) installs the
    lock's versions into an emptied venv with nothing resolved (--no-deps) and the project
    without its dependencies, then checks them (pip check); it is redone when the lock
    changes; make lock resolves anew in a scratch venv and writes the pins (pip freeze)."""
    install = _make_n("install")
    assert install.startswith("python3 -m venv --clear .venv\n")  # nothing of an old lock
    assert "pip install --quiet --no-deps -r requirements.lock" in install
    assert "pip install --quiet --no-deps --no-build-isolation -e ." in install
    assert "pip check" in install
    assert not re.search(r"pip install[^\n]*-e \"?\.\[", install)  # no unpinned resolve
    assert re.search(r"^\$\(STAMP\): pyproject\.toml \$\(LOCK\)$",
                     (ROOT / "Makefile").read_text(), re.M)
    assert "make test" in (ROOT / ".ci/run").read_text()
    assert install.strip() in _make_n("test")
    lock = _make_n("lock")
    assert 'pip install --quiet -e ".[test]"' in lock
    assert "pip freeze --all --exclude-editable" in lock and "requirements.lock.tmp" in lock


def test_every_run_and_the_store_record_scipy_and_llvmlite(tmp_path):
    """issue 22 item 9: the versions of numpy, scipy, numba, llvmlite and h5py are stored
    with every run (its attributes and its record) and at the store's root."""
    path = make_store(tmp_path / "s.h5", (0.0, 40.5), (14.1, 678.0))
    s = Store(path)
    assert LIBRARY_VERSIONS.items() <= s.attrs().items()
    for rid, attrs in s.run_attrs().items():  # the records
        assert LIBRARY_VERSIONS.items() <= attrs.items()
        assert LIBRARY_VERSIONS.items() <= s.run(rid).attrs.items()  # the run's group
    assert VERSION_KEYS[-5:] == tuple(LIBRARY_VERSIONS)


def test_show_prints_the_versions_of_the_store_and_of_a_run(tmp_path):
    """issue 22 item 9: ``show STORE`` prints the versions the store was written with and
    each set its runs were written with (a count each); ``show STORE RUN`` the run's, on one
    line, out of the attribute list; a version a store of before this change did not record
    reads "not recorded"; a store without a readable index has no store line."""
    path = make_store(tmp_path / "s.h5", (0.0,), (14.1, 28.2, 678.0))
    r = CliRunner().invoke(cli, ["show", str(path)])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[-2:] == [f"store written with: {VERSIONS_LINE}",
                                          f"runs written with (3 run(s)): {VERSIONS_LINE}"]
    rid = Store(path).run_ids()[0]
    r = CliRunner().invoke(cli, ["show", str(path), rid])
    assert r.exit_code == 0, r.output
    assert f"versions: {VERSIONS_LINE}" in r.output.splitlines()
    listed = r.output.split("\nrun:\n")[1].split("\nscene:")[0]
    assert "numpy_version" not in listed and "scipy_version" not in listed

    old = as_layout_1(path, tmp_path / "old.h5")  # as granchain before this change wrote it
    with h5py.File(old, "r+") as f:
        for holder in (f, *(f["runs"][k] for k in sorted(f["runs"])[:2])):
            del holder.attrs["scipy_version"], holder.attrs["llvmlite_version"]
            if holder is not f:  # nor digests (issue 22 item 4): unverified, not damaged
                del holder.attrs["digest"]
    before = VERSIONS_LINE.replace(f"scipy {scipy.__version__}", "scipy not recorded") \
        .replace(f"llvmlite {llvmlite.__version__}", "llvmlite not recorded")
    r = CliRunner().invoke(cli, ["show", str(old)])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[-4:] == [f"store written with: {before}",
                                          "runs written with (2 sets of versions):",
                                          f"  2 run(s): {before}", f"  1 run(s): {VERSIONS_LINE}"]
    first = sorted(Store(old).run_ids())[0]
    r = CliRunner().invoke(cli, ["show", str(old), first])
    assert f"versions: {before}" in r.output.splitlines()

    bare = tmp_path / "bare.h5"  # shards without an index: no root to speak of
    shutil.copytree(shards_dir(path), shards_dir(bare))
    r = CliRunner().invoke(cli, ["show", str(bare)])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[-1] == f"runs written with (3 run(s)): {VERSIONS_LINE}"
    assert "store written with" not in r.output


def test_the_studys_and_the_makefiles_words_name_the_file_the_study_reads():
    """issue 22 item 9: benchmarks/validation_study.py reads the measurements from the
    repository's copy tests/data/yang2012_measured.csv; its docstring and the Makefile's
    validation target say so, and neither says they are read from ../shared/data."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import validation_study
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    assert validation_study.DATA == ROOT / "tests/data/yang2012_measured.csv"
    doc = validation_study.__doc__
    make = (ROOT / "Makefile").read_text().split("# issue 17's study")[1].split(".PHONY")[0]
    for words in (doc, make):
        flat = " ".join(words.replace("#", " ").split())
        assert "read from tests/data/yang2012_measured.csv" in flat \
            or "read from the repository's copy, tests/data/yang2012_measured.csv" in flat
        assert "../shared/data" not in flat

