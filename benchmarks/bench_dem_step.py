"""dem-fe's Verlet step before and after a change to the 2-D kernel (issue 24 item 5).

Runs the kernel of an older commit (its granchain/core, extracted with ``git archive`` as in
bench_law_step.py) and today's on the paper's curved chain (40.5 mm, 113 g, settled), in
alternating CPU-time pairs in one process, after checking that both give bit-identical
samples; prints each pair and the median ratio new / old. The same source run from both
places (74e8b70's dem2d.py put in today's tree) reads 1.015: the benchmark's own bias.

    .venv/bin/python benchmarks/bench_dem_step.py [commit] [pairs]
"""

from __future__ import annotations

import copy
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_law_step import old_core  # noqa: E402
from granchain.config import apply_overrides, build_config  # noqa: E402
from granchain.core import dem2d as new_kernel  # noqa: E402
from granchain.core.structs import Dem2dVerletRun, dem2d_histories  # noqa: E402
from granchain.models import dem, settle  # noqa: E402

STEPS = 20_000


def main(commit: str = "74e8b70", pairs: int = 11) -> None:
    scene = build_config(apply_overrides({"offsets": [0.0405]},
                                         ["striker.masses=[113 g]"])).scenes[0]
    s = dem.setup(scene, "dem-fe")
    start = dem.initial_state(s)
    settle.settle(scene, s, start)
    start.striker[:] = (start.pos[0, 1] + scene.beads.radius, -scene.striker.impact_velocity)
    dt = dem.stable_dt(scene, s)
    with tempfile.TemporaryDirectory() as tmp:
        old_core(commit, Path(tmp))
        import oldcore.dem2d as old_kernel
        import oldcore.structs as old_structs

        # the old kernel reads only the fields its bodies had
        old_model = s.model._replace(bodies=old_structs.Dem2dBodies(*s.model.bodies[:5]))

        def run(kernel, model):
            x = copy.deepcopy(start)
            out = dem2d_histories(STEPS // 100 + 1, STEPS // 1000 + 1, s.monitor)
            steps = Dem2dVerletRun(dt, STEPS, 100, 1000, 1.0, 1e300)
            t0 = time.process_time()
            kernel.integrate_dem2d(model, x, steps, out)
            return time.process_time() - t0, out

        run(old_kernel, old_model)
        run(new_kernel, s.model)
        a, b = run(old_kernel, old_model)[1], run(new_kernel, s.model)[1]
        assert all(np.array_equal(np.asarray(p), np.asarray(q), equal_nan=True)
                   for p, q in zip(a, b, strict=True))
        ratios = []
        for i in range(pairs):
            first_old = i % 2 == 0
            if first_old:
                t_old, t_new = run(old_kernel, old_model)[0], run(new_kernel, s.model)[0]
            else:
                t_new, t_old = run(new_kernel, s.model)[0], run(old_kernel, old_model)[0]
            ratios.append(t_new / t_old)
            print(f"pair {i}: old {t_old / STEPS * 1e9:.0f} ns/step, "
                  f"new {t_new / STEPS * 1e9:.0f} ns/step, ratio {t_new / t_old:.4f}")
        print(f"median ratio new / old: {np.median(ratios):.4f} over {pairs} pairs")


if __name__ == "__main__":
    main(*(sys.argv[1:2] or ["74e8b70"]), *(int(a) for a in sys.argv[2:3]))
