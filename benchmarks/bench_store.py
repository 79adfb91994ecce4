"""The store at scale (``make bench-store``): what a commit costs, and what reading costs, at
10^2, 10^4 and 10^5 synthetic runs.

Each store is grown to N runs of a few kB (a 200-sample chain1d-like history, the attributes
a sweep stores), then measured:

- *commit*: a writer opened on the N-run store journals 10 more runs and commits them
  (``StoreWriter.commit``, an ordinary commit, not a writer's closing one): its wall time and
  the bytes of the files it creates or changes (files listed with sizes and mtimes before
  and after);
- *open writer*: the time to open a StoreWriter on the store (what a resumed sweep pays);
- *close*: the writer's closing commit (the index rewritten: links, summary, records);
- ``granchain show``, ``granchain report`` (summary.csv, figures, report.md) and
  ``granchain store check``: wall time and peak memory (max RSS of the child process).

The first runs are written through ``StoreWriter.write`` (journal then shard, as a sweep
does); to reach 10^5 runs in minutes, further runs are added as shards of 1000 copies of
those runs' groups (the same bytes per run), then indexed by one writer's closing commit.

    .venv/bin/python benchmarks/bench_store.py [--sizes 100,10000,100000] [--timeout 300]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from granchain import quantities  # noqa: E402
from granchain.config import build_config  # noqa: E402
from granchain.keys import replace_path  # noqa: E402
from granchain.models.base import RunResult  # noqa: E402
from granchain.quantities import AnalysisInputs  # noqa: E402
from granchain.store import (  # noqa: E402
    StoreWriter,
    _group_attrs,
    _shard_name,
    _write_shard,
    run_digest,
    shards_dir,
)
from granchain.sweep import scene_meta  # noqa: E402

GRANCHAIN = str(Path(sys.executable).parent / "granchain")
SAMPLES = 200  # per history: 3 histories of 200 float64, ~5 kB per run before gzip
BATCH = 1000  # runs per shard when growing a store past the written runs
COMMIT_RUNS = 10


def _scene_and_result(config_json: str, base_scene, i: int) -> tuple[str, dict, RunResult]:
    """A distinct run: the base scene with its own striker mass (so its own run id)."""
    scene = replace_path(base_scene, "striker.mass", 10e-3 + i * 1e-6)
    t = np.arange(SAMPLES) * 1e-6
    force = 300.0 * np.sin(np.pi * np.clip(t / 1e-4, 0, 1)) * (1 + i * 1e-6)
    histories = {"t": t, "sensor_force": force, "energy_error": 1e-9 * np.sin(t)}
    result = RunResult(run_id=scene.run_id, model="chain1d", status="ok", dt=1e-7,
                       n_steps=10 * SAMPLES, wall_time=0.01, histories=histories,
                       units={"t": "s", "sensor_force": "N", "energy_error": "J"},
                       time_bases={"sensor_force": "t", "energy_error": "t"})
    result.derived = quantities.derive(histories, AnalysisInputs.of_scene(scene), "chain1d")
    return scene.to_json(), scene_meta(scene), result


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


def _written(before: dict, after: dict) -> int:
    """Bytes of the files created or changed between two listings."""
    return sum(size for name, (size, mtime) in after.items()
               if before.get(name) != (size, mtime))


# Runs the command as its own child and prints that child's peak RSS: a process forked from
# this driver would start with the driver's RSS as its maximum (Linux keeps ru_maxrss over
# fork and exec), so the driver only ever forks this small helper.
PEAK_RSS = """
import os, subprocess, sys
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
print(usage.ru_maxrss, os.waitstatus_to_exitcode(status))
"""


def _child(args: list[str], timeout: float) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one CLI call in its own process; NaN past ``timeout``."""
    start = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-c", PEAK_RSS, GRANCHAIN, *args],
                             capture_output=True, text=True, timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return float("nan"), float("nan")
    wall = time.perf_counter() - start
    return wall, int(out.stdout.split()[0]) / 1024


def grow(path: Path, n: int, written: int, config_json: str, base) -> None:
    """A store of ``n`` runs: ``written`` through the writer, the rest as copied shards."""
    with StoreWriter(path, commit_interval=1e9) as w:
        for i in range(min(n, written)):
            scene_json, meta, result = _scene_and_result(config_json, base, i)
            w.write(result, scene_json, config_json, meta)
    if n <= written:
        return
    import h5py

    d = shards_dir(path)
    (template,) = d.iterdir()
    with h5py.File(template, "r") as f:
        names = sorted(f["runs"])
        attrs = {rid: _group_attrs(f["runs"][rid]) for rid in names}
    seq = 1
    for start in range(written, n, BATCH):
        items = []
        for i in range(start, min(n, start + BATCH)):
            src = names[i % len(names)]
            rid = f"{i:016x}"  # a distinct name for a copy of the same bytes
            a = attrs[src] | {"striker_mass_kg": 10e-3 + i * 1e-6}
            a["digest"] = run_digest(rid, a)  # its own id and mass: its own digest
            items.append((rid, template, f"runs/{src}", a))
        shard = d / _shard_name(seq)
        _write_shard(shard, items)
        with h5py.File(shard, "r+") as f:  # each copy's attributes as its record says
            for rid, _, _, a in items:
                f["runs"][rid].attrs["striker_mass_kg"] = a["striker_mass_kg"]
                f["runs"][rid].attrs["digest"] = a["digest"]
        seq += 1
    with StoreWriter(path) as w:  # indexes the new shards on closing
        w.commit(force=True, final=True)


def measure(n: int, folder: Path, timeout: float, report_max: int) -> dict:
    raw = {"name": "bench", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g"]}}
    cfg = build_config(raw)
    base = cfg.scenes[0]
    config_json = json.dumps(raw, sort_keys=True)
    path = folder / f"s{n}.h5"
    start = time.perf_counter()
    grow(path, n, min(n, 1000), config_json, base)
    row: dict = {"runs": n, "grow_s": time.perf_counter() - start}
    start = time.perf_counter()
    writer = StoreWriter(path, commit_interval=1e9)
    writer.__enter__()
    row["open_writer_s"] = time.perf_counter() - start
    for i in range(COMMIT_RUNS):
        scene_json, meta, result = _scene_and_result(config_json, base, 10 ** 7 + n + i)
        writer.write(result, scene_json, config_json, meta)
    before = _files(folder)
    start = time.perf_counter()
    writer.commit(force=True)
    row["commit_s"] = time.perf_counter() - start
    after = _files(folder)
    row["commit_bytes"] = _written(before, after)
    row["commit_files"] = sum(1 for k, v in after.items() if before.get(k) != v)
    start = time.perf_counter()
    writer.__exit__(None, None, None)
    row["close_s"] = time.perf_counter() - start
    row["store_MB"] = sum(s for s, _ in _files(folder).values()) / 1e6
    row["show"] = _child(["show", str(path)], timeout)
    row["check"] = _child(["store", "check", str(path), "--no-errors"], timeout)
    # the report draws every run's curve (matplotlib): minutes past 10^4 runs
    row["report"] = _child(["report", str(path), "-o", str(folder / f"r{n}")], timeout) \
        if n <= report_max else (float("nan"), float("nan"))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="100,10000,100000")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--report-max", type=int, default=10000,
                        help="largest store to run `granchain report` on")
    args = parser.parse_args()
    lines = ["| runs | store MB | open writer s | commit of 10 runs: s | bytes | files | "
             "closing commit s | show s / MB | report s / MB | store check s / MB |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory(prefix="bench-store-") as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            folder = Path(tmp) / str(n)
            folder.mkdir()
            r = measure(n, folder, args.timeout, args.report_max)
            cell = " | ".join(f"{w:.2f} / {m:.0f}" for w, m in (r["show"], r["report"],
                                                                 r["check"]))
            lines.append(f"| {n} | {r['store_MB']:.1f} | {r['open_writer_s']:.3f} | "
                         f"{r['commit_s']:.3f} | {r['commit_bytes']} | {r['commit_files']} | "
                         f"{r['close_s']:.2f} | {cell} |")
            print(lines[-1], f"(grown in {r['grow_s']:.0f} s)", file=sys.stderr, flush=True)
    print("\n".join(lines))
    print(f"\nmax RSS of this driver: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
