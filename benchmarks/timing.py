"""The benchmarks' timing rule, shared by every script that reports a time.

Each timing is the best of at least ``REPEATS`` calls and of as many as fit in
``TIME_BUDGET`` seconds (at most ``MAX_REPEATS``): a sub-millisecond run gets hundreds of
tries, a 30 ms one about 30, so both see the machine at its quietest over the same wall
time. Shared machines are noisy: with a fixed three tries, a 65 ms dem-fe run read 3.3 and
5.5 µs per step in two calls a minute apart.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

REPEATS = 5
TIME_BUDGET = 1.0
MAX_REPEATS = 500


def best_of(fn: Callable[[], Any], repeats: int = REPEATS) -> float:
    """Smallest wall time (s) of ``fn()`` under the rule above."""
    return min(timed(fn, repeats, lambda _result, seconds: seconds))


def best_result(fn: Callable[[], Any], key: Callable[[Any], float],
                repeats: int = REPEATS) -> Any:
    """The result of ``fn()`` with the smallest ``key`` (a time it reports itself, such as
    a kernel's own wall time), calls repeated under the rule above."""
    return min(timed(fn, repeats, lambda result, _seconds: result), key=key)


def timed(fn: Callable[[], Any], repeats: int, pick: Callable[[Any, float], Any]) -> list:
    out = []
    spent = 0.0
    while len(out) < repeats or (spent < TIME_BUDGET and len(out) < MAX_REPEATS):
        t0 = time.perf_counter()
        result = fn()
        seconds = time.perf_counter() - t0
        spent += seconds
        out.append(pick(result, seconds))
    return out


def best_cpu(fn: Callable[[], Any], rounds: int) -> float:
    """Smallest CPU time (s, ``time.process_time``) of ``rounds`` calls of ``fn()``: for a
    compiled loop timed part by part on a busy machine, where another process's load should
    not count."""
    best = float("inf")
    for _ in range(rounds):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best
