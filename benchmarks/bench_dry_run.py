"""The dry run of large matrices: wall time and peak memory (issue 22 item 2).

    .venv/bin/python benchmarks/bench_dry_run.py [POINTS ...]   # default 1e4 1e5 1e6

Each matrix is the reduced chain of tests/test_study_refusals.py (straight, chain1d) with
an axis of drop heights x an axis of bead counts (POINTS = 100 x POINTS/100, 1000 x 1000 at
10^6), ``solver.max_output_size:
10 TB`` so that no size refusal ends it early. ``granchain sweep CONFIG --dry-run`` runs in
a fresh child each time (tests/helpers_child.py), timed from its start (imports
included); its peak resident memory is the child's VmHWM (/proc/self/status). A matrix of
at most study.FULL_CHECK_POINTS points is built and checked in full; a larger one only at
its axes' extremes (docs/config.md, section 5). Prints a markdown table for docs/performance.md.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import yaml

from tests.helpers_child import run_measured


def config(points: int) -> dict:
    n = 1000 if points >= 10**6 else 100  # drop heights; bead counts: points / n
    m = points // n
    assert n * m == points, f"{points} is not a multiple of {n}"
    return {"name": f"dry{points}", "offsets": ["0 mm"], "striker": {"masses": ["56.5 g"]},
            "beads": {"count": 5},
            "solver": {"max_output_size": "10 TB"},
            "analysis": {"window": "0.4 ms", "arrival_at": "0.1 ms"},
            "matrix": {"striker.drop_height": {"linspace": ["10 mm", "100 mm", n]},
                       "beads.count": {"linspace": [5, 4 + m, m]}}}


def dry_run(points: int, folder: Path) -> tuple[float, float, list[str]]:
    """(seconds, peak MB, output lines) of the dry run of a matrix of ``points``."""
    path = folder / f"dry{points}.yaml"
    path.write_text(yaml.safe_dump(config(points), sort_keys=False))
    code, lines, seconds, peak = run_measured("sweep", str(path), "--dry-run", "-j", "2",
                                              "-o", str(folder / "dry.h5"), timeout=None)
    assert code == 0, lines
    return seconds, peak, lines


def main(argv: list[str]) -> None:
    sizes = [int(float(a)) for a in argv] or [10**4, 10**5, 10**6]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for points in sizes:
            seconds, mb, lines = dry_run(points, Path(tmp))
            how = "in full" if "planned, a study of more than" not in lines[0] else \
                "at the axes' extremes"
            rows.append(f"| {points:,} | {how} | {seconds:.1f} s | {mb:.0f} MB |")
            print(f"{points:,} points:", *lines, sep="\n  ", file=sys.stderr)
    print("| points | checked | wall time | peak memory |\n|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(sys.argv[1:])
