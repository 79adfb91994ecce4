"""The dem levels' step time with and without force probes, and against the code before them
(issue 23 item 8: the kernels sample the probes' contacts at every fast sample).

    git archive ba3f7a9 | tar -x -C OLD   # the code before the probes
    .venv/bin/python benchmarks/bench_probes.py --baseline OLD [--pairs 3] [--calls 15]

Each measurement is a child process (the two trees cannot share one): the paper's curved
scene (Δ = 40.5 mm, 21 beads, 28.2 g striker, t_end 5 ms) on dem-fe and dem2d (rigid
guides), the Verlet kernel's CPU time (``time.process_time`` around the kernel call alone,
its settle and setup left out) per step, the smallest of ``--calls`` calls after one that
compiles. Old and new alternate, ``--pairs`` times; then the new tree with three probes
(``sensors: [wall, {contact: 10}, {bead: 5}]``). Prints µs/step and the new / old ratio.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import sys, time
sys.path.insert(0, {root!r})
from tests.scenes import make_scene
from granchain.models import dem
level, calls, probes = {level!r}, {calls}, {probes!r}
over = {{"solver.t_end": "5 ms", "guides.rigid": level == "dem2d"}}
if probes:
    over["sensors"] = ["wall", {{"contact": 10}}, {{"bead": 5}}]
sc = make_scene(over, mass=28.2e-3, offset=40.5e-3, name="bench")
kernel, load = dem.integrate_dem2d, dem.load_kernel
spent = []
def timed(*args):
    start = time.process_time()
    out = kernel(*args)
    spent.append((time.process_time() - start) / max(out[1], 1))
    return out
dem.integrate_dem2d = timed
dem.load_kernel = lambda f, *args: load(kernel, *args)
for _ in range(calls + 1):
    dem.simulate(sc, level)
print(min(spent[1:]) * 1e6)
"""


def measure(tree: Path, level: str, calls: int, probes: bool) -> float:
    code = CHILD.format(root=str(tree), level=level, calls=calls, probes=probes)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.split()[-1])


def _listed(values: list[float]) -> str:
    return ", ".join(f"{v:.3f}" for v in values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="the code before, a tree")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--calls", type=int, default=15)
    ap.add_argument("--levels", nargs="+", default=["dem-fe", "dem2d"])
    args = ap.parse_args()
    old_tree = args.baseline.resolve()
    for level in args.levels:
        old, new = [], []
        for _ in range(args.pairs):
            old.append(measure(old_tree, level, args.calls, False))
            new.append(measure(ROOT, level, args.calls, False))
        probed = measure(ROOT, level, args.calls, True)
        ratios = [n / o for o, n in zip(old, new, strict=True)]
        print(f"{level}: old {_listed(old)} µs/step; new, no probes {_listed(new)}; "
              f"new / old {_listed(ratios)} (median {sorted(ratios)[len(ratios) // 2]:.3f}); "
              f"new, three probes {probed:.3f} ({probed / min(new):.3f} x the best without)")


if __name__ == "__main__":
    main()
