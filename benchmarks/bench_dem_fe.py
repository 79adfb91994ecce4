"""Cost per time step of the dem-fe and dem2d levels on the paper scene.

Paper scene: Delta = 40.5 mm, 21 beads, PTFE guides with 40 elements each, default
friction and damping, striker 28.2 g. Runs a fixed simulated time (settle excluded from the
timing: it is reported separately) after a warm-up run that compiles the kernels.

    .venv/bin/python benchmarks/bench_dem_fe.py [--t-end 0.005] [--elements 40] [--repeat 3]
                                                [--integrator verlet|dopri5] [--rtol 1e-8]

DOPRI5: cost per accepted step (six force evaluations, rejected steps included).
"""

from __future__ import annotations

import argparse
import math

from granchain.config import build_config
from granchain.models import dem


def scene(t_end: float, elements: int, offset: float, mass: float, integrator: str = "verlet",
          rtol: float = 1e-8):
    raw = {"offsets": [offset], "striker": {"masses": [mass]},
           "guides": {"elements": elements},
           "solver": {"t_end": t_end, "integrator": integrator, "rtol": rtol}}
    return build_config(raw).scenes[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=5e-3, help="simulated time per run [s]")
    p.add_argument("--elements", type=int, default=40)
    p.add_argument("--offset", type=float, default=40.5e-3)
    p.add_argument("--mass", type=float, default=28.2e-3)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--integrator", choices=("verlet", "dopri5"), default="verlet")
    p.add_argument("--rtol", type=float, default=1e-8, help="DOPRI5 only")
    args = p.parse_args()
    how = (args.integrator, args.rtol)
    dem.simulate(scene(2e-5, args.elements, args.offset, args.mass, *how), "dem-fe")  # compile
    dem.simulate(scene(2e-5, args.elements, args.offset, args.mass, *how), "dem2d")
    for level in ("dem-fe", "dem2d"):
        # kernel wall time only (setup and settle excluded); best of --repeat runs, since on
        # a shared machine the best run is the one least disturbed by other processes
        best = math.inf
        for _ in range(args.repeat):
            r = dem.simulate(scene(args.t_end, args.elements, args.offset, args.mass, *how),
                             level)
            best = min(best, r.wall_time / r.n_steps)
        print(f"{level:7s} {args.integrator}"
              + (f" rtol={args.rtol:g}" if args.integrator == "dopri5" else "")
              + f" Delta={args.offset * 1e3:.1f} mm elements={args.elements} "
              f"dt={r.dt:.3g} s steps={r.n_steps}: {best * 1e6:.2f} us/step "
              f"(best of {args.repeat})")

if __name__ == "__main__":
    main()
