"""The four-tube holder in 3-D against dem-fe's bending-plane holder on the paper's curved
scene (issue 26; the dem3d-fe level, docs/model.md section 15.11).

    .venv/bin/python benchmarks/dem3d_vs_dem_fe.py [--t-end auto] [--masses 14.1,678]

The paper's model with four tubes (`guides.tubes_per_side: 2`, `tube_angle: 45 deg`), Δ =
40.5 mm, each striker, three runs: dem-fe, dem3d-fe with its tubes held in their planes
(`guides.out_of_plane: fixed`, solver.model dem3d-fe) and dem3d-fe free (`free`), each
settled, to ``--t-end`` (auto: the level's own). The same analysis (quantities.derive) on
each, and the energy ratio over the straight chain's Ψ̄ (chain1d, the same straight
reference for all). The 3-D holder's bead-tube law has the exact elliptical R_eq
(λ = 0.6546, docs/model.md 15.1) where dem-fe has λ = 0.656.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain import quantities  # noqa: E402
from granchain.models.base import simulate  # noqa: E402
from tests.scenes import make_scene  # noqa: E402

TUBES = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
MODELS = (("dem-fe", {"solver.model": "dem-fe"}),
          ("3-D, tubes in their planes", {"solver.model": "dem3d-fe"}),
          ("3-D", {"guides.out_of_plane": "free"}))


def derived(keys: dict, mass: float, offset: float) -> tuple[dict, float]:
    scene = make_scene(keys, mass=mass, offset=offset)
    run = simulate(scene)
    d = quantities.derive(run.histories, quantities.AnalysisInputs.of_scene(scene), run.model)
    return d, run.wall_time


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--t-end", default="auto")
    parser.add_argument("--masses", default="14.1,678", help="g, comma-separated")
    args = parser.parse_args(argv)
    end = {} if args.t_end == "auto" else {"solver.t_end": args.t_end}
    print("M (g) | model | peak (N) | ∫F dt (mN s) | Ψ̄ (µJ) | ratio | max |δ| (mm) | "
          "max |z| (µm) | kernel (s)")
    for grams in (float(m) for m in args.masses.split(",")):
        mass = grams * 1e-3
        ref = derived({"solver.model": "chain1d", **end}, mass, 0.0)[0]["energy_J"]
        for name, keys in MODELS:
            d, wall = derived({**TUBES, **keys, **end}, mass, 40.5e-3)
            z = d.get("max_out_of_plane_m", float("nan"))
            print(f"{grams:g} | {name} | {d['peak_force_N']:.1f} | {d['impulse_Ns'] * 1e3:.2f} | "
                  f"{d['energy_J'] * 1e6:.3f} | {d['energy_J'] / ref:.3f} | "
                  f"{d['max_deflection_m'] * 1e3:.4g} | {z * 1e6:.3g} | {wall:.1f}")


if __name__ == "__main__":
    main()
