"""What the dem3d-fe settles cost: models.dem3d_setup.settle (models.settle's Newton
continuation on the 3-D forces) and its check settle_fire (FIRE, core.dem3d_settle), against
dem-fe's settle.

    .venv/bin/python benchmarks/bench_dem3d_settle.py [--tolerance 1e-8] [--growth 10]

The reduced curved scene (tests/scenes.py: five beads, Δ = 4 mm, eight elements a tube,
14.1 g), frictionless, two tubes per side at 45 deg: dem-fe's settle (models.settle), then
Newton and FIRE with the tubes held in their planes and free; the straight chain squeezed by
tubes set 5 um into the beads; and Newton on the paper's scene (Δ = 40.5 mm, 21 beads, 60
elements a tube), placed and squeezed. For each: force evaluations or FIRE steps, wall
time, and how far the settled bead centres are from dem-fe's (the free tubes spread under
the static load: the wedge compliance) and from the other method's. ``--growth``: FIRE's
largest step over the first (dem3d_setup's SETTLE_STEP_GROWTH, 10).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.models import dem, dem3d_setup  # noqa: E402
from granchain.models.dem3d_setup import (  # noqa: E402
    holder_setup,
    placed_state,
    settle,
    settle_fire,
    tube_lambda,
)
from granchain.models.settle import settle as settle_2d  # noqa: E402
from tests.conftest import make_scene  # noqa: E402
from tests.scenes import reduced_scene  # noqa: E402

COMMON = {"guides__tubes_per_side": 2, "guides__tube_angle": "45 deg",
          "contact__friction__steel_steel": 0.0, "contact__friction__steel_guide": 0.0,
          "mass": 14.1e-3}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tolerance", type=float, default=1e-8)
    parser.add_argument("--growth", type=float, default=dem3d_setup.SETTLE_STEP_GROWTH)
    args = parser.parse_args(argv)
    dem3d_setup.SETTLE_STEP_GROWTH = args.growth
    s = reduced_scene("dem-fe", **COMMON)
    s = reduced_scene("dem-fe", contact__sphere_cylinder_lambda=tube_lambda(s), **COMMON)
    flat = dem.setup(s, "dem-fe")
    x = dem.initial_state(flat)
    start = time.perf_counter()
    diag = settle_2d(s, flat, x)
    print(f"dem-fe Newton settle: {diag['settle_evaluations']} force evaluations, "
          f"{time.perf_counter() - start:.2f} s (kernels compiled)")
    dt = dem.run_plan(s, flat).dt
    for in_plane in (True, False):
        states = []
        for method in ("Newton", "FIRE"):
            setup = holder_setup(s, in_plane=in_plane)
            state = placed_state(s, setup)
            start = time.perf_counter()
            if method == "Newton":
                info = settle(s, setup, state)
                work = f"{info['settle_evaluations']} force evaluations"
            else:
                info = settle_fire(s, setup, state, dt, tolerance=args.tolerance,
                                   max_steps=5_000_000)
                work = f"{info['settle_steps']} steps"
            wall = time.perf_counter() - start
            states.append(state)
            print(f"{method}, tubes {'in their planes' if in_plane else 'free'}: {work}, "
                  f"{wall:.2f} s; max |bead - dem-fe's| = "
                  f"{np.abs(state.pos[:, :2] - x.pos).max():.2e} m, max |z| = "
                  f"{np.abs(state.pos[:, 2]).max():.1e} m")
        print(f"  Newton against FIRE: {np.abs(states[0].pos - states[1].pos).max():.1e} m")
    straight = reduced_scene("dem-fe", offset=0.0, **COMMON)
    for method in ("Newton", "FIRE"):
        setup = holder_setup(straight, clearance=-5e-6)
        state = placed_state(straight, setup)
        start = time.perf_counter()
        info = (settle(straight, setup, state) if method == "Newton"
                else settle_fire(straight, setup, state, dt, tolerance=args.tolerance))
        print(f"{method}, straight chain squeezed 5 um: "
              f"{info.get('settle_evaluations', info.get('settle_steps'))} "
              f"{'evaluations' if method == 'Newton' else 'steps'}, "
              f"{time.perf_counter() - start:.2f} s")
    for clearance in (0.0, -5e-6):
        paper = make_scene({"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
                            "solver.model": "dem-fe"}, mass=28.2e-3, offset=40.5e-3)
        setup = holder_setup(paper, clearance=clearance)
        state = placed_state(paper, setup)
        start = time.perf_counter()
        info = settle(paper, setup, state)
        print(f"Newton, the paper's scene, clearance {clearance * 1e6:g} um: "
              f"{info['settle_evaluations']} evaluations, {time.perf_counter() - start:.2f} s, "
              f"residual {info['settle_residual']:.1e} bead weights")


if __name__ == "__main__":
    main()
