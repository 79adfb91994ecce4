"""How an out-of-plane imperfection of the beads grows in the 3-D holder during the impact
(issue 26; the dem3d-fe level, docs/model.md section 15.11).

    .venv/bin/python benchmarks/imperfection_growth.py [--t-end 5ms] [--amplitudes 0.1,1]
        [--unsettled]

The paper's curved scene (Δ = 40.5 mm, 21 beads, the four PTFE tubes at ±45°, 60 elements
a tube, friction and damping at the paper's values) at dem3d-fe with the tubes free
(`guides.out_of_plane: free`), settled under gravity, the beads' centres then moved out of
the plane by A0 sin(π s / H) (`beads.out_of_plane.amplitude`), struck by the 14.1 g and
678 g strikers at the paper's impact speed, to ``--t-end``. ``--unsettled``: gravity off,
the placed chain. For each striker and A0: the growth ratio (the run's derived
`out_of_plane_growth`, max over beads and slow samples of |z| / A0), when it peaks, and
|z| / A0 at the end; with A0 = 0, max |z| itself (m).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.models.base import simulate  # noqa: E402
from tests.scenes import make_scene  # noqa: E402

SCENE = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
         "guides.out_of_plane": "free"}
UNSETTLED = {"solver.settle": False, "gravity": 0.0, "striker.impact_velocity": 0.443}


def growth(mass: float, amplitude_um: float, t_end: str, settled: bool
           ) -> tuple[float, float, float, float]:
    """(max |z| / A0 (or max |z| at A0 = 0), its time, |z| / A0 at t_end, wall s)."""
    keys = {**SCENE, "solver.t_end": t_end, "beads.out_of_plane.amplitude": f"{amplitude_um} um"}
    scene = make_scene(keys if settled else keys | UNSETTLED, mass=mass, offset=40.5e-3)
    start = time.perf_counter()
    run = simulate(scene)
    wall = time.perf_counter() - start
    z = np.abs(run.histories["bead_out_of_plane"]).max(axis=1)
    scale = amplitude_um * 1e-6 if amplitude_um > 0 else 1.0
    k = int(np.argmax(z))
    return z[k] / scale, run.histories["t_guide"][k], z[-1] / scale, wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--t-end", default="5 ms")
    parser.add_argument("--amplitudes", default="0.1,1", help="A0 in um, comma-separated")
    parser.add_argument("--unsettled", action="store_true",
                        help="gravity off, the placed chain")
    args = parser.parse_args(argv)
    amplitudes = [0.0] + [float(a) for a in args.amplitudes.split(",")]
    print("striker | A0 (um) | max |z| / A0 | at (ms) | |z| / A0 at t_end | wall (s)")
    for mass in (14.1e-3, 678e-3):
        for a0 in amplitudes:
            ratio, at, end, wall = growth(mass, a0, args.t_end, not args.unsettled)
            label = f"{a0:g}" if a0 else "0 (max |z| in m)"
            print(f"{mass * 1e3:g} g | {label} | {ratio:.4g} | {at * 1e3:.3f} | {end:.4g} | "
                  f"{wall:.1f}")


if __name__ == "__main__":
    main()
