"""The guides' K u three ways: element by element (core.beam.internal_force), vectorised
across elements (core.beam.internal_force_lanes, the step's since 2026-12-25) and as a
banded product over K's diagonals (a candidate for issue 25 item 1, not adopted).

    .venv/bin/python benchmarks/bench_guide_stiffness.py [--repeat 20000] [--rounds 9]

On the paper scene's frame (Δ = 40.5 mm, 2 guides of 60 elements, 366 DOF), for one
displacement vector of the guides' size (random, the fixed DOF zero, scaled to 0.1 mm):
CPU ns per product (the median and the smallest of ``--rounds`` loops of ``--repeat``
calls, the three alternating in each round), the lanes' median ratio to the element loop
round by round, whether the lanes' f is the element loop's bit for bit, and the largest
|difference| of the banded result over the largest |K u|. The banded product sums each
row's terms in another order, so its last bits differ: adopting it would change every
dem-fe history by round-off (a numerics version; the guides' slow histories are chaotic,
docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.core.beam import (  # noqa: E402
    element_lanes,
    internal_force,
    internal_force_lanes,
)
from granchain.models import dem  # noqa: E402
from tests.conftest import make_scene  # noqa: E402


def diagonals(stiffness) -> tuple[np.ndarray, int]:
    """K's diagonals as rows of a (2w + 1, n) array, row w + k holding K[i, i + k] at i."""
    k = stiffness.tocoo()
    width = int(np.abs(k.col - k.row).max())
    n = stiffness.shape[0]
    out = np.zeros((2 * width + 1, n))
    out[k.col - k.row + width, k.row] = k.data
    return out, width


@njit(cache=True)
def banded_product(diag, width, u, f):
    """f -= K u from K's diagonals (each diagonal one vectorisable sweep)."""
    n = u.shape[0]
    for k in range(-width, width + 1):
        row = diag[k + width]
        lo = max(0, -k)
        hi = min(n, n - k)
        for i in range(lo, hi):
            f[i] -= row[i] * u[i + k]


@njit(cache=True)
def _loop_elements(u, elem_nodes, elem, f, repeat):
    for _ in range(repeat):
        f[:] = 0.0
        internal_force(u, elem_nodes, elem, f)


@njit(cache=True)
def _loop_lanes(u, elem_nodes, lanes, f, repeat):
    for _ in range(repeat):
        f[:] = 0.0
        internal_force_lanes(u, elem_nodes, lanes, f)


@njit(cache=True)
def _loop_banded(diag, width, u, f, repeat):
    for _ in range(repeat):
        f[:] = 0.0
        banded_product(diag, width, u, f)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=9)
    args = parser.parse_args(argv)
    scene = make_scene({"solver.model": "dem-fe"}, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, "dem-fe")
    frame = s.frame
    rng = np.random.default_rng(1)
    u = rng.standard_normal(frame.n_dof) * 1e-4 * frame.free
    diag, width = diagonals(frame.stiffness)
    lanes = element_lanes(frame.elem, frame.elem_nodes)
    f_elem = np.zeros(frame.n_dof)
    f_lanes = np.zeros(frame.n_dof)
    f_band = np.zeros(frame.n_dof)
    _loop_elements(u, frame.elem_nodes, frame.elem, f_elem, 1)
    _loop_lanes(u, frame.elem_nodes, lanes, f_lanes, 1)
    _loop_banded(diag, width, u, f_band, 1)
    same = np.array_equal(f_lanes.view(np.uint64), f_elem.view(np.uint64))
    miss = np.abs(f_band - f_elem).max() / np.abs(f_elem).max()
    loops = {"elements": lambda f: _loop_elements(u, frame.elem_nodes, frame.elem, f,
                                                  args.repeat),
             "lanes": lambda f: _loop_lanes(u, frame.elem_nodes, lanes, f, args.repeat),
             "banded": lambda f: _loop_banded(diag, width, u, f, args.repeat)}
    out = {"elements": f_elem, "lanes": f_lanes, "banded": f_band}
    times = {k: [] for k in loops}
    for _ in range(args.rounds):
        for name, loop in loops.items():
            t0 = time.process_time()
            loop(out[name])
            times[name].append((time.process_time() - t0) / args.repeat * 1e9)
    ns = {k: (float(np.median(v)), min(v)) for k, v in times.items()}
    ratio = float(np.median(np.array(times["lanes"]) / np.array(times["elements"])))
    print(f"{frame.n_dof} DOF, {frame.elem.shape[0]} elements, half-bandwidth {width}; "
          f"CPU ns a product, median (least) of {args.rounds} rounds")
    print(f"element by element (core.beam.internal_force): {ns['elements'][0]:.0f} "
          f"({ns['elements'][1]:.0f})")
    print(f"vectorised across elements (core.beam.internal_force_lanes): "
          f"{ns['lanes'][0]:.0f} ({ns['lanes'][1]:.0f}); / element by element {ratio:.3f} "
          f"(median of the rounds' ratios); bit-identical: {same}")
    print(f"banded over K's {2 * width + 1} diagonals: {ns['banded'][0]:.0f} "
          f"({ns['banded'][1]:.0f}); max |difference| / max |K u|: {miss:.1e}")


if __name__ == "__main__":
    main()
