"""A real full file system (issue 22 item 5): a small tmpfs that fills up during a sweep or
while a command writes its output. Each ends in one line naming the file that could not be
written and the cause, exit 2, no crash, no partial output, and nothing already stored lost.

Fault injection at Python's write calls cannot reach what this tests: on a full disk
libhdf5 itself failed (ENOSPC while flushing a chunk as a dataset closed), printed about a
hundred lines of h5py errors and the driver died of a segmentation fault in H5F__dest ->
H5D_flush_all. So the tests mount a tmpfs of a few MB (root can on these machines); they
skip, saying why, only where the mount is refused.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from granchain.config import load_config
from granchain.store import Store, check_store
from tests.helpers_compare import chain1d_store
from tests.helpers_store import make_store
from tests.test_sweep_resume import GRANCHAIN, SMOKE, _default_sigint

HEAVY = ["--set", "striker.masses=[565 g, 452 g, 339 g, 226 g]",
         "--set", "solver.t_end=60 ms", "--set", "solver.sample_rate=400 kHz"]
NO_SPACE = "No space left on device"


@contextlib.contextmanager
def tmpfs(folder: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted at ``folder`` (unmounted afterwards, whatever happened);
    the test is skipped when the mount is refused."""
    if shutil.which("mount") is None:
        pytest.skip("no mount command: cannot make a small file system to fill")
    folder.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a {size} tmpfs at {folder} (it needs root): "
                    f"{r.stderr.strip() or r.returncode}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def remount(folder: Path, size: str) -> None:
    subprocess.run(["mount", "-o", f"remount,size={size}", str(folder)], check=True)


def fill(folder: Path, leave: int = 8192) -> Path:
    """A file that takes all of ``folder``'s file system but ``leave`` bytes."""
    filler = folder / "filler"
    st = os.statvfs(folder)
    with open(filler, "wb") as fh:
        fh.truncate(0)
        fh.write(b"\0" * max(0, st.f_bavail * st.f_frsize - leave))
    return filler


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([GRANCHAIN, *args], capture_output=True, text=True, timeout=300,
                          preexec_fn=_default_sigint, check=False)


def _only_line(err: str) -> str:
    """stderr's one error line: no traceback, no h5py or HDF5 diagnostics, nothing else that
    is not a progress line or a note."""
    assert "Traceback" not in err and "HDF5" not in err and "h5py" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("granchain: error: ")]
    assert len(errors) == 1, err
    return errors[0]


def _planned(*overrides: str) -> list[str]:
    return [s.run_id for s in load_config(SMOKE, list(overrides)).scenes]


def test_a_full_disk_during_a_sweep_is_one_line_and_loses_nothing(tmp_path):
    """issue 22 item 5: the disk fills while a run is journaled (2 MB: two heavy runs fit,
    the third does not): exit 2 (not a segfault), one line naming the journal file and the
    cause and how to resume; every run reported done is stored and reads in full; once
    there is room, the same command runs only the missing runs."""
    with tmpfs(tmp_path / "disk", "2m") as disk:
        store = disk / "s.h5"
        args = ["sweep", SMOKE, "-o", str(store), "--executor", "serial", *HEAVY]
        r = _run(*args)
        assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
        line = _only_line(r.stderr)
        reported = [ln.split()[1] for ln in r.stderr.splitlines() if ln.startswith("[")]
        planned = _planned(*(a for a in HEAVY if a != "--set"))
        assert reported == planned[:2]
        assert line == (f"granchain: error: {store}.journal/{planned[2]}.h5: {NO_SPACE} "
                        f"(writing the store {store}); every finished run is saved: fix "
                        f"that, then resume with: granchain {shlex.join(args)}")
        assert sorted(Store(store).run_ids()) == sorted(reported)
        rep = check_store(store)
        assert rep.intact and sorted(rep.ok) == sorted(reported)
        assert not [p for p in store.parent.rglob("*") if ".tmp-" in p.name]
        remount(disk, "16m")
        r = _run(*args)
        assert r.returncode == 0, r.stderr
        assert "resuming: 2 run(s) already stored, 2 to run" in r.stderr
        rep = check_store(store)
        assert rep.intact and sorted(rep.ok) == sorted(planned) and not rep.journal


def test_a_full_disk_at_the_commit_keeps_the_journal(tmp_path):
    """issue 22 item 5: the four runs' journal files fit (6 MB), the shard their commit
    copies them into does not: one line naming the shard, exit 2, no temporary shard left,
    all four runs stored (in the journal); the same command then commits them and runs
    nothing."""
    with tmpfs(tmp_path / "disk", "6m") as disk:
        store = disk / "s.h5"
        args = ["sweep", SMOKE, "-o", str(store), "--executor", "serial",
                "--commit-interval", "3600", *HEAVY]
        r = _run(*args)
        assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
        assert _only_line(r.stderr) == (
            f"granchain: error: {store}.shards/00000000.h5: {NO_SPACE} (writing the store "
            f"{store}); every finished run is saved: fix that, then resume with: granchain "
            f"{shlex.join(args)}")
        assert list((disk / "s.h5.shards").iterdir()) == []
        planned = _planned(*(a for a in HEAVY if a != "--set"))
        assert sorted(Store(store).run_ids()) == sorted(planned)
        assert sorted(check_store(store).journal) == sorted(planned)
        remount(disk, "16m")
        r = _run(*args)
        assert r.returncode == 0, r.stderr
        assert "0 run(s) done, 4 already stored, 0 failed" in r.stdout
        rep = check_store(store)
        assert rep.intact and len(rep.ok) == 4 and not rep.journal


def test_a_sweep_into_a_full_disk_names_the_file_it_could_not_write(tmp_path):
    """issue 22 item 5: a disk full before the sweep starts: the first write (the lock
    file's pid) fails: one line naming that file (it named none), exit 2, nothing run."""
    with tmpfs(tmp_path / "disk", "1m") as disk:
        fill(disk, leave=0)
        store = disk / "s.h5"
        r = _run("sweep", SMOKE, "-o", str(store), "--executor", "serial")
        assert r.returncode == 2 and r.stdout == ""
        assert _only_line(r.stderr).startswith(f"granchain: error: {store}.lock: {NO_SPACE} "
                                               f"(writing the store {store});")
        assert not [ln for ln in r.stderr.splitlines() if ln.startswith("[")]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """What the output commands read, on an ordinary disk: a synthetic store (9 runs), two
    chain1d stores that differ in contact.alpha_n, a data file."""
    folder = tmp_path_factory.mktemp("inputs")
    data = folder / "data.csv"
    data.write_text("quantity,offset_mm,striker_mass_g,value,std,unit,source\n"
                    "peak_force,0,14.1,234,12,N,a\npeak_force,0,678,1301,65,N,b\n")
    data.with_suffix(".yaml").write_text("analysis: {preload: subtract}\n")
    return {"store": make_store(folder / "s.h5"),
            "a": chain1d_store(folder / "a.h5", "[14.1 g, 678 g]"),
            "b": chain1d_store(folder / "b.h5", "[14.1 g, 678 g]", "contact.alpha_n=0.05"),
            "data": data}


def _commands(inputs: dict[str, Path], disk: Path) -> dict[str, tuple[list[str], Path]]:
    """name -> (the command, the output it writes on ``disk``)."""
    store = str(inputs["store"])
    rid = Store(store).run_ids()[0]
    return {
        "report": (["report", store, "-o", str(disk / "rep")], disk / "rep"),
        "export --csv": (["export", store, rid, "--csv", str(disk / "h.csv")], disk / "h.csv"),
        "export --netcdf": (["export", store, "--netcdf", str(disk / "s.nc")], disk / "s.nc"),
        "plot": (["plot", store, rid, "-o", str(disk / "p.png")], disk / "p.png"),
        "compare (stores)": (["compare", str(inputs["a"]), str(inputs["b"]), "-o",
                              str(disk / "cmp")], disk / "cmp"),
        "compare (data)": (["compare", str(inputs["a"]), str(inputs["data"]), "-o",
                            str(disk / "cmpdata")], disk / "cmpdata"),
        "store check --salvage": (["store", "check", store, "--salvage",
                                   str(disk / "new.h5")], disk / "new.h5"),
        "store pack": (["store", "pack", store, str(disk / "packed.h5")], disk / "packed.h5"),
        "converge": (["converge", SMOKE, "--only", "0", "--axes", "dt", "--set",
                      "solver.t_end=3 ms", "-o", str(disk / "conv")], disk / "conv"),
    }


def test_every_output_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, inputs):
    """issue 22 item 5: report, export --csv and --netcdf, plot, compare (two stores; a
    store and data), store check --salvage, store pack (item 8) and converge, each writing
    to a file system with 8 kB left: exit 2 (no crash), one line naming the file it could
    not write and the cause, and nothing of its output left on the disk (no partial file,
    no temporary)."""
    with tmpfs(tmp_path / "disk", "4m") as disk:
        filler = fill(disk)
        for name, (args, out) in _commands(inputs, disk).items():
            r = _run(*args)
            assert r.returncode == 2, (name, r.returncode, r.stderr[-2000:])
            line = _only_line(r.stderr)
            named = re.fullmatch(rf"granchain: error: (\S+): {NO_SPACE}", line)
            assert named, (name, line)
            written = Path(named.group(1))
            assert written == out or out in written.parents or \
                written.parent == out.with_name(out.name + ".shards"), (name, line)
            assert sorted(disk.iterdir()) == [filler], (name, sorted(disk.iterdir()))


def test_a_full_disk_leaves_the_earlier_report_as_it_was(tmp_path, inputs):
    """issue 22 item 5: a report written again into its folder, larger than the one there
    (a store grown from 2 runs to 9), when the disk has room for less than it: the earlier
    report stays, byte for byte (it was rewritten in place, part new and part old), and no
    temporary folder is left."""
    small = make_store(tmp_path / "small.h5", offsets_mm=(0.0,), masses_g=(14.1, 678.0))
    with tmpfs(tmp_path / "disk", "4m") as disk:
        out = disk / "rep"
        assert _run("report", str(small), "-o", str(out)).returncode == 0
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        assert "report.md" in before and len(before) > 3
        filler = fill(disk, leave=64 * 1024)
        r = _run("report", str(inputs["store"]), "-o", str(out))
        assert r.returncode == 2
        assert re.fullmatch(rf"granchain: error: {out}/\S+: {NO_SPACE}", _only_line(r.stderr))
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert sorted(disk.iterdir()) == sorted([filler, out])


def test_calibrate_on_a_full_disk_writes_none_of_its_outputs(tmp_path):
    """issue 22 item 5: a calibration whose runs are stored (its store elsewhere) writing
    its outputs to a full disk: exit 2, one line naming what it could not write, none of
    calibrated.yaml, calibration.md, calibration.json, the data comparison or the figures
    left there (all are written under temporary names, renamed once all are written)."""
    from granchain.executors import SerialExecutor
    from granchain.validation.calibrate import calibrate
    from tests.test_calibrate import FITS, _synthetic

    config, data = _synthetic(tmp_path)
    first = calibrate(config, data, FITS, tmp_path / "out", SerialExecutor())
    assert len(first.files) >= 6
    with tmpfs(tmp_path / "disk", "4m") as disk:
        filler = fill(disk)
        out = disk / "cal"
        r = _run("calibrate", str(config), str(data), "--fit", FITS[0], "--fit", FITS[1],
                 "--store", str(tmp_path / "out" / "calibration.h5"), "-o", str(out),
                 "--executor", "serial")
        assert r.returncode == 2, r.stderr[-2000:]
        assert re.fullmatch(rf"granchain: error: {out}(/\S+)?: {NO_SPACE}",
                            _only_line(r.stderr))
        assert [p for p in disk.rglob("*") if p.is_file()] == [filler]
