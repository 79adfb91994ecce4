"""Cost per time step of the dem-fe and dem2d levels on the paper scene.

Paper scene: Delta = 40.5 mm, 21 beads, PTFE guides with 60 elements each (auto), default
friction and damping, striker 28.2 g. Runs a fixed simulated time (settle excluded from the
timing: it is reported separately) after a warm-up run that compiles the kernels.

    .venv/bin/python benchmarks/bench_dem_fe.py [--t-end 0.005] [--elements 60] [--repeat 5]
                                                [--integrator verlet|dopri5] [--rtol 1e-8]
    .venv/bin/python benchmarks/bench_dem_fe.py --scaling [--counts 21 210 2100]

DOPRI5: cost per accepted step (six force evaluations, rejected steps included). Every
time is the best of at least --repeat calls and of as many as fit in 1 s
(benchmarks/timing.py).

``--scaling``: dem-fe against bead count (``scaling``; benchmarks/run.py prints the same
table): guides.elements auto (3 (N - 1), 60 at 21 beads), no gravity and no settle, 0.2 ms
after the impact; kernel ns per bead per step (lumped and consistent mass) and the setup
time: geometry, then frame + eigen (sparse assembly, the first bending mode of each guide
by eigsh, Irons' bound, the consistent-mass banded factor).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import REPEATS, best_of, best_result  # noqa: E402
from granchain.geometry import scene_geometry  # noqa: E402
from granchain.models import dem  # noqa: E402
from tests.scenes import make_scene  # noqa: E402


def scene(t_end: float, elements: int | None, offset: float, mass: float,
          integrator: str = "verlet", rtol: float = 1e-8):
    return make_scene({"guides.elements": "auto" if elements is None else elements,
                       "solver.t_end": t_end, "solver.integrator": integrator,
                       "solver.rtol": rtol}, mass=mass, offset=offset, name="bench")


def scaling_scene(count: int, mass_matrix: str = "lumped", t_end: float = 2e-4):
    return make_scene({"striker.impact_velocity": 0.443, "beads.count": count, "gravity": 0.0,
                       "guides.elements": "auto", "guides.mass_matrix": mass_matrix,
                       "solver.settle": False, "solver.t_end": t_end},
                      mass=28.2e-3, offset=40.5e-3, name="bench")


def setup_times(sc, repeat: int = REPEATS) -> tuple[float, float]:
    """Best wall times (s), benchmarks/timing.py: geometry, and frame + eigen (what ``dem._guides``
    does after the geometry: assembly, first mode per guide, Irons' bound, mass factor)."""
    geometry = scene_geometry(sc)

    def fe():
        frame = dem.guide_frame(sc, geometry)
        for g in range(len(geometry.guides)):
            frame.eigen(1, guide=g)
        frame.max_frequency_bound()
        if not frame.lumped:
            frame.mass_cholesky_banded()

    return best_of(lambda: scene_geometry(sc), repeat), best_of(fe, repeat)


def kernel_cost(sc, level: str = "dem-fe", repeat: int = REPEATS):
    """The run of ``level`` on ``sc`` with the smallest kernel time per step (setup and
    settle excluded), under the timing rule; the first call compiles and fills caches."""
    dem.simulate(sc, level)
    return best_result(lambda: dem.simulate(sc, level), key=lambda r: r.wall_time / r.n_steps,
                       repeats=repeat)


def step_cost(sc, repeat: int = REPEATS):
    """(best kernel seconds per step, steps) of dem-fe on ``sc``."""
    best = kernel_cost(sc, "dem-fe", repeat)
    return best.wall_time / best.n_steps, best.n_steps


def scaling(counts=(21, 210, 2100), repeat: int = REPEATS, t_end: float = 2e-4) -> list[str]:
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
    p.add_argument("--repeat", type=int, default=REPEATS, help="at least this many calls")
    p.add_argument("--integrator", choices=("verlet", "dopri5"), default="verlet")
    p.add_argument("--rtol", type=float, default=1e-8, help="DOPRI5 only")
    p.add_argument("--scaling", action="store_true", help="dem-fe against bead count instead")
    p.add_argument("--counts", type=int, nargs="+", default=[21, 210, 2100])
    args = p.parse_args()
    if args.scaling:
        print("\n".join(scaling(tuple(args.counts), args.repeat)))
        return
    how = (args.integrator, args.rtol)
    for level in ("dem-fe", "dem2d"):
        # kernel wall time only (setup and settle excluded), the least disturbed run
        r = kernel_cost(scene(args.t_end, args.elements, args.offset, args.mass, *how), level,
                        args.repeat)
        print(f"{level:7s} {args.integrator}"
              + (f" rtol={args.rtol:g}" if args.integrator == "dopri5" else "")
              + f" Delta={args.offset * 1e3:.1f} mm elements={r.meta['guide_elements']} "
              f"dt={r.dt:.3g} s steps={r.n_steps}: {r.wall_time / r.n_steps * 1e6:.2f} us/step "
              f"(best of >= {args.repeat} calls and 1 s)")


if __name__ == "__main__":
    main()
