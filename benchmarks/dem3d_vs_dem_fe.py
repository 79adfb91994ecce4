"""The four-tube holder in 3-D against dem-fe's bending-plane holder on the paper's curved
scene: the force-window quantities, before the dem3d-fe level exists (issue 26).

    .venv/bin/python benchmarks/dem3d_vs_dem_fe.py [--t-end 3ms] [--masses 14.1,678]

The paper's model with four tubes (`guides.tubes_per_side: 2`, `tube_angle: 45 deg`), Δ =
40.5 mm, each striker: dem-fe's run (models.dem.simulate) and the 3-D holder's
(models.dem3d_setup: settled by its Newton continuation, then core.dem3d's kernel at
dem-fe's dt and sample stride, to ``--t-end``), the 3-D holder free and with its tubes held
in their planes. The same analysis (quantities.derive: arrival, window, peak, ∫F dt, Ψ̄) on
each sensor force, and the energy ratio over the straight chain's Ψ̄ (chain1d, the same
straight reference for all). The 3-D holder's bead-tube law has the exact elliptical R_eq
(λ = 0.6546, docs/model.md 15.1) where dem-fe has λ = 0.656.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain import quantities  # noqa: E402
from granchain.core.dem3d import integrate_dem3d  # noqa: E402
from granchain.core.status import STATUS_OK  # noqa: E402
from granchain.core.structs3d import Dem3dRun, dem3d_histories  # noqa: E402
from granchain.models import chain1d, dem  # noqa: E402
from granchain.models.dem3d_setup import holder_setup, placed_state, settle  # noqa: E402
from granchain.scene import impact_energy  # noqa: E402
from granchain.units import to_si  # noqa: E402
from tests.conftest import make_scene  # noqa: E402

TUBES = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
QUANTITIES = ("peak_force_N", "impulse_Ns", "energy_J")


def dem3d_run(scene, t_end: float, in_plane: bool) -> tuple[dict, float]:
    flat = dem.setup(scene, "dem-fe")
    plan = dem.run_plan(scene, flat)
    dt, every = plan.dt, plan.strides["t"]
    setup = holder_setup(scene, in_plane=in_plane)
    state = placed_state(scene, setup)
    settle(scene, setup, state)
    n_steps = int(round(t_end / dt / every)) * every
    out = dem3d_histories(n_steps // every + 1, n_steps // every + 1, scene.beads.count)
    run = Dem3dRun(dt, n_steps, every, every, impact_energy(scene), 1e-2, 0, 1)
    status, _, rows, _ = integrate_dem3d(setup.model, state, run, out)
    if status != STATUS_OK:
        raise SystemExit(f"dem3d: the run stopped (status {status}) after {rows} samples")
    histories = {"t": out.time[:rows], "sensor_force": out.contact_force[:rows, -1]}
    derived = quantities.derive(histories, quantities.AnalysisInputs.of_scene(scene))
    return derived, float(np.abs(out.bead_position[:rows, :, 2]).max())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--t-end", default="3 ms")
    parser.add_argument("--masses", default="14.1,678", help="g, comma-separated")
    args = parser.parse_args(argv)
    t_end = to_si(args.t_end, "time")
    print("M (g) | model | peak (N) | ∫F dt (mN s) | Ψ̄ (µJ) | ratio | max |z| (µm)")
    for grams in (float(m) for m in args.masses.split(",")):
        mass = grams * 1e-3
        straight = make_scene({"solver.model": "chain1d"}, mass=mass, offset=0.0)
        ref = quantities.derive(chain1d.simulate(straight).histories,
                                quantities.AnalysisInputs.of_scene(straight))["energy_J"]
        scene = make_scene({**TUBES, "solver.model": "dem-fe"}, mass=mass, offset=40.5e-3)
        rows = [("dem-fe", quantities.derive(dem.simulate(scene, "dem-fe").histories,
                                             quantities.AnalysisInputs.of_scene(scene)), 0.0)]
        for in_plane in (True, False):
            derived, z = dem3d_run(scene, t_end, in_plane)
            rows.append(("3-D, tubes in their planes" if in_plane else "3-D", derived, z))
        for name, d, z in rows:
            print(f"{grams:g} | {name} | {d['peak_force_N']:.1f} | {d['impulse_Ns'] * 1e3:.2f} | "
                  f"{d['energy_J'] * 1e6:.3f} | {d['energy_J'] / ref:.3f} | {z * 1e6:.3g}")


if __name__ == "__main__":
    main()
