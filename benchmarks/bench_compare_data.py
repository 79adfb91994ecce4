"""``granchain compare STORE DATA.csv`` at 10^3, 10^4 and 10^5 measured rows (issue 22
item 6; docs/performance.md, "Issue 22 item 6").

The store: the paper's straight chain (chain1d) at four striker masses, four runs. The data:
``n`` rows of peak force, impulse and transmitted energy on those four scenes (a long
campaign: few scenes, many repeats), values spread by up to 1 %. Each size is one
``granchain compare`` in its own process (wall time and peak RSS, as benchmarks/
bench_store.py measures a command), then, in this process, where the largest size's time
goes: loading the data, matching and recomputing, the two tables and the figures.

    .venv/bin/python benchmarks/bench_compare_data.py [--sizes 1000,10000,100000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.config import build_config  # noqa: E402
from granchain.executors import SerialExecutor  # noqa: E402
from granchain.sweep import run_sweep  # noqa: E402

MASSES_G = (14.1, 28.2, 56.5, 678.0)
QUANTITIES = (("peak_force", "N", 234.0), ("impulse", "N s", 0.0155), ("energy", "J", 1e-3))
HEADER = "quantity,offset_mm,striker_mass_g,value,std,unit,source\n"
GRANCHAIN = str(Path(sys.executable).parent / "granchain")
# Runs the command as its own child and prints its peak RSS (kB) and CPU time (user +
# system, s): as benchmarks/bench_store.py's helper, with the CPU time, which a loaded
# machine does not inflate as it does the wall time.
USAGE = """
import os, subprocess, sys
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
print(usage.ru_maxrss, usage.ru_utime + usage.ru_stime, os.waitstatus_to_exitcode(status))
"""


def _child(args: list[str], timeout: float) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MB) of one CLI call in its own process."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", USAGE, GRANCHAIN, *args], capture_output=True,
                         text=True, timeout=timeout, check=True)
    wall = time.perf_counter() - start
    rss, cpu, status = out.stdout.split()
    if status != "0":
        raise SystemExit(f"granchain {' '.join(args)}: exit {status}")
    return wall, float(cpu), int(rss) / 1024


def make_store(path: Path) -> None:
    raw = {"name": "bench-data", "offsets": ["0 mm"],
           "striker": {"masses": [f"{m} g" for m in MASSES_G]}, "solver": {"model": "chain1d"}}
    run_sweep(build_config(raw), path, SerialExecutor())


def make_data(path: Path, n: int) -> None:
    lines = []
    for i in range(n):
        q, unit, v = QUANTITIES[i % 3]
        value = v * (1 + 0.01 * ((i * 7919) % 1000) / 1000)
        lines.append(f"{q},0,{MASSES_G[i % 4]},{value!r},{v * 0.05!r},{unit},r{i}\n")
    path.write_text(HEADER + "".join(lines))


def stages(store: Path, data: Path, out: Path) -> dict[str, float]:
    """Seconds of each part of compare_with_data, in this process (imports done first)."""
    from granchain.store import Store
    from granchain.validation import compare as c
    from granchain.validation.data import load_data

    out.mkdir(parents=True, exist_ok=True)
    c.write_figures([], out, "")  # matplotlib imported before the clock starts
    times = {}
    start = time.perf_counter()
    loaded = load_data(data)
    times["load"] = time.perf_counter() - start
    start = time.perf_counter()
    with Store(store) as s:
        rows = c.compare_rows(loaded, c.stored_candidates(s.run_attrs()), c.store_reader(s))
    times["match + model values"] = time.perf_counter() - start
    start = time.perf_counter()
    c.write_csv(rows, loaded, out / c.TABLE_CSV)
    c.write_markdown(rows, loaded, out / c.TABLE_MD, "bench")
    c.table_lines(rows)
    times["tables"] = time.perf_counter() - start
    start = time.perf_counter()
    c.write_figures(rows, out, "bench")
    times["figures"] = time.perf_counter() - start
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--timeout", type=float, default=600.0)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        store = folder / "bench.h5"
        make_store(store)
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print("| rows | data file | `granchain compare` wall | CPU | CPU per row | peak RSS |")
        print("|---:|---:|---:|---:|---:|---:|")
        for n in sizes:
            data = folder / f"d{n}.csv"
            make_data(data, n)
            wall, cpu, rss = _child(["compare", str(store), str(data), "-o",
                                     str(folder / f"o{n}")], args.timeout)
            print(f"| {n:,} | {data.stat().st_size / 1e6:.2g} MB | {wall:.1f} s | {cpu:.1f} s "
                  f"| {cpu / n * 1e6:.0f} µs | {rss:.0f} MB |", flush=True)
        n = sizes[-1]
        parts = stages(store, folder / f"d{n}.csv", folder / "stages")
        print(f"\nin-process, {n:,} rows: " + ", ".join(f"{k} {v:.2f} s"
                                                     for k, v in parts.items()))


if __name__ == "__main__":
    main()
