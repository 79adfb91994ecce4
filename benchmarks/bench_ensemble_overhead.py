"""What a dem-fe run of an ensemble costs outside its kernel, per part (issue 25 item 4).

The shipped Sobol' design (configs/paper_sobol.yaml) changes the offset, the bead radius
and the guides' modulus in every row, so no per-process cache keyed on them (guide frames
and eigen-solves: models.dem._guides; settled states: models.settle._SETTLED) hits between
rows; only the two strikers of one row (and the rows that change neither) share them. The
benchmark sweeps the first RUNS distinct dem-fe runs of that design (its full t_end: the
kernel is what the overhead is a fraction of), after one untimed run to warm up on, into a
fresh store, in one process (serial executor) and in the pool (-j 2), and reports each
part's seconds per run and its fraction of the run's wall time; "outside" (the run's wall
time less its kernel) and "parts" (the parts' sum, a worker's imports shared by the whole
design's runs: what a full sweep pays) and "steady" (the parts without each worker's first
run, whose kernel load, settle-entry compile and first HDF5 file a full sweep pays once per
worker, not once per 32 runs). docs/performance.md, "Ensembles: the cost outside the
kernel (issue 25 item 4)".

    .venv/bin/python benchmarks/bench_ensemble_overhead.py --runs 32 --jobs serial,2

Parts (each timed by wrapping the function that does it, in the driver and in every
worker): imports (a fresh interpreter importing what a worker imports, once per process),
scenes (building the rows' scenes from the study: the driver), guides (geometry, FE frame,
eigen-solves: ``_guides``), setup (the rest of ``models.dem.setup``: assembly, contact
table), settle, kernel load (numba's cache), kernel, pack (``_pack``), checks (the
contact and record checks of ``models.base.simulate``), derive (``quantities.derive``),
other (the rest of ``sweep.execute``: plan, state allocation), transfer (pickling the
scene to a worker and its result back: measured by pickling them in the driver), journal
build (a pool worker's ``store.journal_image`` of its run: ``sweep.Journaled``), journal
(the driver's ``StoreWriter.write``, or in the pool ``write_image``, without its commit),
commit (``StoreWriter.commit``).

In the pool the run's wall time is the sweep's wall time times the workers over the runs;
its worker-side parts come back with each result (an attribute the driver reads before
the store writes it). The kernel's own time is the kernel's wall clock (RunResult's).
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from granchain import quantities, sweep  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.executors import ProcessPoolExecutor, SerialExecutor  # noqa: E402
from granchain.models import base, dem  # noqa: E402
from granchain.models.base import select_level  # noqa: E402
from granchain.store import StoreWriter  # noqa: E402

CONFIG = ROOT / "configs" / "paper_sobol.yaml"
# what a pool worker imports before its first run: the sweep's execute, the dem levels
WORKER_IMPORTS = "import granchain.sweep, granchain.models.dem"

# this process's seconds per part since the last take(); nested parts are inclusive
_SPENT: collections.Counter = collections.Counter()


def _timed(name: str, fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            _SPENT[name] += time.perf_counter() - start
    wrapper.__wrapped_part__ = name
    return wrapper


def _wrap(owner, attr: str, name: str) -> None:
    fn = getattr(owner, attr)
    if getattr(fn, "__wrapped_part__", None) is None:
        setattr(owner, attr, _timed(name, fn))


def instrument() -> None:
    """Wrap the functions each part is (idempotent; a pool worker does it at import)."""
    _wrap(dem, "_guides", "guides")
    _wrap(dem, "setup", "setup+guides")
    _wrap(dem, "settle", "settle")
    _wrap(dem, "settle_sensor_cap", "settle")
    _wrap(dem, "_pack", "pack")
    _wrap(base, "check_contacts", "checks")
    _wrap(base, "check_record", "checks")
    _wrap(quantities, "derive", "derive")
    _wrap(StoreWriter, "commit", "commit")
    if hasattr(sweep, "Journaled"):  # a pool worker builds its run's journal file
        _wrap(sweep, "journal_image", "journal build")
        call = sweep.Journaled.__call__
        if getattr(call, "__wrapped_part__", None) is None:
            def journaled(self, scene):
                result, image = call(self, scene)
                result.bench_parts.update(take())  # the journal build, in this worker
                return result, image
            journaled.__wrapped_part__ = "journaled"
            sweep.Journaled.__call__ = journaled


def take() -> dict[str, float]:
    out = dict(_SPENT)
    _SPENT.clear()
    return out


_EXECUTE = sweep.execute  # the real one (sweep_once puts timed_execute in its place)


def timed_execute(scene):
    """``sweep.execute`` with this run's parts attached (``result.bench_parts``)."""
    instrument()
    take()
    start = time.perf_counter()
    result = _EXECUTE(scene)
    parts = take()
    parts["execute"] = time.perf_counter() - start
    parts["kernel"] = result.wall_time if result.status == "ok" else 0.0
    parts["kernel load"] = float(result.meta.get("kernel_load_time_s", 0.0))
    parts["process"] = os.getpid()  # which worker: its first run pays its one-time costs
    result.bench_parts = parts
    return result


# the pool's affinity (executors: fn.affinity), where this tree's execute has one
timed_execute.affinity = getattr(_EXECUTE, "affinity", None)
instrument()  # also in a spawned worker, which imports this module to unpickle timed_execute


def import_seconds(repeats: int = 3) -> float:
    """A fresh interpreter's time to import what a worker imports (best of ``repeats``)."""
    code = ("import time; t = time.perf_counter(); " + WORKER_IMPORTS
            + "; print(time.perf_counter() - t)")
    best = float("inf")
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, cwd=ROOT).stdout
        best = min(best, float(out.split()[-1]))
    return best


def subset(runs: int, t_end: str | None):
    """The sweep config of the design's first ``runs`` distinct dem-fe runs, and the
    seconds its load took per row (it builds and checks every row's scene), and the next
    dem-fe run of the design (to warm up on)."""
    overrides = [f"solver.t_end={t_end}"] if t_end else []
    start = time.perf_counter()
    config = load_config(CONFIG, overrides)  # builds and checks every row's scene
    built = (time.perf_counter() - start) / len(config.scenes)
    chosen, seen = [], set()
    for scene in config.scenes:
        if scene.run_id not in seen and select_level(scene) == "dem-fe":
            seen.add(scene.run_id)
            chosen.append(scene)
        if len(chosen) == runs + 1:
            break
    import dataclasses

    # the last one warms this process up (numba's cache, the settle's kernels), untimed
    return dataclasses.replace(config, scenes=tuple(chosen[:runs])), built, chosen[runs]


def sweep_once(config, how: str, built: float) -> dict:
    """Sweep ``config`` into a fresh store (``how``: serial, or the pool's worker count);
    per-part seconds summed over its runs."""
    serial = how == "serial"
    jobs = 1 if serial else int(how)
    executor = SerialExecutor() if serial else ProcessPoolExecutor(jobs)
    totals: collections.Counter = collections.Counter()
    each: list[dict] = []  # every run's worker-side parts, in the order they came back
    sweep.execute = timed_execute  # what run_sweep hands the executor
    try:
        with tempfile.TemporaryDirectory() as tmp:
            store = Path(tmp) / "bench.h5"
            take()
            start = time.perf_counter()
            with StoreWriter(store) as writer:
                def reported(scene, result, *_counts):
                    totals.update({k: v for k, v in result.bench_parts.items()
                                   if k != "process"})
                    each.append({**result.bench_parts,
                                 "settle_cached": result.meta.get("settle_cached")})
                    t = time.perf_counter()
                    pickle.loads(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
                    totals["transfer"] += time.perf_counter() - t

                def journaled(original):  # the driver's journal write, less its commit
                    def write(*args, **kwargs):
                        committed = _SPENT["commit"]
                        t = time.perf_counter()
                        original(*args, **kwargs)
                        totals["journal"] += time.perf_counter() - t - (_SPENT["commit"]
                                                                        - committed)
                    return write

                writer.write = journaled(writer.write)
                if hasattr(writer, "write_image"):  # a pool worker built the file
                    writer.write_image = journaled(writer.write_image)
                outcome = sweep.run_sweep(config, writer, executor, on_result=reported)
            wall = time.perf_counter() - start
            driver = take()
    finally:
        sweep.execute = _EXECUTE
        executor.close()
    for scene in config.scenes:
        t = time.perf_counter()
        pickle.loads(pickle.dumps(scene, protocol=pickle.HIGHEST_PROTOCOL))
        totals["transfer"] += time.perf_counter() - t
    totals["commit"] += driver.get("commit", 0.0)  # in the writes and at the store's close
    failed = [r.run_id for r in outcome.done if r.status != "ok"]
    return {"how": how, "jobs": jobs, "runs": len(config.scenes), "wall": wall,
            "totals": dict(totals), "each": each,
            "failed": failed, "built": built}


DESIGN_RUNS = 2688  # configs/paper_sobol.yaml's distinct runs
PARTS = ("imports", "scenes", "guides", "setup", "settle", "kernel load", "other", "pack",
         "checks", "derive", "transfer", "journal build", "journal", "commit")


def table(m: dict, imports: float) -> tuple[list[str], float]:
    """Lines: each part's ms per run and its % of the run's wall time; the outside share."""
    n, jobs, t, serial = m["runs"], m["jobs"], m["totals"], m["how"] == "serial"
    # a run's wall time: the sweep's wall time shared by the workers; the imports are paid
    # once per worker process (the serial sweep's already in this process: added)
    run = (m["wall"] * jobs + (imports if serial else 0.0)) / n
    per = {
        "imports": imports * jobs / n,
        "scenes": m["built"],
        "guides": t.get("guides", 0.0) / n,
        "setup": (t.get("setup+guides", 0.0) - t.get("guides", 0.0)) / n,
        "settle": t.get("settle", 0.0) / n,
        "kernel load": t.get("kernel load", 0.0) / n,
        "pack": t.get("pack", 0.0) / n,
        "checks": t.get("checks", 0.0) / n,
        "derive": t.get("derive", 0.0) / n,
        "transfer": 0.0 if serial else t.get("transfer", 0.0) / n,
        "journal build": t.get("journal build", 0.0) / n,  # in a pool worker
        "journal": t.get("journal", 0.0) / n,
        "commit": t.get("commit", 0.0) / n,
    }
    inside = ("setup+guides", "settle", "kernel", "kernel load", "pack", "checks", "derive")
    per["other"] = (t.get("execute", 0.0) - sum(t.get(k, 0.0) for k in inside)) / n
    kernel = t.get("kernel", 0.0) / n
    where = "serial (one process)" if serial else f"pool -j {jobs}"
    lines = [f"{where}: {n} dem-fe runs, sweep {m['wall']:.2f} s, run {1e3 * run:.0f} ms, "
             f"kernel {1e3 * kernel:.0f} ms ({100 * kernel / run:.1f} %)"]
    lines += [f"  {name:<12} {1e3 * per[name]:8.1f} ms  {100 * per[name] / run:5.1f} %"
              for name in PARTS]
    outside = 1.0 - kernel / run
    lines.append(f"  {'outside':<12} {1e3 * (run - kernel):8.1f} ms  {100 * outside:5.1f} % "
                 f"(the run's wall time less its kernel)")
    # the same parts in a sweep of the whole design: a worker's imports shared by its share
    # of DESIGN_RUNS, no tail of a short sweep (workers idle at its end)
    parts = sum(v for k, v in per.items() if k != "imports") + imports * jobs / DESIGN_RUNS
    lines.append(f"  {'parts':<12} {1e3 * parts:8.1f} ms  {100 * parts / (parts + kernel):5.1f} % "
                 f"(the parts, the imports over the design's {DESIGN_RUNS} runs)")
    # a long sweep's steady state: each worker's first run (its kernels loaded, the settle's
    # entry compiled, h5py's first file) left out of the worker-side parts
    seen, steady = set(), []
    for e in m["each"]:
        if e.get("process") in seen:
            steady.append(e)
        seen.add(e.get("process"))
    if steady:
        worker = ("setup+guides", "settle", "kernel load", "pack", "checks", "derive",
                  "journal build")
        mean = {k: sum(e.get(k, 0.0) for e in steady) / len(steady)
                for k in (*worker, "execute", "kernel")}
        inside = ("setup+guides", "settle", "kernel", "kernel load", "pack", "checks",
                  "derive")
        driver = sum(per[k] for k in ("scenes", "transfer", "journal", "commit"))
        steady_parts = (sum(mean[k] for k in worker) + mean["execute"]
                        - sum(mean[k] for k in inside) + driver + imports * jobs / DESIGN_RUNS)
        lines.append(f"  {'steady':<12} {1e3 * steady_parts:8.1f} ms  "
                     f"{100 * steady_parts / (steady_parts + mean['kernel']):5.1f} % (the parts "
                     f"without each worker's first run: {len(steady)} runs, kernel "
                     f"{1e3 * mean['kernel']:.0f} ms, settle {1e3 * mean['settle']:.1f} ms, "
                     f"journal build {1e3 * mean['journal build']:.1f} ms)")
    if m["failed"]:
        lines.append(f"  failed: {m['failed']}")
    return lines, outside


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--jobs", default="serial,2",
                    help="comma-separated: serial (in this process) or a pool's worker count")
    ap.add_argument("--t-end", default=None, help="solver.t_end override (default: auto)")
    ap.add_argument("--json", default=None, help="also write the measurements here")
    a = ap.parse_args(argv)
    imports = import_seconds()
    config, built, warm = subset(a.runs, a.t_end)
    sweep.execute(warm)
    print(f"{CONFIG.name}: the first {a.runs} distinct dem-fe runs; worker imports "
          f"{1e3 * imports:.0f} ms a process; {os.cpu_count()} cores")
    out = []
    for how in a.jobs.split(","):
        m = sweep_once(config, how.strip(), built)
        lines, outside = table(m, imports)
        print("\n".join(lines))
        out.append({**m, "imports": imports, "outside": outside})
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
