"""The tubes' internal force (core.beam3d.internal_force, f -= K u; 4.2 of dem3d-fe's 13.9 µs
step on the paper scene, docs/performance.md "Issue 26: the dem3d-fe step") against two
rewrites, timed alternately in one process on the paper holder's 240 elements
(configs/holder3d.yaml at 40.5 mm):

    .venv/bin/python benchmarks/bench_tube_internal_force.py [--rounds 7] [--repeat 20000]

* carried: each node shared by consecutive elements of a tube gets both elements' loads in
  one store (no store-to-load chain between elements), bit-identical to the kernel's;
* dense: each element's 12 x 12 stiffness in nodal-frame DOF, precomputed (T^T k T), and a
  plain matrix-vector product (144 multiply-adds against the kernel's ~100 on its structure),
  equal to round-off;
* lanes: core.beam3d.internal_force_lanes, the element table as structure of arrays and the
  loads vectorised across elements, bit-identical (adopted: dem3d_forces calls it).

Prints each variant's time per call (median and least over the rounds) and its ratio to the
kernel's, pairwise. Carried and dense are not adopted (docs/performance.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from granchain.config import load_config
from granchain.core.beam3d import (
    E3_T1,
    E3_T2,
    element_end_loads,
    element_lanes,
    internal_force,
    internal_force_lanes,
)
from granchain.core.fused import fma
from granchain.models.dem3d_setup import holder_setup


@njit(cache=False, inline="always")
def _back(row, c, b0, b1, b2):
    return (fma(row[c], b0, fma(row[c + 3], b1, row[c + 6] * b2)),
            fma(row[c + 1], b0, fma(row[c + 4], b1, row[c + 7] * b2)),
            fma(row[c + 2], b0, fma(row[c + 5], b1, row[c + 8] * b2)))

@njit(cache=False)
def carried(u, elem_nodes, elem, f):
    """internal_force with a node shared by elements e and e + 1 stored once, both loads
    subtracted in the kernel's order."""
    ne = elem_nodes.shape[0]
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0  # node n1's pending contributions from the element before
    carry = False
    for e in range(ne):
        row = elem[e]
        n1 = 6 * elem_nodes[e, 0]
        n2 = 6 * elem_nodes[e, 1]
        axial, twist, shear_y, shear_z, my1, mz1, my2, mz2 = element_end_loads(row, u, n1, n2)
        a0, a1, a2 = _back(row, E3_T1, axial, shear_y, shear_z)
        a3, a4, a5 = _back(row, E3_T1, twist, my1, mz1)
        if carry:
            f[n1] = f[n1] - c0 - a0
            f[n1 + 1] = f[n1 + 1] - c1 - a1
            f[n1 + 2] = f[n1 + 2] - c2 - a2
            f[n1 + 3] = f[n1 + 3] - c3 - a3
            f[n1 + 4] = f[n1 + 4] - c4 - a4
            f[n1 + 5] = f[n1 + 5] - c5 - a5
        else:
            f[n1] -= a0
            f[n1 + 1] -= a1
            f[n1 + 2] -= a2
            f[n1 + 3] -= a3
            f[n1 + 4] -= a4
            f[n1 + 5] -= a5
        c0, c1, c2 = _back(row, E3_T2, -axial, -shear_y, -shear_z)
        c3, c4, c5 = _back(row, E3_T2, -twist, my2, mz2)
        carry = e + 1 < ne and elem_nodes[e + 1, 0] == elem_nodes[e, 1]
        if not carry:
            f[n2] -= c0
            f[n2 + 1] -= c1
            f[n2 + 2] -= c2
            f[n2 + 3] -= c3
            f[n2 + 4] -= c4
            f[n2 + 5] -= c5

@njit(cache=False)
def dense(u, elem_nodes, ke, f):
    """f -= K u from the precomputed nodal-frame element matrices ``ke``."""
    for e in range(elem_nodes.shape[0]):
        n1 = 6 * elem_nodes[e, 0]
        n2 = 6 * elem_nodes[e, 1]
        k = ke[e]
        for i in range(6):
            s1 = 0.0
            s2 = 0.0
            for j in range(6):
                s1 += k[i, j] * u[n1 + j] + k[i, 6 + j] * u[n2 + j]
                s2 += k[6 + i, j] * u[n1 + j] + k[6 + i, 6 + j] * u[n2 + j]
            f[n1 + i] -= s1
            f[n2 + i] -= s2


@njit(cache=False)
def lanes(u, elem_nodes, table, f):
    internal_force_lanes(u, elem_nodes, table, f)


@njit(cache=False)
def _repeat(fn, u, elem_nodes, table, f, reps):
    for _ in range(reps):
        fn(u, elem_nodes, table, f)


def _dense_matrices(model) -> np.ndarray:
    """(n_el, 12, 12): each element's K in nodal-frame DOF, column by column from the
    kernel's own internal force on unit displacements."""
    n = model.inverse_mass.size
    out = np.zeros((model.elem_nodes.shape[0], 12, 12))
    for e in range(out.shape[0]):
        nodes = model.elem_nodes[e:e + 1]
        a, b = 6 * nodes[0, 0], 6 * nodes[0, 1]
        for j in range(12):
            unit = np.zeros(n)
            unit[(a if j < 6 else b) + j % 6] = 1.0
            f = np.zeros(n)
            internal_force(unit, nodes, model.elem[e:e + 1], f)
            out[e, :6, j], out[e, 6:, j] = -f[a:a + 6], -f[b:b + 6]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--repeat", type=int, default=20000)
    args = parser.parse_args()
    scene = next(s for s in load_config("configs/holder3d.yaml").scenes if s.offset > 0)
    model = holder_setup(scene).model
    n = model.inverse_mass.size
    u = np.random.default_rng(1).standard_normal(n) * 1e-5
    ke = _dense_matrices(model)
    variants = {"kernel": (internal_force, model.elem), "carried": (carried, model.elem),
                "dense": (dense, ke),
                "lanes": (lanes, element_lanes(model.elem, model.elem_nodes))}
    out = {name: np.zeros(n) for name in variants}
    for name, (fn, table) in variants.items():
        fn(u, model.elem_nodes, table, out[name])
    ref = out["kernel"]
    print(f"{model.elem_nodes.shape[0]} elements; carried bit-identical: "
          f"{np.array_equal(out['carried'], ref)}; lanes bit-identical: "
          f"{np.array_equal(out['lanes'], ref)}; dense within "
          f"{np.abs(out['dense'] - ref).max() / np.abs(ref).max():.1e} of the largest load")
    for name, (fn, table) in variants.items():
        _repeat(fn, u, model.elem_nodes, table, out[name], 10)
    times = {name: [] for name in variants}
    for _ in range(args.rounds):
        for name, (fn, table) in variants.items():
            start = time.perf_counter()
            _repeat(fn, u, model.elem_nodes, table, out[name], args.repeat)
            times[name].append((time.perf_counter() - start) / args.repeat * 1e6)
    base = np.array(times["kernel"])
    for name, t in times.items():
        print(f"{name:8s} {np.median(t):.3f} us a call (least {min(t):.3f}); "
              f"/ kernel {np.median(np.array(t) / base):.3f}")


if __name__ == "__main__":
    main()
