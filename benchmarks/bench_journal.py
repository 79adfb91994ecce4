"""What the sweep driver's journal write and commit of one dem-fe run cost (issue 25 item 4).

One run of the shipped Sobol' design (configs/paper_sobol.yaml's first dem-fe row; its full
``t_end``) is computed once (kept in ``--cache``), then journaled ``--runs`` times under new
run ids by ``StoreWriter.write`` (its commit held back) and committed four at a time, into
a fresh store. Prints the median and least wall time of a write, its median CPU time, the
commit's per run, and the bytes a run takes in its journal file and in a shard.
docs/performance.md, "Re-measured after the journal change". Side by side with an older
tree: run this file from inside that tree (it imports granchain from the current folder).

    .venv/bin/python benchmarks/bench_journal.py --runs 40
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.getcwd())  # the tree to measure: the current folder's granchain

from granchain import sweep  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.models.base import select_level  # noqa: E402
from granchain.store import StoreWriter  # noqa: E402


def one_run(cache: Path):
    """A dem-fe run of the Sobol' design, its scene and the sweep's config text."""
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    config = load_config(Path(__file__).resolve().parents[1] / "configs" / "paper_sobol.yaml")
    scene = next(s for s in config.scenes if select_level(s) == "dem-fe")
    out = (scene, sweep.execute(scene), sweep.config_text(config))
    cache.write_bytes(pickle.dumps(out))
    return out


def measure(runs: int, cache: Path) -> dict:
    scene, result, config_json = one_run(cache)
    meta, warns = sweep.scene_meta(scene), sweep.run_warnings(scene, result)
    wall, cpu, commit = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "bench.h5"
        with StoreWriter(store, commit_interval=1e9) as w:
            for i in range(runs + 1):  # the first one warms up, untimed
                run = dataclasses.replace(result, run_id=f"{i:016x}")
                w._last_commit = time.monotonic()  # the write's own commit does nothing
                t, c = time.perf_counter(), time.process_time()
                w.write(run, scene.to_json(), config_json, meta, warnings=warns)
                if i:
                    wall.append(time.perf_counter() - t)
                    cpu.append(time.process_time() - c)
                if i % 4 == 0:
                    journal = sum(p.stat().st_size
                                  for p in (store.parent / "bench.h5.journal").glob("*.h5"))
                    t = time.perf_counter()
                    n = w.commit(force=True)
                    commit.append((time.perf_counter() - t) / n)
                    per_journal = journal / n
        shards = sum(p.stat().st_size for p in (store.parent / "bench.h5.shards").glob("*.h5"))
    return {"write_median": statistics.median(wall), "write_min": min(wall),
            "write_cpu": statistics.median(cpu), "commit_median": statistics.median(commit[1:]),
            "journal_bytes": per_journal, "shard_bytes": shards / (runs + 1)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir())
                    / "granchain-bench-journal-run.pkl", help="the computed run, kept here")
    ap.add_argument("--no-deflate", action="store_true",
                    help="the histories chunked and checksummed but not deflated (to size "
                         "the deflate's share of a write; not a store granchain writes)")
    a = ap.parse_args(argv)
    if a.no_deflate:
        from granchain import store

        kept = store._array_options
        store._array_options = lambda arr: {k: v for k, v in kept(arr).items()
                                            if k in ("chunks", "fletcher32")}
    m = measure(a.runs, a.cache)
    how = " (no deflate)" if a.no_deflate else ""
    print(f"{Path.cwd().name}{how}: write {1e3 * m['write_median']:.1f} ms median "
          f"({1e3 * m['write_min']:.1f} least, CPU {1e3 * m['write_cpu']:.1f}), "
          f"commit {1e3 * m['commit_median']:.1f} ms a run; a run's bytes: journal "
          f"{m['journal_bytes']:.0f}, shard {m['shard_bytes']:.0f}; load "
          f"{os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
