"""Executors: where the runs of a sweep execute. One small interface, several backends.

An executor maps a picklable function over items and yields ``(item, result)`` pairs in
completion order. Workers only compute and return arrays; the driver alone writes the
store, whichever executor runs the work.

``map_unordered(fn, items, limit=None, lost=None)``:

* ``limit(item)`` -> seconds or None: the wall time an item may take. The process pool
  stops (SIGKILL) a worker past it; serial and dask cannot stop a running call, so there the
  function itself must report an overrun (``sweep.execute`` does).
* ``lost(item, why)`` -> result: what to yield for an item whose worker died twice or went
  past its limit. Without it such an item raises ``WorkerLost``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import wait as mp_wait
from typing import Any, Protocol

from granchain.errors import GranchainError

Limit = Callable[[Any], float | None]
Lost = Callable[[Any, str], Any]

# A scene whose worker died this many times is reported lost rather than run again: it is
# most likely the scene itself that kills its worker (memory, a segfault).
MAX_ATTEMPTS = 2


class WorkerLost(RuntimeError):
    """An item whose worker died or went past its time limit, and no ``lost`` handler."""


class Executor(Protocol):
    name: str
    # whether its workers are processes of this machine, sharing its kernel cache: a sweep
    # then has them prepare its kernels once before the runs (sweep.prepare_sweep_kernels)
    prepares_kernels: bool

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      limit: Limit | None = None,
                      lost: Lost | None = None) -> Iterator[tuple[Any, Any]]: ...

    def close(self) -> None: ...


def _lost(lost: Lost | None, item: Any, why: str) -> Any:
    if lost is None:
        raise WorkerLost(why)
    return lost(item, why)


class SerialExecutor:
    """In-process, one run after another: for debugging and profiling."""

    name = "serial"
    prepares_kernels = False  # its one process compiles each kernel at its first run

    def map_unordered(self, fn, items, limit=None, lost=None):
        for item in items:
            yield item, fn(item)

    def close(self) -> None:
        pass


# --- local process pool ----------------------------------------------------------------------


def _worker_main(conn) -> None:
    """A pool worker: receive (index, fn, item), send back (index, ok, result or error)."""
    # Ctrl-C, and the SIGHUP of a closed terminal, go to the whole process group; the driver
    # alone decides how to stop (it commits, then stops its workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with contextlib.suppress(Exception):  # Linux: die with the driver, even on its SIGKILL
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() == 1:
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, fn, item = msg
        try:
            out = (index, True, fn(item))
        except BaseException as exc:  # noqa: BLE001 - reported to the driver, not fatal here
            out = (index, False, f"{type(exc).__name__}: {exc}")
        try:
            conn.send(out)
        except (OSError, ValueError):
            return


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.task: tuple[int, float | None] | None = None  # (index, deadline)

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.kill()
        self.proc.join(timeout=5)
        with contextlib.suppress(Exception):
            self.conn.close()

    def stop(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.send(None)
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.kill()
        with contextlib.suppress(Exception):
            self.conn.close()


class ProcessPoolExecutor:
    """A local pool of worker processes (default: one per core), one task per worker at a time.

    The driver knows which worker runs which item and since when, so it can stop a worker
    past the item's time limit, and notices a worker that dies (SIGKILL, segfault, OOM):
    the item goes back in the queue once, on a fresh worker, then is reported lost.
    """

    name = "pool"
    prepares_kernels = True

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        # spawn: workers start clean (no inherited HDF5 handles or numba threads).
        self._ctx = multiprocessing.get_context("spawn")
        self._pool: list[_Worker] = []

    def _spawn(self) -> _Worker:
        w = _Worker(self._ctx)
        self._pool.append(w)
        return w

    def _retire(self, w: _Worker) -> None:
        w.kill()
        self._pool.remove(w)

    def map_unordered(self, fn, items, limit=None, lost=None):
        items = list(items)
        queue = deque(range(len(items)))
        attempts = [0] * len(items)
        while len(self._pool) < min(self.workers, len(items)):
            self._spawn()
        while queue or any(w.task for w in self._pool):
            for w in self._pool:
                if w.task is None and queue:
                    i = queue.popleft()
                    seconds = limit(items[i]) if limit is not None else None
                    w.task = (i, None if seconds is None else time.monotonic() + seconds)
                    attempts[i] += 1
                    try:
                        w.conn.send((i, fn, items[i]))
                    except (OSError, ValueError):
                        pass  # a dead worker: noticed below through its sentinel
            busy = [w for w in self._pool if w.task is not None]
            deadlines = [w.task[1] for w in busy if w.task[1] is not None]
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            ready = set(mp_wait([w.conn for w in busy] + [w.proc.sentinel for w in busy],
                                timeout))
            for w in busy:
                i = w.task[0]
                if w.conn in ready or w.proc.sentinel in ready:
                    try:
                        index, ok, out = w.conn.recv()
                    except (EOFError, OSError):  # the worker died
                        w.proc.join(timeout=5)  # reap it, to say how it died
                        code = w.proc.exitcode
                        self._retire(w)
                        self._spawn()
                        why = (f"the worker process died ({_exit_text(code)}) while running "
                               f"this item, {attempts[i]} time(s)")
                        if attempts[i] < MAX_ATTEMPTS:
                            queue.appendleft(i)
                        else:
                            yield items[i], _lost(lost, items[i], why)
                        continue
                    w.task = None
                    if not ok:  # fn raised past its own guard: same as a lost item
                        yield items[index], _lost(lost, items[index], out)
                    else:
                        yield items[index], out
                elif w.task[1] is not None and time.monotonic() >= w.task[1]:
                    seconds = limit(items[i])
                    self._retire(w)
                    self._spawn()
                    yield items[i], _lost(lost, items[i], f"exceeded the wall-time limit of "
                                          f"{seconds:g} s; its worker was stopped")

    def close(self) -> None:
        for w in list(self._pool):
            if w.task is None:
                w.stop()
            else:
                w.kill()  # busy on a run nobody waits for any more
        self._pool.clear()


def _exit_text(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-code).name}"
    return f"exit code {code}"


# --- dask ------------------------------------------------------------------------------------


class DaskExecutor:
    """dask.distributed: a scheduler at ``address``, or a LocalCluster when none is given.

    A worker that dies is handled by dask itself (its tasks go to other workers; a task that
    kills ``distributed.scheduler.allowed-failures`` workers fails with KilledWorker, which
    comes back here as a lost item).
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None,
                 connect_timeout: float = 20.0):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise GranchainError("--executor dask needs dask.distributed: pip install "
                                 "'granchain[dask]'") from None
        self._cluster = None
        # a local cluster's workers share this machine's kernel cache; a scheduler's may
        # not: each of its workers compiles, or loads, its own at its first run
        self.prepares_kernels = address is None
        try:
            if address:
                self._client = Client(address, timeout=connect_timeout)
            else:
                self._cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                             threads_per_worker=1, processes=True,
                                             dashboard_address=None)
                self._client = Client(self._cluster)
        except (OSError, ValueError) as exc:  # unreachable, or a malformed address
            where = address or "a local cluster"
            raise GranchainError(f"--scheduler: cannot reach the dask scheduler at {where} "
                                 f"({str(exc).splitlines()[0]})") from None

    def map_unordered(self, fn, items, limit=None, lost=None):
        from distributed import as_completed

        items = list(items)
        futures = {self._client.submit(fn, item, pure=False): i for i, item in enumerate(items)}
        try:
            for future in as_completed(list(futures)):
                i = futures.pop(future)
                try:
                    out = future.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost connection ...
                    out = _lost(lost, items[i], f"dask: {type(exc).__name__}: {exc}")
                future.release()
                yield items[i], out
        finally:
            for future in futures:
                future.cancel()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()


# name -> factory(workers, scheduler): registering an executor here makes it a choice of
# ``granchain sweep --executor`` (docs/extending.md)
EXECUTORS: dict[str, Callable[[int | None, str | None], Executor]] = {
    "pool": lambda workers, scheduler: ProcessPoolExecutor(workers),
    "serial": lambda workers, scheduler: SerialExecutor(),
    "dask": lambda workers, scheduler: DaskExecutor(scheduler, workers),
}
SCHEDULED = ("dask",)  # executors that take a scheduler address


def make_executor(kind: str = "pool", workers: int | None = None,
                  scheduler: str | None = None) -> Executor:
    if kind not in EXECUTORS:
        raise GranchainError(
            f"--executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
    if scheduler and kind not in SCHEDULED:
        raise GranchainError(f"--scheduler: only used with --executor {' or '.join(SCHEDULED)}")
    return EXECUTORS[kind](workers, scheduler)
