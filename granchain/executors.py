"""Executors: where the runs of a sweep execute. One small interface, several backends.

An executor maps a picklable function over items and yields ``(item, result)`` pairs in
completion order. Workers only compute and return arrays; the driver alone writes the
store, whichever executor runs the work.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol


class Executor(Protocol):
    name: str

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[
            tuple[Any, Any]]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """In-process, one run after another: for debugging and profiling."""

    name = "serial"

    def map_unordered(self, fn, items):
        for item in items:
            yield item, fn(item)

    def close(self) -> None:
        pass


def _indexed_call(args):
    fn, index, item = args
    return index, fn(item)


class ProcessPoolExecutor:
    """A local multiprocessing pool (default: one worker per core)."""

    name = "pool"

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        # spawn: workers start clean (no inherited HDF5 handles or numba threads).
        self._pool = multiprocessing.get_context("spawn").Pool(self.workers)

    def map_unordered(self, fn, items):
        items = list(items)
        jobs = ((fn, i, item) for i, item in enumerate(items))
        for index, result in self._pool.imap_unordered(_indexed_call, jobs):
            yield items[index], result

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()


class DaskExecutor:
    """dask.distributed: a scheduler at ``address``, or a LocalCluster when none is given."""

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        from distributed import Client, LocalCluster

        self._cluster = None
        if address:
            self._client = Client(address)
        else:
            self._cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                         threads_per_worker=1, processes=True)
            self._client = Client(self._cluster)

    def map_unordered(self, fn, items):
        from distributed import as_completed

        items = list(items)
        futures = {self._client.submit(fn, item, pure=False): i for i, item in enumerate(items)}
        for future in as_completed(futures):
            yield items[futures[future]], future.result()

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


EXECUTORS = ("pool", "serial", "dask")


def make_executor(kind: str = "pool", workers: int | None = None,
                  scheduler: str | None = None) -> Executor:
    if kind == "serial" or (kind == "pool" and workers == 1):
        return SerialExecutor()
    if kind == "pool":
        return ProcessPoolExecutor(workers)
    if kind == "dask":
        return DaskExecutor(scheduler, workers)
    raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
