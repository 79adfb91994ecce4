"""The Verlet step against the size of the model struct it takes: the paper's dem-fe step
(integrate_dem2d) with the model as dem.setup builds it and with one unused array more in
Dem2dGuides (after ``elem``, or at its end) or at the end of Dem2dModel, alternated in one
process (docs/performance.md "The guides' internal force vectorised across elements").

    .venv/bin/python benchmarks/bench_struct_fields.py [--rounds 8] [--repeat 1000]

numba passes a NamedTuple by value, every array as its 7 words, and compiles the kernels
anew for each struct type; the extra array is never read. The kernels are compiled into an
empty GRANCHAIN_CACHE_DIR (a temporary folder: the odd types stay out of the tree's
cache), so the run starts with about a minute of compiling. Prints each variant's CPU time
per step (the least of 5 runs of ``--repeat`` steps from the mid-impact state, median over
the rounds) and its ratio to the model as built, round by round.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

os.environ["GRANCHAIN_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-struct-fields-")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.profile_dem_step import _copy, mid_impact  # noqa: E402
from granchain.core.dem2d import integrate_dem2d  # noqa: E402
from granchain.core.structs import Dem2dVerletRun, dem2d_histories  # noqa: E402
from granchain.scene import impact_energy  # noqa: E402


def _with_field(struct, after: str | None) -> tuple:
    """``struct`` as a NamedTuple of one more field, an unused array, after field ``after``
    (None: at the end); the other fields the same arrays."""
    names = list(struct._fields)
    at = len(names) if after is None else names.index(after) + 1
    names.insert(at, "unused")
    values = [getattr(struct, n) for n in struct._fields]
    values.insert(at, np.zeros(1664))
    grown = NamedTuple(type(struct).__name__, [(n, object) for n in names])
    return grown(*values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=1000)
    a = parser.parse_args()
    scene, s, x, p = mid_impact("dem-fe", 40.5e-3, 28.2e-3, 0.5e-3)
    model = s.model
    variants = {
        "as built": model,
        "Dem2dGuides + 1 array after elem": model._replace(
            guides=_with_field(model.guides, "elem")),
        "Dem2dGuides + 1 array at its end": model._replace(
            guides=_with_field(model.guides, None)),
        "Dem2dModel + 1 array at its end": _with_field(model, None),
    }
    n = a.repeat
    run = Dem2dVerletRun(dt=p.dt, n_steps=n, fast_every=n + 1, slow_every=n + 1,
                         energy_scale=impact_energy(scene), energy_tolerance=1e300)

    def step(m) -> float:
        best = np.inf
        for _ in range(5):
            y, out = _copy(x), dem2d_histories(1, 1, s.monitor)
            t0 = time.process_time()
            integrate_dem2d(m, y, run, out, None, None, None)
            best = min(best, time.process_time() - t0)
        return best / n * 1e9

    finals = {}
    for name, m in variants.items():  # compile, and check every variant steps alike
        y = _copy(x)
        integrate_dem2d(m, y, run, dem2d_histories(1, 1, s.monitor), None, None, None)
        finals[name] = y.pos
    assert all(np.array_equal(v, finals["as built"]) for v in finals.values())
    times = {name: [] for name in variants}
    for r in range(a.rounds):
        names = list(variants) if r % 2 == 0 else list(variants)[::-1]
        for name in names:
            times[name].append(step(variants[name]))
    base = np.array(times["as built"])
    print(f"dem-fe paper step from 0.5 ms, {n} steps, CPU ns a step (median of {a.rounds} "
          f"rounds), / as built round by round; load {os.getloadavg()[0]:.2f}")
    for name, t in times.items():
        print(f"  {name:34s} {np.median(t):7.1f}  {np.median(np.array(t) / base):.3f}")


if __name__ == "__main__":
    main()
