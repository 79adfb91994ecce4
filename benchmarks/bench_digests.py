"""What checking the digests costs a reader (issue 22 item 4): the catalog of an N-run store
(what show, report and compare read first: every run's record and /summary row) read with
the checks, and with them switched off, alternately, in one process, so both see the same
machine load.

    .venv/bin/python benchmarks/bench_digests.py [--runs 10000] [--repeats 4]

The store is grown as benchmarks/bench_store.py grows it (synthetic chain1d-like runs).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_store import grow  # noqa: E402

from granchain import store as store_mod  # noqa: E402
from granchain.config import build_config  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10000)
    parser.add_argument("--repeats", type=int, default=4)
    args = parser.parse_args()
    record_problem, row_digests = store_mod._record_problem, store_mod.row_digests

    def checks(on: bool) -> None:
        store_mod._record_problem = record_problem if on else (lambda *a: "")
        store_mod.row_digests = row_digests if on else (
            lambda table: [d.decode() for d in table["digest"]])

    times: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory(prefix="bench-digests-") as tmp:
        path = Path(tmp) / "s.h5"
        raw = {"name": "bench", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g"]}}
        grow(path, args.runs, min(args.runs, 1000), json.dumps(raw, sort_keys=True),
             build_config(raw).scenes[0])
        for i in range(args.repeats):
            for on in (True, False) if i % 2 == 0 else (False, True):
                checks(on)
                start = time.perf_counter()
                cat = store_mod._read_catalog(path.resolve(), path)
                times[on].append(time.perf_counter() - start)
                assert len(cat.entries) == args.runs and not cat.problems
        checks(True)
    best = {on: min(t) for on, t in times.items()}
    print(f"{args.runs} runs: the catalog read with the checks {best[True]:.2f} s, without "
          f"{best[False]:.2f} s (best of {args.repeats}); the checks cost "
          f"{(best[True] - best[False]) / args.runs * 1e6:.1f} us a run")


if __name__ == "__main__":
    main()
