"""How sensitive is each derived quantity to a tiny perturbation of the scene?

Runs the paper's lightest and heaviest strikers at Δ = 40.5 mm with the striker mass
perturbed by 1e-12 ... 1e-6 (relative) and prints the spread of each derived quantity. A
quantity whose spread under a 1e-9 perturbation exceeds its discretisation error cannot be
converged further by refining dt or the mesh: docs/accuracy.md quotes this table.

    .venv/bin/python benchmarks/deflection_sensitivity.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from granchain.sweep import execute  # noqa: E402
from tests.scenes import make_scene  # noqa: E402

QUANTITIES = ("peak_force_N", "energy_J", "impulse_Ns", "max_deflection_m")
PERTURBATIONS = (0.0, 1e-12, 1e-9, 1e-6)


def main() -> None:
    print("| M (g) | quantity | value | spread (max-min)/mean over perturbations "
          + ", ".join(f"{p:g}" for p in PERTURBATIONS) + " |")
    print("|---|---|---|---|")
    for mass in (14.1e-3, 678e-3):
        values = {q: [] for q in QUANTITIES}
        for p in PERTURBATIONS:
            res = execute(make_scene({}, mass=mass * (1 + p), offset=40.5e-3, name="bench"))
            for q in QUANTITIES:
                values[q].append(res.derived[q])
        for q in QUANTITIES:
            v = np.array(values[q])
            print(f"| {mass * 1e3:g} | {q} | {v[0]:.6g} | {(v.max() - v.min()) / v.mean():.1e} |")


if __name__ == "__main__":
    main()
