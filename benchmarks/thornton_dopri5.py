"""Thornton on chain1d DOPRI5 against Verlet: the convergence of both on the 113 g straight
chain (issue 23 item 2; docs/model.md section 2.7, docs/reliability.md).

    .venv/bin/python benchmarks/thornton_dopri5.py [--law thornton|hertz]

Runs the paper's straight chain at 113 g with ``contact.normal_law.steel_steel`` (Thornton
by default) on Verlet at dt = 2, 1 and 0.5 ns and on DOPRI5 at rtol 1e-8 and 1e-10 (atol
1e-20, so rtol alone sets the steps), and prints each run's largest sensor-force difference
(over the sensor's peak), plastic work and step peak relative to DOPRI5 at rtol 1e-12. Hertz
gives the floor the scheme itself reaches; a law whose state DOPRI5 carried less well would
converge slower than it.
"""

from __future__ import annotations

import argparse

import numpy as np

from granchain.config import apply_overrides, build_config
from granchain.models import chain1d


def run(law: str, *overrides: str) -> dict[str, np.ndarray]:
    raw = apply_overrides({"offsets": [0.0]}, ("striker.masses=[113 g]",
                                               f"contact.normal_law.steel_steel={law}",
                                               *overrides))
    return chain1d.simulate(build_config(raw).scenes[0]).histories


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", default="thornton", choices=("thornton", "hertz"))
    law = parser.parse_args().law
    dopri5 = ("solver.integrator=dopri5", "solver.atol=1e-20")
    reference = run(law, *dopri5, "solver.rtol=1e-12")
    peak = reference["sensor_force"].max()
    rows = [(f"verlet dt {dt}", ("solver.dt=" + dt,)) for dt in ("2 ns", "1 ns", "0.5 ns")]
    rows += [(f"dopri5 rtol {rtol}", (*dopri5, f"solver.rtol={rtol}"))
             for rtol in ("1e-8", "1e-10")]
    print(f"{law}: against dopri5 at rtol 1e-12 (atol 1e-20)")
    print(f"{'run':<20} {'force / peak':>13} {'plastic work':>13} {'step peak':>13}")
    for name, overrides in rows:
        h = run(law, *overrides)
        force = np.abs(h["sensor_force"] - reference["sensor_force"]).max() / peak
        plastic = (h["energy_dissipated_plastic"][-1]
                   / reference["energy_dissipated_plastic"][-1] - 1.0
                   if "energy_dissipated_plastic" in h else 0.0)
        step = h["step_peak_force"][0] / reference["step_peak_force"][0] - 1.0
        print(f"{name:<20} {force:13.2e} {plastic:13.2e} {step:13.2e}")


if __name__ == "__main__":
    main()
