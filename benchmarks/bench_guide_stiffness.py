"""The guides' K u two ways: element by element (core.beam.internal_force, the kernels') and
as a banded product over K's diagonals (a candidate for issue 25 item 1: it vectorises).

    .venv/bin/python benchmarks/bench_guide_stiffness.py [--repeat 20000] [--rounds 9]

On the paper scene's frame (Δ = 40.5 mm, 2 guides of 60 elements, 366 DOF), for one
displacement vector of the guides' size (random, the fixed DOF zero, scaled to 0.1 mm):
CPU ns per product (the smallest of ``--rounds`` loops of ``--repeat`` calls, the two
alternating), and the largest |difference| of the two results over the largest |K u|. The
banded product sums each row's terms in another order, so its last bits differ: adopting
it changes every dem-fe history by round-off (a numerics version; the guides' slow
histories are chaotic, docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.core.beam import internal_force  # noqa: E402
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
    f_elem = np.zeros(frame.n_dof)
    f_band = np.zeros(frame.n_dof)
    _loop_elements(u, frame.elem_nodes, frame.elem, f_elem, 1)
    _loop_banded(diag, width, u, f_band, 1)
    miss = np.abs(f_band - f_elem).max() / np.abs(f_elem).max()
    best = {"elements": np.inf, "banded": np.inf}
    for _ in range(args.rounds):
        t0 = time.process_time()
        _loop_elements(u, frame.elem_nodes, frame.elem, f_elem, args.repeat)
        best["elements"] = min(best["elements"], time.process_time() - t0)
        t0 = time.process_time()
        _loop_banded(diag, width, u, f_band, args.repeat)
        best["banded"] = min(best["banded"], time.process_time() - t0)
    ns = {k: v / args.repeat * 1e9 for k, v in best.items()}
    print(f"{frame.n_dof} DOF, {frame.elem.shape[0]} elements, half-bandwidth {width}")
    print(f"element by element (core.beam.internal_force): {ns['elements']:.0f} ns")
    print(f"banded over K's {2 * width + 1} diagonals: {ns['banded']:.0f} ns "
          f"({ns['elements'] / ns['banded']:.2f}x)")
    print(f"max |difference| / max |K u|: {miss:.1e}")


if __name__ == "__main__":
    main()
