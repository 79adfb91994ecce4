"""Settle under gravity (models.settle): wall time and force evaluations.

Paper scene (Delta = 40.5 mm, 21 beads, PTFE guides) at 40 and 80 guide elements, and
longer chains. Best of --repeat, the settle cache cleared before every call. With
--baseline REV the settle of granchain/models/dem.py at git revision REV (the damped
relaxation + dense Newton before the continuation; a revision from before the settle moved
to models/settle.py) runs side by side in the same process on the same kernels (it needs
the kernels' argument lists of that revision).

    python -m benchmarks.bench_settle --baseline 24e377e
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

from granchain.models import dem, settle
from granchain.models.base import SimulationError
from tests.conftest import make_scene

ROOT = Path(__file__).resolve().parents[1]
# this tree's settle, with the names the old single-module revisions had
CURRENT = types.SimpleNamespace(setup=dem.setup, _State=lambda s, _n: dem.initial_state(s),
                                settle=settle.settle,
                                settle_cache_clear=settle.settle_cache_clear)


def _baseline(rev: str):
    source = subprocess.run(["git", "show", f"{rev}:granchain/models/dem.py"], cwd=ROOT,
                            check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "dem_baseline.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("dem_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["dem_baseline"] = module
    spec.loader.exec_module(module)
    return module


def _scene(beads: int, elements: int, offset: float, modulus: str, rigid: bool = False):
    return make_scene({"beads.count": beads, "guides.elements": elements,
                       "materials.ptfe.youngs_modulus": modulus, "solver.t_end": "3 ms",
                       "guides.rigid": rigid}, mass=0.0282, offset=offset)


def _time(module, scene, repeat: int) -> tuple[float, dict, str]:
    """Best wall time of settle over ``repeat`` calls (setup excluded), its diagnostics."""
    best, diag, error = np.inf, {}, ""
    for _ in range(repeat):
        s = module.setup(scene, "dem-fe")
        x = module._State(s, scene.beads.count)
        if hasattr(module, "settle_cache_clear"):
            module.settle_cache_clear()
        start = time.perf_counter()
        try:
            diag = module.settle(scene, s, x)
        except SimulationError as err:
            error = str(err)[:60]
        best = min(best, time.perf_counter() - start)
    return best, diag, error


def _evaluations(diag: dict) -> int:
    # new: every force and energy call; old: relaxation steps (one force evaluation each)
    # plus the Newton polish's evaluations
    return int(diag.get("settle_evaluations", 0) + diag.get("settle_relaxation_steps", 0))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="git revision of the old settle to run alongside")
    ap.add_argument("--long", action="store_true", help="also 42, 105 and 210 beads")
    args = ap.parse_args(argv)
    modules = [("new", CURRENT)] + ([("old", _baseline(args.baseline))] if args.baseline else [])
    # longer chains: guide elements 2 per bead; offset and guide modulus scaled with the
    # chain length L (offset ~ L keeps the shape, E ~ L^3 the guides' deflection angles)
    cases = [("paper, 40 elements", 21, 40, 0.0405, "460 MPa", False),
             ("paper, 80 elements", 21, 80, 0.0405, "460 MPa", False)]
    if args.long:
        for n in (42, 105, 210):
            k = (n - 1) / 20
            cases.append((f"{n} beads, scaled", n, 2 * n - 2, 0.0405 * k,
                          f"{0.46 * k ** 3:.4g} GPa", False))
        # the cost of the machinery at 210 beads where the load path is easy
        cases += [("210 beads, straight", 210, 418, 0.0, "460 GPa", False),
                  ("210 beads, rigid guides", 210, 418, 0.405, "460 MPa", True)]
    for _name, module in modules:  # compile / load every kernel first
        _time(module, _scene(21, 40, 0.0405, "460 MPa"), 1)
    print(f"{'case':24s} {'code':4s} {'settle s':>9s} {'evaluations':>12s} {'Newton it':>9s}"
          "  note")
    for case, n, elements, offset, modulus, rigid in cases:
        scene = _scene(n, elements, offset, modulus, rigid)
        for name, module in modules:
            if name == "old" and n > 21:
                continue  # the dense Newton and relaxation: minutes at 105 beads
            wall, diag, error = _time(module, scene, args.repeat)
            print(f"{case:24s} {name:4s} {wall:9.3f} {_evaluations(diag):12d} "
                  f"{diag.get('settle_iterations', 0):9d}  {error}")


if __name__ == "__main__":
    main()
