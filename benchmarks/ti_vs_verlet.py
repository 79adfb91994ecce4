"""Takahashi-Imada against Verlet at the same coarse steps, quoted in docs/accuracy.md.

    .venv/bin/python benchmarks/ti_vs_verlet.py

For the paper's chain (21 beads, 1 MHz samples) and three strikers, with the default
damping and gravity and without damping: the relative error in peak force and the largest
error over the sensor-force history (over its peak), against DOPRI5 at rtol 1e-11, and the
energy-balance error, at dt = 1 us (one step per sample) and 0.5 us.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.models import chain1d  # noqa: E402
from tests.scenes import make_scene, with_solver  # noqa: E402


def main() -> None:
    print("| M (g) | damping | dt (µs) | integrator | peak force | force history | "
          "energy balance |")
    print("|---|---|---|---|---|---|---|")
    for mass in (14.1e-3, 28.2e-3, 678e-3):
        for alpha in (0.01, 0.0):
            sc = make_scene({"contact.alpha_n": alpha}, mass=mass, name="bench")
            ref = chain1d.simulate(with_solver(sc, integrator="dopri5", rtol=1e-11)
                                   ).histories["sensor_force"]
            for dt in (1e-6, 5e-7):
                for integrator in ("verlet", "takahashi_imada"):
                    res = chain1d.simulate(with_solver(sc, integrator=integrator, dt=dt))
                    f = res.histories["sensor_force"]
                    energy = np.abs(res.histories["energy_error"]).max() / res.meta[
                        "impact_energy_J"]
                    print(f"| {mass * 1e3:g} | α_n {alpha:g} | {dt * 1e6:g} | {integrator} | "
                          f"{abs(f.max() / ref.max() - 1):.1e} | "
                          f"{np.abs(f - ref).max() / ref.max():.1e} | {energy:.1e} |")


if __name__ == "__main__":
    main()
