"""Executors behind one interface: dead and overrunning workers, identical results everywhere,
and a real dask scheduler with two workers on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from granchain.config import load_config
from granchain.executors import ProcessPoolExecutor, SerialExecutor, WorkerLost
from granchain.store import Store
from granchain.sweep import run_sweep
from granchain_cli.main import cli

SMOKE = "configs/smoke.yaml"
BIN = Path(sys.executable).parent


# Module-level so that spawned workers can import them.
def kill_self_on_two(x: int) -> int:
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return x * x


def sleep_on_one(x: int) -> int:
    if x == 1:
        time.sleep(60)
    return x


def raise_on_zero(x: int) -> int:
    if x == 0:
        raise RuntimeError("boom")
    return x


def process_id(x: int) -> tuple[int, int]:
    return x, os.getpid()


def modules_loaded(names: tuple[str, ...]) -> tuple[int, list[str]]:
    return os.getpid(), [name for name in names if name in sys.modules]


def test_a_pool_started_early_has_imported_its_preload_before_its_first_item():
    """``start`` spawns every worker at once, each importing the modules it is given before
    it takes an item (a sweep's run path, while the driver loads the config), and a worker
    spawned in place of a lost one imports them too."""
    preload = ("granchain.sweep", "granchain.models.dem")
    ex = ProcessPoolExecutor(2)
    try:
        ex.start(preload)
        assert len(ex._pool) == 2 and all(w.proc.is_alive() for w in ex._pool)
        started = {w.proc.pid for w in ex._pool}
        out = dict(ex.map_unordered(kill_self_on_two, range(4), lost=lambda x, why: why))
        assert "killed by SIGKILL" in out[2]  # its worker replaced, and the replacement...
        seen = [pid_modules for _, pid_modules in ex.map_unordered(modules_loaded,
                                                                  [preload] * 6)]
    finally:
        ex.close()
    assert all(modules == list(preload) for _, modules in seen)
    assert {pid for pid, _ in seen} - started  # ... is a new process that imported them
    assert not ex._pool


def test_a_sweep_refused_at_load_leaves_no_worker_behind(tmp_path):
    """The sweep's pool starts before the config loads: a refused config stops it."""
    import multiprocessing

    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\noffsets: [1 parsec]\n")
    result = CliRunner().invoke(cli, ["sweep", str(bad), "-o", str(tmp_path / "s.h5"),
                                      "-j", "2"])
    assert result.exit_code == 2 and "offsets" in result.output
    assert multiprocessing.active_children() == []
    assert not (tmp_path / "s.h5").exists()


def test_pool_survives_a_worker_killed_by_sigkill():
    ex = ProcessPoolExecutor(2)
    try:
        out = dict(ex.map_unordered(kill_self_on_two, range(5), lost=lambda x, why: why))
    finally:
        ex.close()
    assert {k: v for k, v in out.items() if k != 2} == {0: 0, 1: 1, 3: 9, 4: 16}
    assert "killed by SIGKILL" in out[2] and "2 time(s)" in out[2]


def test_pool_stops_a_worker_past_its_limit_and_goes_on():
    ex = ProcessPoolExecutor(2)
    try:
        # the limit runs from when an item is sent, a fresh worker's start-up included: the
        # quick items get none, so that a loaded machine cannot stop them too
        out = dict(ex.map_unordered(sleep_on_one, range(4),
                                    limit=lambda x: 1.5 if x == 1 else None,
                                    lost=lambda x, why: why))
    finally:
        ex.close()
    assert out[0] == 0 and out[2] == 2 and out[3] == 3
    assert out[1].startswith("exceeded the wall-time limit of 1.5 s")  # stopped, not waited for


def test_pool_without_lost_handler_raises_worker_lost():
    ex = ProcessPoolExecutor(1)
    try:
        with pytest.raises(WorkerLost, match="boom"):
            list(ex.map_unordered(raise_on_zero, [0]))
    finally:
        ex.close()


def test_serial_executor_is_in_process():
    ex = SerialExecutor()
    here = os.getpid()
    assert list(ex.map_unordered(process_id, [1, 2])) == [(1, (1, here)), (2, (2, here))]
    with pytest.raises(RuntimeError, match="^boom$"):  # the call's own error, unwrapped
        list(ex.map_unordered(raise_on_zero, [1, 0]))


def test_pool_runs_in_other_processes():
    ex = ProcessPoolExecutor(2)
    try:
        pids = {pid for _, (_, pid) in ex.map_unordered(process_id, range(4))}
    finally:
        ex.close()
    assert pids and os.getpid() not in pids


def _store_contents(path: Path) -> tuple[dict, dict]:
    s = Store(path)
    table = s.summary.drop(columns=["wall_time_s"]).set_index("run_id").sort_index()
    arrays = {rid: s.run(rid).arrays for rid in table.index}
    return table.to_dict("index"), arrays


def assert_same_store(a: Path, b: Path) -> None:
    sa, aa = _store_contents(a)
    sb, ab = _store_contents(b)
    assert sa.keys() == sb.keys() and len(sa) == 3
    for rid in sa:
        for key, value in sa[rid].items():  # bit-identical numbers, NaN == NaN
            other = sb[rid][key]
            assert value == other or (value != value and other != other), (rid, key)
        assert aa[rid].keys() == ab[rid].keys()
        for name in aa[rid]:
            np.testing.assert_array_equal(aa[rid][name], ab[rid][name], err_msg=name)


@pytest.fixture(scope="module")
def serial_store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("serial") / "smoke.h5"
    outcome = run_sweep(load_config(SMOKE), path, SerialExecutor())
    assert len(outcome.done) == 3 and not outcome.failed
    return path


def test_serial_and_pool_give_bit_identical_stores(serial_store, tmp_path):
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(tmp_path / "p.h5"), "-j", "2"])
    assert r.exit_code == 0, r.output
    assert_same_store(serial_store, tmp_path / "p.h5")


def test_same_config_same_run_ids():
    a, b = load_config(SMOKE), load_config(SMOKE)
    assert [s.run_id for s in a.scenes] == [s.run_id for s in b.scenes]
    c = load_config(SMOKE, ["striker.masses=[14.1 g]"])
    assert c.scenes[0].run_id == a.scenes[0].run_id  # a run's id depends on its scene only


# --- a real dask cluster --------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    from distributed import Client

    logs = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen] = []
    env = dict(os.environ, PYTHONPATH=os.getcwd())

    def start(name: str, *args: str) -> None:
        log = open(logs / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        procs.append(subprocess.Popen([str(BIN / "dask"), *args], stdout=log,
                                      stderr=subprocess.STDOUT, env=env,
                                      start_new_session=True))

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port),
              "--no-dashboard")
        for i in range(2):
            start(f"worker{i}", "worker", address, "--nthreads", "1", "--nworkers", "1",
                  "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}")
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        _stop(procs[1:])
        _stop(procs[:1])


def test_dask_cluster_gives_the_same_store(dask_scheduler, serial_store, tmp_path):
    out = tmp_path / "d.h5"
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(out), "--executor", "dask",
                                 "--scheduler", dask_scheduler])
    assert r.exit_code == 0, r.output
    assert "3 run(s) done" in r.output
    # a scheduler's workers compile or load their own kernels: no pre-pass (issue 25 item 3)
    assert "kernels for" not in r.stderr
    assert_same_store(serial_store, out)
    # Resuming through dask runs nothing again.
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(out), "--executor", "dask",
                                 "--scheduler", dask_scheduler])
    assert r.exit_code == 0 and "0 run(s) done, 3 already stored" in r.output


def test_unreachable_scheduler_is_one_line(tmp_path):
    out = tmp_path / "x.h5"
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(out), "--executor", "dask",
                                 "--scheduler", "nonsense://nowhere"])
    assert r.exit_code == 2
    assert r.output.count("\n") == 1 and "cannot reach the dask scheduler" in r.output
    assert not out.exists()
