"""Crash safety and failure isolation: SIGKILL / SIGTERM / SIGINT of a running sweep, resume,
retry of failed runs, and scenes that raise, blow up or run past solver.max_wall_time."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import granchain.sweep as sweep_mod
from granchain.config import load_config
from granchain.executors import SerialExecutor
from granchain.store import Store, StoreWriter, check_store, journal_dir
from granchain.sweep import run_sweep
from granchain_cli.main import cli

SMOKE = "configs/smoke.yaml"
GRANCHAIN = str(Path(sys.executable).parent / "granchain")
# Twelve runs of ~0.2 s each (t_end 60 ms), light on disk (400 kHz: just above the minimum
# output rate, 20 samples across the 14.1 g striker's contact).
LONG = ["--set", "striker.masses=[14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, 56.5 g, "
        "113 g, 226 g, 339 g, 452 g, 565 g]", "--set", "solver.t_end=60 ms",
        "--set", "solver.sample_rate=400 kHz"]


def _default_sigint() -> None:
    # a test run started as a background job of a non-interactive shell ignores SIGINT, and
    # so would the sweep it starts; the tests send SIGINT as a terminal's Ctrl-C does
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _popen(store: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([GRANCHAIN, "sweep", SMOKE, "-o", str(store), *LONG, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _wait_for_runs(proc: subprocess.Popen, n: int) -> list[str]:
    """Read progress lines until ``n`` runs are reported done (the progress goes to stderr)
    or the sweep ends."""
    lines = []
    while len(lines) < n:
        line = proc.stderr.readline()
        if not line:
            break
        if line.startswith("["):
            lines.append(line.split()[1])
    return lines


def _contents(path: Path) -> tuple[list[str], dict, dict]:
    s = Store(path)
    table = s.summary
    ids = list(table["run_id"])
    rows = table.drop(columns=["wall_time_s"]).set_index("run_id").sort_index()
    arrays = {rid: s.run(rid).arrays for rid in ids}
    return ids, rows, arrays


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return sweep_reference(tmp_path_factory)


def sweep_reference(tmp_path_factory) -> Path:
    """The store of the LONG sweep run through, uninterrupted."""
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    r = subprocess.run([GRANCHAIN, "sweep", SMOKE, "-o", str(path), *LONG, "-j", "2"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return path


def assert_equal_to_reference(path: Path, reference: Path) -> None:
    ids, rows, arrays = _contents(path)
    ref_ids, ref_rows, ref_arrays = _contents(reference)
    assert len(ids) == len(set(ids)) == 12, "every run present exactly once"
    assert sorted(ids) == sorted(ref_ids)
    with h5py.File(path, "r") as f:  # and exactly once in the file's own /summary table
        assert sorted(x.decode() for x in f["summary"]["run_id"]) == sorted(ref_ids)
        assert not [k for k in f["runs"] if k.startswith(".")]
    pd.testing.assert_frame_equal(rows, ref_rows, check_exact=True)  # NaN == NaN here
    for rid in ids:
        for name, arr in ref_arrays[rid].items():
            np.testing.assert_array_equal(arrays[rid][name], arr, err_msg=f"{rid} {name}")


def test_sigkill_at_several_points_then_resume(tmp_path, reference):
    store = tmp_path / "killed.h5"
    # Kill after 1 and 5 reported runs, and at an arbitrary moment; commit after every run on
    # two of them so that kills also land inside commits.
    seen: set[str] = set()
    for n, extra in ((1, ["--commit-interval", "0"]), (5, []), (0, ["--commit-interval", "0"])):
        proc = _popen(store, "-j", "2", *extra)
        try:
            if n:
                reported = _wait_for_runs(proc, n)
            else:
                time.sleep(2.7)  # somewhere in a run or in a commit, whichever
                reported = []
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        # The store opens; every run reported done is there and intact; nothing partial.
        if store.exists():
            rep = check_store(store)
            assert rep.intact and not rep.failed
            seen |= set(rep.ok)
            assert set(reported) <= set(rep.ok) | seen
    r = subprocess.run([GRANCHAIN, "sweep", SMOKE, "-o", str(store), *LONG, "-j", "2"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    done, already = (int(w) for w in r.stdout.split(": ")[1].split()[0:4:3])
    assert done + already == 12 and already >= len(seen)
    assert_equal_to_reference(store, reference)
    assert not journal_dir(store).exists()


def test_sigkill_of_a_worker_does_not_hang_the_sweep(tmp_path, reference):
    store = tmp_path / "worker.h5"
    proc = _popen(store, "-j", "2")
    try:
        _wait_for_runs(proc, 1)
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        workers = [int(c) for c in children
                   if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
        assert workers
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err  # the scene of the killed worker ran again, and passed
    assert_equal_to_reference(store, reference)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_stop_cleanly_and_say_how_to_resume(tmp_path, sig, code):
    store = tmp_path / "stopped.h5"
    proc = _popen(store, "-j", "1")
    try:
        reported = _wait_for_runs(proc, 2)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert "resume with: granchain sweep configs/smoke.yaml" in err
    assert not journal_dir(store).exists()  # committed on the way out
    assert set(reported) <= set(Store(store).run_ids())
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), *LONG, "--dry-run"])
    assert r.exit_code == 0 and "already stored" in r.output


# --- failure isolation -------------------------------------------------------------------------


def test_a_scene_that_raises_is_stored_failed_and_retried(tmp_path, monkeypatch):
    store = tmp_path / "s.h5"
    real = sweep_mod.simulate

    def flaky(scene):
        if abs(scene.striker.mass - 28.2e-3) < 1e-9:
            raise ZeroDivisionError("a bug in one scene")
        return real(scene)

    monkeypatch.setattr(sweep_mod, "simulate", flaky)
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), "--executor", "serial"])
    assert r.exit_code == 1
    assert "3 run(s) done, 0 already stored, 1 failed" in r.output
    assert "granchain store check" in r.output and "--retry-failed" in r.output
    table = Store(store).summary
    assert sorted(table["status"]) == ["failed", "ok", "ok"]
    failed = table[table["status"] == "failed"]["run_id"].iloc[0]
    assert "ZeroDivisionError: a bug in one scene" in Store(store).run(failed).attrs["error"]
    check = CliRunner().invoke(cli, ["store", "check", str(store)])
    assert "1 failed" in check.output and "ZeroDivisionError" in check.output

    # Without --retry-failed nothing runs again (and the stored failure still fails the
    # sweep); with it, only the failed run, once.
    monkeypatch.setattr(sweep_mod, "simulate", real)
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), "--executor", "serial"])
    assert r.exit_code == 1 and "0 run(s) done, 3 already stored (1 failed)" in r.output
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), "--executor", "serial",
                                 "--retry-failed"])
    assert r.exit_code == 0 and "1 run(s) done, 2 already stored, 0 failed" in r.output
    table = Store(store).summary
    assert list(table["status"]) == ["ok"] * 3 and table["run_id"].is_unique
    with h5py.File(store, "r") as f:
        assert len(f["summary"]) == 3


def test_a_resumed_sweep_counts_the_failed_runs_already_stored(tmp_path, monkeypatch):
    """issue 14 item 6: a sweep whose store holds failed runs of its matrix says so in its
    summary line and exits 1, whether it ran nothing, or ran the rest; the dry run counts
    them too; --retry-failed runs them again and, once they pass, exits 0."""
    store = tmp_path / "s.h5"
    real = sweep_mod.simulate

    def flaky(scene):
        if scene.striker.mass < 0.1:  # the 14.1 g and 28.2 g strikers
            raise ZeroDivisionError("a bug in light scenes")
        return real(scene)

    monkeypatch.setattr(sweep_mod, "simulate", flaky)
    runner = CliRunner()
    first = ["sweep", SMOKE, "-o", str(store), "--executor", "serial",
             "--set", "striker.masses=[14.1 g, 28.2 g]"]
    r = runner.invoke(cli, first)
    assert r.exit_code == 1
    assert r.stdout.startswith(f"{store}: 2 run(s) done, 0 already stored, 2 failed, elapsed ")
    monkeypatch.setattr(sweep_mod, "simulate", real)
    args = ["sweep", SMOKE, "-o", str(store), "--executor", "serial"]  # 14.1, 28.2, 678 g

    r = runner.invoke(cli, [*args, "--dry-run"])
    assert r.exit_code == 0
    lines = r.stdout.splitlines()
    assert lines[0] == (f"{store}: 1 run to do, 2 already stored (of 3), 2 of them failed "
                        "(run them again with --retry-failed)")
    assert "stored: 2 of 3 runs (0 ok, 2 failed); a resume runs 1" in lines
    r = runner.invoke(cli, args)  # runs the 678 g scene only; the two failures stay stored
    assert r.exit_code == 1
    assert r.stdout.startswith(f"{store}: 1 run(s) done, 2 already stored (2 failed), "
                               "0 failed, elapsed ")
    assert r.stderr.splitlines()[-1].startswith(
        "2 run(s) failed (2 of them stored as failed by an earlier sweep): see their errors "
        f"with: granchain store check {store}; run them again with: ")
    r = runner.invoke(cli, args)  # nothing to run: still exit 1, still counted
    assert r.exit_code == 1
    assert r.stdout.startswith(f"{store}: 0 run(s) done, 3 already stored (2 failed), "
                               "0 failed, elapsed ")
    r = runner.invoke(cli, [*args, "--retry-failed"])
    assert r.exit_code == 0
    assert r.stdout.startswith(f"{store}: 2 run(s) done, 1 already stored, 0 failed, elapsed ")
    r = runner.invoke(cli, args)
    assert r.exit_code == 0 and "failed" not in r.stderr
    assert r.stdout.startswith(f"{store}: 0 run(s) done, 3 already stored, 0 failed, elapsed ")


def test_an_unstable_scene_is_stored_failed_and_the_sweep_goes_on(tmp_path):
    store = tmp_path / "u.h5"
    cfg = load_config(SMOKE, ["solver.dt=1e-4", "solver.dt_check=off"])
    outcome = run_sweep(cfg, store, SerialExecutor())
    assert len(outcome.done) == 3 and len(outcome.failed) == 3
    assert all("unstable run" in r.error for r in outcome.failed)


def test_max_wall_time_pool_stops_the_worker(tmp_path):
    store = tmp_path / "w.h5"
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), "-j", "2",
                                 "--set", "solver.max_wall_time=0.3 s",
                                 "--set", "solver.t_end=3 s", "--set", "striker.masses=[678 g]",
                                 "--set", "solver.sample_rate=400 kHz"])
    assert r.exit_code == 1, r.output
    assert "1 failed" in r.output
    (rid,) = Store(store).run_ids()
    err = Store(store).run(rid).attrs["error"]
    assert "exceeded solver.max_wall_time = 0.3 s" in err


def test_max_wall_time_serial_reports_the_overrun(tmp_path, monkeypatch):
    real = sweep_mod.simulate

    def slow(scene):
        time.sleep(0.3)
        return real(scene)

    monkeypatch.setattr(sweep_mod, "simulate", slow)
    cfg = load_config(SMOKE, ["solver.max_wall_time=0.1 s", "striker.masses=[678 g]"])
    outcome = run_sweep(cfg, tmp_path / "w.h5", SerialExecutor())
    assert "exceeded solver.max_wall_time = 0.1 s" in outcome.failed[0].error


def test_a_left_over_journal_is_committed_by_the_next_writer(tmp_path):
    """A driver killed between journaling a run and committing it: nothing is lost."""
    store = tmp_path / "j.h5"
    cfg = load_config(SMOKE)
    writer = StoreWriter(store, commit_interval=1e9)
    writer.__enter__()
    outcome = run_sweep(cfg, writer, SerialExecutor())
    assert len(outcome.done) == 3
    # As if SIGKILLed here: no final commit, only the journal and a torn temporary file.
    (journal_dir(store) / ".tmp-0123456789abcdef-1.h5").write_bytes(b"\x89HDF torn")
    assert sorted(Store(store).run_ids()) == sorted(r.run_id for r in outcome.done)
    writer._unlock()
    with StoreWriter(store) as again:
        assert sorted(again.statuses()) == sorted(r.run_id for r in outcome.done)
    assert not journal_dir(store).exists()
    with h5py.File(store, "r") as f:
        assert len(f["runs"]) == 3 and len(f["summary"]) == 3
