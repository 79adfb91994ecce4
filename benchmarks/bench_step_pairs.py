"""The kernel's CPU time per step of each level, this tree against another, timed in
alternating pairs of fresh processes (a shared, busy machine: CPU time, not wall time).

    mkdir DIR && git archive ba3f7a9 | tar -x -C DIR
    .venv/bin/python benchmarks/bench_step_pairs.py --baseline DIR \\
        [--levels chain1d,dem2d,dem-fe] [--integrator verlet] [--pairs 3] [--calls 9] \\
        [--set KEY=VALUE ...]

Each process imports granchain from its tree (which keeps its compiled kernels in its own
granchain/core/__pycache__/kernels-<source hash>, so the trees never share a numba cache),
runs a paper scene once to compile and settle, then ``--calls`` times, and prints the
smallest kernel CPU time per step (the level's own kernel timer, read as
``time.process_time``). The scenes: chain1d the paper's straight chain (Delta = 0, 28.2 g,
t_end auto), dem2d and dem-fe the paper's Delta = 40.5 mm with the 28.2 g striker, t_end
5 ms; ``--set`` changes or adds a config value on both trees (a longer t_end, say),
``--this-set`` on this tree's only (``--baseline .`` then times one tree with and without
it: solver.state_sample_rate=100kHz, say). The two
trees alternate within each pair and the order flips from pair to pair (a drifting load
falls on both); the median ratio per level closes the output, with the load average before
and after.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEVELS = ("chain1d", "dem2d", "dem-fe")


def child(tree: str, level: str, integrator: str, calls: int,
          settings: list[str]) -> tuple[str, float]:
    """(the granchain package imported, the smallest kernel CPU time per step in s)."""
    sys.path.insert(0, tree)
    import granchain
    from tests.scenes import make_scene

    time.perf_counter = time.process_time  # every level's kernel timer, in CPU time
    overrides = {"solver.integrator": integrator}
    given = dict(item.split("=", 1) for item in settings)
    if level == "chain1d":
        import granchain.models.chain1d as module

        scene = make_scene(overrides | given, mass=28.2e-3, offset=0.0, name="bench")

        def run():
            return module.simulate(scene)
    else:
        import granchain.models.dem as module

        scene = make_scene(overrides | {"solver.t_end": "5 ms"} | given, mass=28.2e-3,
                           offset=40.5e-3, name="bench")

        def run():
            return module.simulate(scene, level)
    run()  # compile, settle, caches
    return granchain.__file__, min(r.wall_time / r.n_steps for r in (run() for _ in range(calls)))


def _load() -> str:
    return "/".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="the other tree's root")
    parser.add_argument("--levels", default=",".join(LEVELS),
                        help=f"comma-separated, of {', '.join(LEVELS)}")
    parser.add_argument("--integrator", default="verlet", help="solver.integrator")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--calls", type=int, default=9)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a config value on both trees' scenes (solver.t_end=20ms, say)")
    parser.add_argument("--this-set", action="append", default=[], metavar="KEY=VALUE",
                        help="a config value on this tree's scenes only")
    parser.add_argument("--child", nargs=2, metavar=("TREE", "LEVEL"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        package, per_step = child(args.child[0], args.child[1], args.integrator, args.calls,
                                  args.set)
        print(package, per_step)
        return
    levels = [lv for lv in args.levels.split(",") if lv]
    unknown = sorted(set(levels) - set(LEVELS))
    if unknown:
        parser.error(f"--levels: expected some of {', '.join(LEVELS)}, got {unknown}")
    trees = {"baseline": str(Path(args.baseline).resolve()), "this": str(ROOT)}
    print(f"load average (1/5/15 min) before: {_load()}")
    ratios: dict[str, list[float]] = {}
    for level in levels:
        for pair in range(args.pairs):
            got = {}
            order = ("baseline", "this") if pair % 2 == 0 else ("this", "baseline")
            for name in order:
                given = args.set + (args.this_set if name == "this" else [])
                out = subprocess.run(
                    [sys.executable, __file__, "--child", trees[name], level,
                     "--baseline", args.baseline, "--integrator", args.integrator,
                     "--calls", str(args.calls), *(f"--set={v}" for v in given)],
                    capture_output=True, text=True, check=True)
                package, value = out.stdout.split()[-2:]
                if not package.startswith(trees[name]):
                    raise RuntimeError(f"{name}: imported {package}, not {trees[name]}'s")
                got[name] = float(value)
            ratios.setdefault(level, []).append(got["this"] / got["baseline"])
            what = ", ".join([args.integrator, *args.set, *(f"this: {v}" for v in args.this_set)])
            print(f"{level} ({what}), pair {pair + 1} ({' first, '.join(order)} "
                  f"second): baseline {got['baseline'] * 1e6:.4f} us/step, this "
                  f"{got['this'] * 1e6:.4f} us/step, ratio {ratios[level][-1]:.3f}",
                  flush=True)
    print(f"load average (1/5/15 min) after: {_load()}")
    for level, r in ratios.items():
        each = ", ".join(f"{v:.3f}" for v in r)
        what = ", ".join([args.integrator, *args.set, *(f"this: {v}" for v in args.this_set)])
        print(f"{level} ({what}): median ratio this / baseline "
              f"{statistics.median(r):.3f} over {len(r)} pairs ({each})")


if __name__ == "__main__":
    main()
