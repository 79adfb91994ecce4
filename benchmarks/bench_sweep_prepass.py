"""What the sweep of a study past study.FULL_CHECK_POINTS does before it runs any: build and
check every scene (sweep.validate, config.StudyScenes), plan, build the first batch
(issue 22 item 2). Runs nothing.

    .venv/bin/python benchmarks/bench_sweep_prepass.py POINTS    # e.g. 1e5

The matrix of benchmarks/bench_dry_run.py, its store limit raised to 100 TB (at 10 TB the
check of every run refuses it: 12.6 TB at 10^5 points). Prints the seconds of each step and
the process's peak memory (VmHWM).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).parent))
from bench_dry_run import config  # noqa: E402

from granchain.config import load_config  # noqa: E402
from granchain.sweep import Todo, plan, run_ids, validate  # noqa: E402


def main(points: int) -> None:
    raw = config(points)
    raw["solver"]["max_output_size"] = "100 TB"
    path = Path(tempfile.mkdtemp()) / f"pre{points}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    start = time.perf_counter()
    cfg = load_config(path)
    loaded = time.perf_counter()
    validate(cfg)
    validated = time.perf_counter()
    todo = plan(cfg, {}, False)
    planned = time.perf_counter()
    assert isinstance(todo, Todo)
    first = next(todo.batches())
    batch = time.perf_counter()
    peak = next(line.split()[1] for line in open("/proc/self/status")
                if line.startswith("VmHWM:"))
    print(f"{points:,} points: load {loaded - start:.1f} s, every scene built and checked "
          f"{validated - loaded:.1f} s, plan {planned - validated:.1f} s, the first batch of "
          f"{len(first):,} {batch - planned:.1f} s; {len(todo):,} to do, "
          f"{len(set(run_ids(cfg))):,} distinct; peak {int(peak) / 1024:.0f} MB")


if __name__ == "__main__":
    main(int(float(sys.argv[1])))
