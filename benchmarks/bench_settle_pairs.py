"""The settle's and the guides' set-up CPU time, this tree against another, in alternating
pairs of fresh processes (a shared, busy machine: CPU time, not wall time), with a digest of
the settled states and guide geometry so that a change claimed bit-identical shows it.

    mkdir DIR && git archive 530f7c5 | tar -x -C DIR
    .venv/bin/python benchmarks/bench_settle_pairs.py --baseline DIR [--pairs 2] [--calls 7]

Each process imports granchain from its tree, settles each scene once (compile, warm-up),
then ``--calls`` times with the settle cache cleared, and prints the smallest CPU time per
scene: the paper's curved chain at Δ = 11.4, 24.1 and 40.5 mm (dem-fe, 28.2 g: a Sobol'
row settles once for each new offset, radius or modulus), and its 3-D holder with two
tubes a side at 40.5 mm (dem3d-fe); and the guides' build (``models.dem._guides``:
geometry, FE frame, eigen-solves, its cache cleared), summed over the first ten distinct
guide keys of the Sobol' design at N = 8. The trees alternate within each pair and the order
flips from pair to pair; the median ratio per scene closes the output.
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("dem-fe 11.4 mm", "dem-fe 24.1 mm", "dem-fe 40.5 mm", "dem3d-fe 40.5 mm",
          "guides, 10 Sobol' rows")


def child(tree: str, calls: int) -> None:
    """Print, per scene, the smallest settle CPU time (s) and the settled state's digest."""
    sys.path.insert(0, tree)
    import numpy as np

    from granchain.models import dem, dem3d_setup, settle
    from tests.scenes import make_scene

    def digest(state) -> str:
        h = hashlib.sha256()
        for a in state:
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]

    def planar(offset: float):
        scene = make_scene({"solver.t_end": "3 ms"}, mass=28.2e-3, offset=offset)

        def once():
            s = dem.setup(scene, "dem-fe")
            x = dem.initial_state(s)
            start = time.process_time()
            settle.settle(scene, s, x)
            return time.process_time() - start, x
        return once

    def holder(offset: float):
        scene = make_scene({"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
                            "solver.t_end": "3 ms"}, mass=28.2e-3, offset=offset)

        def once():
            s = dem3d_setup.holder_setup(scene)
            x = dem3d_setup.placed_state(scene, s)
            start = time.process_time()
            dem3d_setup.settle(scene, s, x)
            return time.process_time() - start, x
        return once

    def guides():
        from granchain.config import load_config
        from granchain.models.base import select_level

        config = load_config(Path(tree) / "configs" / "paper_sobol.yaml",
                             ["sensitivity.samples=8"])
        keys = {}
        for scene in config.scenes:
            if select_level(scene) == "dem-fe":
                keys.setdefault((scene.offset, scene.beads, scene.guides), scene)
        rows = list(keys)[:10]

        def once():
            seconds, built = 0.0, []
            for key in rows:
                dem._guides.cache_clear()
                start = time.process_time()
                geometry = dem._guides(*key)[0]
                seconds += time.process_time() - start
                built += [geometry.beads] + [a for pair in geometry.guides for a in pair]
            return seconds, built
        return once

    for name, once in zip(SCENES, (planar(11.4e-3), planar(24.1e-3), planar(40.5e-3),
                                   holder(40.5e-3), guides()), strict=True):
        settle.settle_cache_clear()
        once()
        best, state = np.inf, None
        for _ in range(calls):
            settle.settle_cache_clear()
            seconds, state = once()
            best = min(best, seconds)
        print(f"{name}\t{best:.6f}\t{digest(state)}")


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="a tree (git archive) to time against")
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--calls", type=int, default=7)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.calls)
        return
    trees = {"this": str(ROOT), "baseline": str(Path(args.baseline).resolve())}
    print(f"load before: {_load()}")
    ratios: dict[str, list[float]] = {name: [] for name in SCENES}
    for pair in range(args.pairs):
        order = ("baseline", "this") if pair % 2 == 0 else ("this", "baseline")
        times: dict[str, dict[str, float]] = {}
        for which in order:
            out = subprocess.run(
                [sys.executable, __file__, "--baseline", args.baseline, "--calls",
                 str(args.calls), "--child", trees[which]],
                check=True, capture_output=True, text=True, cwd=trees[which]).stdout
            times[which] = {}
            for line in out.strip().splitlines():
                name, seconds, state = line.split("\t")
                times[which][name] = float(seconds)
                print(f"pair {pair + 1} {which:8s} {name:18s} {1e3 * float(seconds):8.1f} ms"
                      f"  state {state}")
        for name in SCENES:
            ratios[name].append(times["this"][name] / times["baseline"][name])
    for name, r in ratios.items():
        print(f"{name:18s} this / baseline, median of {len(r)}: {statistics.median(r):.3f}"
              f" ({min(r):.3f}-{max(r):.3f})")
    print(f"load after: {_load()}")


if __name__ == "__main__":
    main()
