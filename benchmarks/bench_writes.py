"""What writing the store costs (issue 22 item 5): journal writes, a commit, the index.

Every HDF5 file of the store is built in memory and written with os.write (granchain.
output_files; before issue 22 libhdf5 wrote it to the disk itself, and crashed on a full
one). This measures, in a fresh child process each (so that its peak RSS is its own):

- *journal*: ``StoreWriter.write`` of N runs of about 1 MB each on disk (six histories of
  24,000 samples, a heavy striker's record at 400 kHz), mean ms per run;
- *commit*: the closing commit of those N runs into shards (and the index), s, MB written,
  and the child's peak RSS before and after it (what the commit added);
- *index*: the closing commit of a store grown to 10,000 small runs (benchmarks/
  bench_store.py's ``grow``): the index rewritten, s.

``--baseline DIR`` (a checkout of another commit, e.g. ``git archive e2f98d4 | tar -x -C
DIR``) times that code too, alternately with this one in each repeat (the same load on a
shared machine for both):

    .venv/bin/python benchmarks/bench_writes.py [--runs 200] [--repeat 3] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SAMPLES = 24_000
HISTORIES = 6


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _heavy(config_json: str, base, i: int):
    from granchain import quantities
    from granchain.keys import replace_path
    from granchain.models.base import RunResult
    from granchain.quantities import AnalysisInputs
    from granchain.sweep import scene_meta

    scene = replace_path(base, "striker.mass", 0.2 + i * 1e-6)
    rng = np.random.default_rng(i)
    t = np.arange(SAMPLES) * 2.5e-6
    histories = {"t": t}
    for k in range(HISTORIES - 1):  # smooth signals with noise: gzip as a real record does
        histories[f"h{k}"] = np.sin(t * (300 + 40 * k)) * 1e3 + rng.normal(0, 1e-3, SAMPLES)
    histories["sensor_force"] = np.abs(histories.pop("h0"))
    result = RunResult(run_id=scene.run_id, model="chain1d", status="ok", dt=1e-7,
                       n_steps=10 * SAMPLES, wall_time=0.5, histories=histories,
                       units={k: "N" for k in histories} | {"t": "s"},
                       time_bases={k: "t" for k in histories if k != "t"})
    result.derived = quantities.derive(histories, AnalysisInputs.of_scene(scene), "chain1d")
    return scene.to_json(), scene_meta(scene), result


def child_sweep(folder: Path, runs: int) -> dict:
    from granchain.config import build_config
    from granchain.store import StoreWriter

    raw = {"name": "bench", "offsets": ["0 mm"], "striker": {"masses": ["200 g"]}}
    base = build_config(raw).scenes[0]
    config_json = json.dumps(raw, sort_keys=True)
    made = [_heavy(config_json, base, i) for i in range(runs)]
    path = folder / "s.h5"
    writer = StoreWriter(path, commit_interval=1e9)
    writer.__enter__()
    start = time.perf_counter()
    for scene_json, meta, result in made:
        writer.write(result, scene_json, config_json, meta)
    journal = (time.perf_counter() - start) / runs
    journal_mb = sum(p.stat().st_size for p in (folder / "s.h5.journal").iterdir()) / 1e6
    before = _rss_mb()
    start = time.perf_counter()
    writer.__exit__(None, None, None)
    commit = time.perf_counter() - start
    shards = sorted((folder / "s.h5.shards").iterdir())
    return {"journal_ms": 1e3 * journal, "journal_MB": journal_mb, "commit_s": commit,
            "shards": len(shards), "shard_MB": sum(p.stat().st_size for p in shards) / 1e6,
            "rss_before_MB": before, "rss_after_MB": _rss_mb()}


def child_index(folder: Path, runs: int) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_store import grow

    from granchain import store
    from granchain.config import build_config

    raw = {"name": "bench", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g"]}}
    base = build_config(raw).scenes[0]
    path = folder / "s.h5"
    grow(path, runs, min(runs, 1000), json.dumps(raw, sort_keys=True), base)
    writer = store.StoreWriter(path)
    writer.__enter__()
    written = []  # the file's writing alone, without the reading of the catalog before it
    write_index = store._write_index

    def timed(*args, **kwargs):
        start = time.perf_counter()
        write_index(*args, **kwargs)
        written.append(time.perf_counter() - start)

    store._write_index = timed
    before = _rss_mb()
    start = time.perf_counter()
    writer._rewrite_index()
    return {"index_s": time.perf_counter() - start, "write_s": written[0],
            "index_MB": path.stat().st_size / 1e6, "rss_before_MB": before,
            "rss_after_MB": _rss_mb()}


def _in_child(phase: str, runs: int, code: str | None = None) -> dict:
    """One phase in its own process, with the granchain of ``code`` (a checkout) or this."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([code, str(Path(code) / "cli")])
    out = subprocess.run([sys.executable, __file__, "--child", phase, "--runs", str(runs)],
                         capture_output=True, text=True, check=True, env=env)
    return json.loads(out.stdout)


def _summary(label: str, sweeps: list[dict], indexes: list[dict], runs: int,
             index_runs: int) -> None:
    def med(rows, key):
        return statistics.median(r[key] for r in rows)

    print(f"{label}:")
    if sweeps:
        print(f"  journal: {med(sweeps, 'journal_ms'):.1f} ms per run "
              f"({med(sweeps, 'journal_MB') / runs:.2f} MB a run)")
        print(f"  commit of {runs} runs: {med(sweeps, 'commit_s'):.2f} s, "
              f"{med(sweeps, 'shard_MB'):.0f} MB in {med(sweeps, 'shards'):.0f} shard(s); "
              f"peak RSS {med(sweeps, 'rss_before_MB'):.0f} MB before it, "
              f"{med(sweeps, 'rss_after_MB'):.0f} MB after")
    if indexes:
        print(f"  index of {index_runs} runs: {med(indexes, 'index_s'):.2f} s (its write "
              f"{med(indexes, 'write_s'):.2f} s), {med(indexes, 'index_MB'):.1f} MB; peak "
              f"RSS {med(indexes, 'rss_before_MB'):.0f} MB before it, "
              f"{med(indexes, 'rss_after_MB'):.0f} MB after")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=100,
                        help="heavy runs journaled (0: skip the journal and commit)")
    parser.add_argument("--index-runs", type=int, default=10_000,
                        help="runs of the indexed store (0: skip the index)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--baseline", default=None, metavar="DIR",
                        help="a checkout of other code to time alternately with this one")
    args = parser.parse_args()
    if args.child:
        with tempfile.TemporaryDirectory(prefix="bench-writes-") as tmp:
            fn = child_sweep if args.child == "sweep" else child_index
            print(json.dumps(fn(Path(tmp), args.runs)))
        return
    codes = {"this code": None} | ({f"baseline {args.baseline}": args.baseline}
                                   if args.baseline else {})
    sweeps: dict[str, list[dict]] = {label: [] for label in codes}
    indexes: dict[str, list[dict]] = {label: [] for label in codes}
    for _ in range(args.repeat):
        for label, code in codes.items():
            if args.runs:
                sweeps[label].append(_in_child("sweep", args.runs, code))
                print(label, json.dumps(sweeps[label][-1]), file=sys.stderr, flush=True)
            if args.index_runs:
                indexes[label].append(_in_child("index", args.index_runs, code))
                print(label, json.dumps(indexes[label][-1]), file=sys.stderr, flush=True)
    for label in codes:
        _summary(label, sweeps[label], indexes[label], args.runs, args.index_runs)
    print(f"(medians of {args.repeat} repeats, each phase in its own process)")


if __name__ == "__main__":
    main()
