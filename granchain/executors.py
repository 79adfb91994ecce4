"""Executors: where the runs of a sweep execute. One small interface, several backends.

An executor maps a picklable function over items and yields ``(item, result)`` pairs in
completion order. Workers compute and return arrays (a local pool's also the bytes of each
run's journal file: ``journals``); the driver alone writes the store, whichever executor
runs the work.

``map_unordered(fn, items, limit=None, lost=None)``:

* ``limit(item)`` -> seconds or None: the wall time an item may take. The process pool
  stops (SIGKILL) a worker past it; serial and dask cannot stop a running call, so there the
  function itself must report an overrun (``sweep.execute`` does).
* ``lost(item, why)`` -> result: what to yield for an item whose worker died twice or went
  past its limit. Without it such an item raises ``WorkerLost``.

``fn.affinity(item)`` -> a hashable key or None, when ``fn`` has that attribute: items of one
key share what a worker caches (``sweep.execute``: the guide frames, eigen-solves and settled
state of one row of a study, shared by its strikers). The process pool gives an item to a
worker that ran its key when it can, and never lets a worker wait for it; the others ignore
it. Order and assignment change no result (a cache hit is the cold value's copy).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import importlib
import itertools
import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from multiprocessing.connection import wait as mp_wait
from typing import Any, Protocol

from granchain.errors import GranchainError

Limit = Callable[[Any], float | None]
Lost = Callable[[Any, str], Any]

# A scene whose worker died this many times is reported lost rather than run again: it is
# most likely the scene itself that kills its worker (memory, a segfault).
MAX_ATTEMPTS = 2
# the pool: the affinity keys a worker remembers (its caches hold 16 guide frames and settled
# states), and how far down the queue a free worker looks for an item of one of them
AFFINITY_MEMORY = 16
AFFINITY_WINDOW = 64
# BLAS threads of a pool worker, unless the environment sets them: the workers already fill
# the cores, and the small dense solves of a run's setup (an eigen-solve of a few hundred
# DOF) ran 10-100 times slower with OpenBLAS threads competing for them (issue 25 item 4)
WORKER_BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                       "MKL_NUM_THREADS": "1"}


class WorkerLost(RuntimeError):
    """An item whose worker died or went past its time limit, and no ``lost`` handler."""


class Executor(Protocol):
    name: str
    # whether its workers are processes of this machine, sharing its kernel cache: a sweep
    # then has them prepare its kernels once before the runs (sweep.prepare_sweep_kernels)
    prepares_kernels: bool
    # whether its workers share this machine's clock and versions: a sweep then has them build
    # their runs' journal files and the driver only writes the bytes (sweep.Journaled)
    journals: bool

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      limit: Limit | None = None,
                      lost: Lost | None = None) -> Iterator[tuple[Any, Any]]: ...

    def start(self, preload: Sequence[str] = ()) -> None:
        """Start the workers now (they import ``preload``) instead of at the first map, so
        that their start-up overlaps the driver's own work before it; a no-op where the
        workers are not this executor's to start."""
        ...

    def close(self) -> None: ...


def _lost(lost: Lost | None, item: Any, why: str) -> Any:
    if lost is None:
        raise WorkerLost(why)
    return lost(item, why)


class SerialExecutor:
    """In-process, one run after another: for debugging and profiling."""

    name = "serial"
    prepares_kernels = False  # its one process compiles each kernel at its first run
    journals = False  # its one process is the driver

    def map_unordered(self, fn, items, limit=None, lost=None):
        for item in items:
            with blas_threads(1):  # as a pool worker runs it (WORKER_BLAS_THREADS)
                out = fn(item)
            yield item, out

    def start(self, preload: Sequence[str] = ()) -> None:
        pass  # its one process: nothing to start

    def close(self) -> None:
        pass


# --- local process pool ----------------------------------------------------------------------


def _worker_main(conn, preload: Sequence[str] = ()) -> None:
    """A pool worker: import ``preload``, then receive (index, fn, item), send back (index,
    ok, result or error)."""
    # Ctrl-C, and the SIGHUP of a closed terminal, go to the whole process group; the driver
    # alone decides how to stop (it commits, then stops its workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with contextlib.suppress(Exception):  # Linux: die with the driver, even on its SIGKILL
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() == 1:
        return
    for module in preload:  # a module that fails here fails again, reported, in its item
        with contextlib.suppress(Exception):
            importlib.import_module(module)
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
    def __init__(self, ctx, preload: Sequence[str] = ()):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, tuple(preload)), daemon=True)
        with _environment(WORKER_BLAS_THREADS):  # read by the worker's first numpy import
            self.proc.start()
        child.close()
        self.task: tuple[int, float | None] | None = None  # (index, deadline)
        self.keys: collections.deque = collections.deque(maxlen=AFFINITY_MEMORY)

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.kill()
        self.proc.join(timeout=5)
        with contextlib.suppress(Exception):
            self.conn.close()

    def ask_to_stop(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.send(None)

    def stop(self) -> None:
        """After ``ask_to_stop``: wait for it to exit (2 s at most), else kill it."""
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.kill()
        with contextlib.suppress(Exception):
            self.conn.close()


@contextlib.contextmanager
def _environment(defaults: dict[str, str]):
    """os.environ with ``defaults`` where it has no value of its own, then as it was."""
    added = [k for k in defaults if k not in os.environ]
    os.environ.update({k: defaults[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _openblas() -> list[tuple[Callable[[], int], Callable[[int], None]]]:
    """(get, set) of the thread count of each OpenBLAS this process has loaded (numpy's and
    scipy's wheels each bundle their own, under their own symbol names); none off Linux."""
    try:
        with open("/proc/self/maps") as f:
            paths = sorted({line.split()[-1] for line in f
                            if "openblas" in line.lower() and line.split()[-1].startswith("/")})
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    out.append((get, put))
                    break
            else:
                continue
            break
    return out


@contextlib.contextmanager
def blas_threads(count: int):
    """OpenBLAS at ``count`` threads in this process, then as it was; unless the environment
    sets OPENBLAS_NUM_THREADS (the user's choice stands). For the serial executor, which runs
    in the driver's process, where numpy already read the environment."""
    libs = [] if "OPENBLAS_NUM_THREADS" in os.environ else _openblas()
    before = [get() for get, _ in libs]
    for _, put in libs:
        put(count)
    try:
        yield
    finally:
        for (_, put), n in zip(libs, before, strict=True):
            put(n)


def _interned(keys: Iterable[Any]) -> list[int | None]:
    """Each key as a small int (the first of its kind's place), None as None: ``_pick``
    compares ints, not a scene's dataclasses."""
    ids: dict[Any, int] = {}
    return [None if k is None else ids.setdefault(k, len(ids)) for k in keys]


def _pick(queue: deque, keys: list | None, w: _Worker, others: list[_Worker]) -> int:
    """The queued item for the free worker ``w``: the first (within AFFINITY_WINDOW) of a key
    it ran, else the first of a key no other worker ran (or of no key), else the first."""
    if keys is None:
        return queue.popleft()
    theirs = {k for o in others if o is not w for k in o.keys}
    fresh = None
    for pos, i in enumerate(itertools.islice(queue, AFFINITY_WINDOW)):
        key = keys[i]
        if key is not None and key in w.keys:
            break
        if fresh is None and (key is None or key not in theirs):
            fresh = pos
    else:
        pos = 0 if fresh is None else fresh
    i = queue[pos]
    del queue[pos]
    if keys[i] is not None:
        if keys[i] in w.keys:
            w.keys.remove(keys[i])
        w.keys.append(keys[i])  # the most recent last, as the caches' LRU order
    return i


class ProcessPoolExecutor:
    """A local pool of worker processes (default: one per core), one task per worker at a time.

    The driver knows which worker runs which item and since when, so it can stop a worker
    past the item's time limit, and notices a worker that dies (SIGKILL, segfault, OOM):
    the item goes back in the queue once, on a fresh worker, then is reported lost.
    """

    name = "pool"
    prepares_kernels = True
    journals = True  # its workers build their runs' journal files (sweep.Journaled)

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        # spawn: workers start clean (no inherited HDF5 handles or numba threads).
        self._ctx = multiprocessing.get_context("spawn")
        self._pool: list[_Worker] = []
        self._preload: tuple[str, ...] = ()

    def start(self, preload: Sequence[str] = ()) -> None:
        """Spawn every worker now, each importing ``preload`` (and so does a worker spawned
        later in place of a lost one) while the driver goes on: a sweep starts them before
        it loads its config, and its first runs need not wait for a worker's imports."""
        self._preload = tuple(preload)
        while len(self._pool) < self.workers:
            self._spawn()

    def _spawn(self) -> _Worker:
        w = _Worker(self._ctx, self._preload)
        self._pool.append(w)
        return w

    def _retire(self, w: _Worker) -> None:
        w.kill()
        self._pool.remove(w)

    def map_unordered(self, fn, items, limit=None, lost=None):
        items = list(items)
        queue = deque(range(len(items)))
        attempts = [0] * len(items)
        affinity = getattr(fn, "affinity", None)
        keys = None if affinity is None else _interned(affinity(item) for item in items)
        while len(self._pool) < min(self.workers, len(items)):
            self._spawn()

        def dispatch(w: _Worker) -> None:
            i = _pick(queue, keys, w, self._pool)
            seconds = limit(items[i]) if limit is not None else None
            w.task = (i, None if seconds is None else time.monotonic() + seconds)
            attempts[i] += 1
            try:
                w.conn.send((i, fn, items[i]))
            except (OSError, ValueError):
                pass  # a dead worker: noticed below through its sentinel

        while queue or any(w.task for w in self._pool):
            for w in self._pool:
                if w.task is None and queue:
                    dispatch(w)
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
                    if queue:  # its next item before the driver takes this result (journals
                        dispatch(w)  # it): the worker need not wait for the driver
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
        idle = [w for w in self._pool if w.task is None]
        for w in idle:  # all asked first: they exit side by side
            w.ask_to_stop()
        for w in self._pool:
            if w in idle:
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
    journals = False  # a scheduler's workers may be other machines: the driver journals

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

    def start(self, preload: Sequence[str] = ()) -> None:
        pass  # its workers are the cluster's, started with it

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
