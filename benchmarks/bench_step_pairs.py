"""The kernel's CPU time per step of dem2d and dem-fe, this tree against another, timed in
alternating pairs of fresh processes (a shared, busy machine: CPU time, not wall time).

    git archive e2f98d4 | tar -x -C DIR
    .venv/bin/python benchmarks/bench_step_pairs.py --baseline DIR [--pairs 3] [--calls 9]

Each process runs the paper scene (Delta = 40.5 mm, 28.2 g, t_end 5 ms) once to compile and
settle, then ``--calls`` times, and prints the smallest kernel CPU time per step (the
level's own kernel timer, read as ``time.process_time``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(tree: str, level: str, calls: int) -> float:
    sys.path.insert(0, tree)
    import granchain.models.dem as dem_module
    from tests.scenes import make_scene

    dem_module.time.perf_counter = time.process_time  # the kernel timer, in CPU time
    scene = make_scene({"solver.t_end": "5 ms"}, mass=28.2e-3, offset=40.5e-3, name="bench")
    dem_module.simulate(scene, level)  # compile, settle, caches
    return min(r.wall_time / r.n_steps
               for r in (dem_module.simulate(scene, level) for _ in range(calls)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="the other tree's root")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--calls", type=int, default=9)
    parser.add_argument("--child", nargs=2, metavar=("TREE", "LEVEL"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(child(args.child[0], args.child[1], args.calls))
        return
    for level in ("dem2d", "dem-fe"):
        for _ in range(args.pairs):
            got = {}
            for name, tree in (("baseline", args.baseline), ("this", str(ROOT))):
                out = subprocess.run([sys.executable, __file__, "--child", tree, level,
                                      "--baseline", args.baseline, "--calls", str(args.calls)],
                                     capture_output=True, text=True, check=True)
                got[name] = float(out.stdout.split()[-1])
            print(f"{level}: baseline {got['baseline'] * 1e6:.3f} us/step, this "
                  f"{got['this'] * 1e6:.3f} us/step, ratio {got['this'] / got['baseline']:.3f}")


if __name__ == "__main__":
    main()
