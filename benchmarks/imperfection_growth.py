"""How an out-of-plane imperfection of the beads grows in the 3-D holder during the impact:
a first look, before the dem3d-fe level exists (issue 26).

    .venv/bin/python benchmarks/imperfection_growth.py [--t-end 5ms] [--amplitudes 0.1,1]
        [--unsettled]

The paper's curved scene (Δ = 40.5 mm, 21 beads, the four PTFE tubes at ±45°, 60 elements
a tube, friction and damping at the paper's values) in models.dem3d_setup's holder, settled
under gravity (models.dem3d_setup.settle), then the beads' centres moved out of the plane
by A0 sin(π s / H) (geometry3d.out_of_plane_profile), struck by the 14.1 g and 678 g
strikers at the paper's impact speed. ``--unsettled``: gravity off, the placed chain (at
rest without gravity), the profile given to holder_setup. For each striker and A0: the
growth ratio max over beads and time |z| / A0, when it peaks, and |z| / A0 at the end; with
A0 = 0, max |z| itself (m).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.core.dem3d import integrate_dem3d  # noqa: E402
from granchain.core.status import STATUS_OK  # noqa: E402
from granchain.core.structs3d import Dem3dRun, dem3d_histories  # noqa: E402
from granchain.geometry3d import out_of_plane_profile  # noqa: E402
from granchain.models import dem  # noqa: E402
from granchain.models.dem3d_setup import holder_setup, placed_state, settle  # noqa: E402
from granchain.scene import impact_energy  # noqa: E402
from granchain.units import to_si  # noqa: E402
from tests.conftest import make_scene  # noqa: E402

SCENE = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg", "solver.model": "dem-fe"}
UNSETTLED = {"solver.settle": False, "gravity": 0.0, "striker.impact_velocity": 0.443}


def growth(mass: float, amplitude: float, t_end: float, settled: bool
           ) -> tuple[float, float, float, float]:
    """(max |z| / A0 (or max |z| at A0 = 0), its time, |z| / A0 at t_end, wall s)."""
    scene = make_scene(SCENE if settled else SCENE | UNSETTLED, mass=mass, offset=40.5e-3)
    dt = dem.run_plan(scene, dem.setup(scene, "dem-fe")).dt
    setup = holder_setup(scene, out_of_plane=0.0 if settled else amplitude)
    state = placed_state(scene, setup)
    if settled:
        settle(scene, setup, state)
        h = setup.holder
        state.pos[:, 2] += out_of_plane_profile(h.bead_s, h.height, amplitude)
    every = 40
    n_steps = int(round(t_end / dt / every)) * every
    out = dem3d_histories(n_steps // every + 1, n_steps // every + 1, scene.beads.count)
    start = time.perf_counter()
    run = Dem3dRun(dt, n_steps, every, every, impact_energy(scene), 1e-2, 0, 1)
    status, _, rows, _ = integrate_dem3d(setup.model, state, run, out)
    wall = time.perf_counter() - start
    if status != STATUS_OK:
        raise SystemExit(f"{mass * 1e3:g} g, A0 {amplitude:g} m: the run stopped (status "
                         f"{status}) after {rows} samples")
    z = np.abs(out.bead_position[:rows, :, 2]).max(axis=1)
    scale = amplitude if amplitude > 0 else 1.0
    k = int(np.argmax(z))
    return z[k] / scale, out.time[k], z[rows - 1] / scale, wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--t-end", default="5 ms")
    parser.add_argument("--amplitudes", default="0.1,1", help="A0 in um, comma-separated")
    parser.add_argument("--unsettled", action="store_true",
                        help="gravity off, the placed chain")
    args = parser.parse_args(argv)
    t_end = to_si(args.t_end, "time")
    amplitudes = [0.0] + [float(a) * 1e-6 for a in args.amplitudes.split(",")]
    print("striker | A0 (um) | max |z| / A0 | at (ms) | |z| / A0 at t_end | wall (s)")
    for mass in (14.1e-3, 678e-3):
        for a0 in amplitudes:
            ratio, at, end, wall = growth(mass, a0, t_end, not args.unsettled)
            label = f"{a0 * 1e6:g}" if a0 else "0 (max |z| in m)"
            print(f"{mass * 1e3:g} g | {label} | {ratio:.4g} | {at * 1e3:.3f} | {end:.4g} | "
                  f"{wall:.1f}")


if __name__ == "__main__":
    main()
