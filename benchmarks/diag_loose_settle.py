"""Why the dem3d-fe settle failed in a loose holder, and what the fix does (docs/model.md
section 15.9; issue 26 item 2).

    .venv/bin/python benchmarks/diag_loose_settle.py [--clearance "34 um"] [--out-of-plane free]

configs/rig3d.yaml at Δ = 40.5 mm (21 beads, 60-element PTFE tubes, Thornton steel, the
sensor cap, the top sliders) with guides.clearance set: (1) the gravity ramp's first load
step from the placed loose chain: how many bead-tube contacts are closed, the Hessian's
negative eigenvalues (dense, from the coloured finite differences) and which unknowns its
lowest modes move; (2) the old path (models.settle's load continuation on the loose holder
from the placed chain): its load steps and end; (3) the settle (gravity on in the snug holder,
then the gap opened): residual, cost, the contacts at rest, the Hessian's lowest eigenvalue.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.config import build_config  # noqa: E402
from granchain.core.structs import chain_laws_state, hertz_laws_state  # noqa: E402
from granchain.core.structs3d import LAW3_HERTZ, LAW3_TSUJI  # noqa: E402
from granchain.models import dem3d  # noqa: E402
from granchain.models import settle as settle_2d  # noqa: E402
from granchain.models.base import chain_laws  # noqa: E402
from granchain.models.dem3d_setup import _Static3d, placed_state, settle  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _scene(clearance: str, out_of_plane: str):
    raw = yaml.safe_load((ROOT / "configs/rig3d.yaml").read_text())
    raw["offsets"], raw["striker"]["masses"] = ["40.5 mm"], ["14.1 g"]
    raw["guides"]["clearance"], raw["guides"]["out_of_plane"] = clearance, out_of_plane
    return build_config(raw).scenes[0]


def _laws(scene, s):
    laws, tube_laws = chain_laws_state(chain_laws(scene)), chain_laws_state(s.tube_laws)
    if laws is None and tube_laws is not None:
        laws = hertz_laws_state(s.model.pairs[:, LAW3_HERTZ], s.model.pairs[:, LAW3_TSUJI])
    elif tube_laws is None and laws is not None:
        tube_laws = hertz_laws_state(s.model.tube_pairs[:, LAW3_HERTZ],
                                     s.model.tube_pairs[:, LAW3_TSUJI])
    return laws, tube_laws


def _hessian(p, z, label: str) -> None:
    r = p.force(z)
    closed = int((p.work.tube_delta > 0).sum())
    w, v = np.linalg.eigh(p.hessian(z, r)[0].toarray())
    k = 3 * p.n
    share = (v[:k, 0].reshape(p.n, 3) ** 2).sum(axis=0)
    print(f"{label}: residual {np.abs(r).max() / p.weight:.3g} bead weights, bead-tube "
          f"contacts closed {closed} of {p.work.tube_delta.size}; Hessian: {int((w < 0).sum())}"
          f" negative eigenvalues of {w.size}, lowest {w[0]:.4g} N/m, largest {w[-1]:.4g}; "
          f"the lowest mode's bead share {float((v[:k, 0] ** 2).sum()):.3f} (x, y, z "
          f"{np.round(share, 3)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clearance", default="34 um")
    ap.add_argument("--out-of-plane", default="free", choices=("free", "fixed"))
    a = ap.parse_args()
    scene = _scene(a.clearance, a.out_of_plane)
    s = dem3d.setup(scene)
    x = placed_state(scene, s)
    p = _Static3d(scene, s, x, *_laws(scene, s))
    placed, n = p.z(), p.n
    above = np.cumsum(s.model.beads[:, 0])

    def guess(frac: float) -> np.ndarray:  # models.dem3d_setup._settle's 1-D preload
        z = placed.copy()
        below = (above * (frac * scene.gravity_along) / s.model.pairs[1:, LAW3_HERTZ]) ** (2 / 3)
        z[1:3 * n:3] -= np.cumsum(below[::-1])[::-1]
        return z

    p.frac = 1.0 / settle_2d.RAMP_STEPS
    _hessian(p, guess(p.frac), f"the first load step ({p.frac:g} g) from the placed chain")
    t = time.perf_counter()
    _, res, it, steps, collapse = settle_2d.load_continuation(
        p, guess, 1.0 / settle_2d.RAMP_STEPS, settle_2d.RAMP_ITERATIONS,
        float(s.model.beads[:, 2].max()))
    print(f"old path (gravity ramped in the loose holder): {it} Newton iterations, {steps} "
          f"load steps, residual {res / p.weight:.3g} bead weights, end {collapse}, "
          f"{time.perf_counter() - t:.1f} s")
    x = placed_state(scene, s)
    t = time.perf_counter()
    try:
        info = settle(scene, s, x, *_laws(scene, s))
    except ValueError as err:
        print(f"settle: {err}")
        return
    print(f"settle (snug, then the gap opened): {info}, {time.perf_counter() - t:.1f} s")
    q = _Static3d(scene, s, x, *_laws(scene, s))
    _hessian(q, q.z(), "at the settled state")


if __name__ == "__main__":
    main()
