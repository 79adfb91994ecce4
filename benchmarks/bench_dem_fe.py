"""Cost per time step of the dem-fe and dem2d levels on the paper scene.

Paper scene: Delta = 40.5 mm, 21 beads, PTFE guides with 60 elements each (auto), default
friction and damping, striker 28.2 g. Runs a fixed simulated time (settle excluded from the
timing: it is reported separately) after a warm-up run that compiles the kernels.

    .venv/bin/python benchmarks/bench_dem_fe.py [--t-end 0.005] [--elements 60] [--repeat 3]
                                                [--integrator verlet|dopri5] [--rtol 1e-8]
    .venv/bin/python benchmarks/bench_dem_fe.py --scaling [--counts 21 210 2100]

DOPRI5: cost per accepted step (six force evaluations, rejected steps included).

``--scaling``: dem-fe against bead count (``scaling``; benchmarks/run.py prints the same
table): guides.elements auto (3 (N - 1), 60 at 21 beads), no gravity and no settle, 0.2 ms
after the impact; kernel ns per bead per step (lumped and consistent mass) and the setup
time: geometry, then frame + eigen (sparse assembly, the first bending mode of each guide
by eigsh, Irons' bound, the consistent-mass banded factor).
"""

from __future__ import annotations

import argparse
import math
import time

from granchain.config import build_config
from granchain.geometry import scene_geometry
from granchain.models import dem


def scene(t_end: float, elements: int | None, offset: float, mass: float,
          integrator: str = "verlet", rtol: float = 1e-8):
    raw = {"offsets": [offset], "striker": {"masses": [mass]},
           "guides": {"elements": "auto" if elements is None else elements},
           "solver": {"t_end": t_end, "integrator": integrator, "rtol": rtol}}
    return build_config(raw).scenes[0]


def scaling_scene(count: int, mass_matrix: str = "lumped", t_end: float = 2e-4):
    raw = {"name": "bench", "offsets": [40.5e-3], "striker": {"masses": [28.2e-3],
                                                              "impact_velocity": 0.443},
           "beads": {"count": count}, "gravity": 0.0,
           "guides": {"elements": "auto", "mass_matrix": mass_matrix},
           "solver": {"settle": False, "t_end": t_end}}
    return build_config(raw).scenes[0]


def _best(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def setup_times(sc, repeat: int = 3) -> tuple[float, float]:
    """Best-of-``repeat`` wall times (s): geometry, and frame + eigen (what ``dem._guides``
    does after the geometry: assembly, first mode per guide, Irons' bound, mass factor)."""
    geometry = scene_geometry(sc)

    def fe():
        frame = dem.guide_frame(sc, geometry)
        for g in range(len(geometry.guides)):
            frame.eigen(1, guide=g)
        frame.max_frequency_bound()
        if not frame.lumped:
            frame.mass_cholesky_banded()

    return _best(lambda: scene_geometry(sc), repeat), _best(fe, repeat)


def step_cost(sc, repeat: int = 3):
    """(best kernel seconds per step, steps, elements per guide) of dem-fe on ``sc``."""
    dem.simulate(sc, "dem-fe")  # compile / load the cache, and fill the guide cache
    best = min((dem.simulate(sc, "dem-fe") for _ in range(repeat)),
               key=lambda r: r.wall_time / r.n_steps)
    return best.wall_time / best.n_steps, best.n_steps


def scaling(counts=(21, 210, 2100), repeat: int = 3, t_end: float = 2e-4) -> list[str]:
    """Markdown table of dem-fe cost per step and setup time against bead count."""
    lines = ["| beads | elements per guide | guide DOF | steps | lumped µs/step | "
             "lumped ns/step/bead | consistent ns/step/bead | geometry (s) | "
             "frame + eigen (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for n in counts:
        sc = scaling_scene(n, t_end=t_end)
        per, steps = step_cost(sc, repeat)
        per_c, _ = step_cost(scaling_scene(n, "consistent", t_end), repeat)
        t_geo, t_fe = setup_times(sc, repeat)
        el = sc.guides.elements
        lines.append(f"| {n} | {el} | {2 * 3 * (el + 1)} | {steps} | {per * 1e6:.2f} | "
                     f"{per / n * 1e9:.0f} | {per_c / n * 1e9:.0f} | {t_geo:.2f} | "
                     f"{t_fe:.2f} |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=5e-3, help="simulated time per run [s]")
    p.add_argument("--elements", type=int, default=None, help="default: auto")
    p.add_argument("--offset", type=float, default=40.5e-3)
    p.add_argument("--mass", type=float, default=28.2e-3)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--integrator", choices=("verlet", "dopri5"), default="verlet")
    p.add_argument("--rtol", type=float, default=1e-8, help="DOPRI5 only")
    p.add_argument("--scaling", action="store_true", help="dem-fe against bead count instead")
    p.add_argument("--counts", type=int, nargs="+", default=[21, 210, 2100])
    args = p.parse_args()
    if args.scaling:
        print("\n".join(scaling(tuple(args.counts), args.repeat)))
        return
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
              + f" Delta={args.offset * 1e3:.1f} mm elements={r.meta['guide_elements']} "
              f"dt={r.dt:.3g} s steps={r.n_steps}: {best * 1e6:.2f} us/step "
              f"(best of {args.repeat})")

if __name__ == "__main__":
    main()
