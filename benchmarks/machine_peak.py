"""This machine's floating-point peak and memory bandwidth, as numba reaches them (issue 25
item 6).

    .venv/bin/python benchmarks/machine_peak.py [--rounds 5]

Each kernel is timed in CPU time, the best of ``--rounds`` (a shared machine: the best is
the least disturbed), after a compiling call:

* scalar mul-add, one dependent chain (x = a x + b): latency-bound; its time per multiply-add
  over the two instructions' latency gives the clock (Zen 3: mulsd and addsd 3 cycles each);
* scalar mul-add, 12 independent chains: throughput-bound (numba's default IEEE mode: no
  FMA contraction, so a multiply and an add);
* the same vectorised over an L1-resident array (each element 12 independent chains of 4
  updates in registers: enough in flight to fill the pipes): v = a v + b in numba's default
  IEEE mode (a vmulpd and a vaddpd; fastmath would fold the linear chains away), and
  v = a v^2 + b (nothing to fold) in IEEE mode and with fastmath (FMA contraction);
* a dot product: the default keeps the IEEE order (one dependent add chain, not
  vectorised), fastmath reassociates and vectorises it;
* division and square root: dependent (latency) and independent (throughput), scalar and
  over an array;
* a triad a = b + s c over arrays larger than the last-level cache (streaming DRAM
  bandwidth, bytes read and written counted: 24 B an element, write-allocate not
  counted) and over L1-resident arrays.

The CPU model and its vector flags are read from /proc/cpuinfo.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.timing import best_cpu  # noqa: E402

N_SCALAR = 20_000_000
L1_LEN = 1024  # 3 arrays x 8 KB: within a 32 KB L1d
DRAM_LEN = 16_000_000  # 3 arrays x 128 MB: beyond a 32 MB L3
ARRAY_FLOPS = 11 + 12 * 4 * 2 + 11  # array_muladd: set-up adds, 4 rounds of 12, the sum
SQUARE_FLOPS = 11 + 12 * 4 * 3 + 11  # array_square: the same with 3 flops an update


@njit(cache=True)
def chain_dependent(n, a, b):
    x = 1.0
    for _ in range(n):
        x = a * x + b
    return x


@njit(cache=True)
def chain_independent(n, a, b):
    """12 chains: 12 mul-adds of 3 + 3 cycles in flight fill 2 multiply and 2 add pipes
    (16 would spill out of the 16 registers)."""
    x0 = 1.0 + 0.0
    x1 = 1.0 + 0.1
    x2 = 1.0 + 0.2
    x3 = 1.0 + 0.3
    x4 = 1.0 + 0.4
    x5 = 1.0 + 0.5
    x6 = 1.0 + 0.6
    x7 = 1.0 + 0.7
    x8 = 1.0 + 0.8
    x9 = 1.0 + 0.9
    x10 = 1.0 + 1.0
    x11 = 1.0 + 1.1
    for _ in range(n):
        x0 = a * x0 + b
        x1 = a * x1 + b
        x2 = a * x2 + b
        x3 = a * x3 + b
        x4 = a * x4 + b
        x5 = a * x5 + b
        x6 = a * x6 + b
        x7 = a * x7 + b
        x8 = a * x8 + b
        x9 = a * x9 + b
        x10 = a * x10 + b
        x11 = a * x11 + b
    return (x0 + x1 + x2 + x3 + x4 + x5
            + x6 + x7 + x8 + x9 + x10 + x11)


def _array_muladd(fastmath):
    """12 chains of v = a v + b an element (fastmath folds them: IEEE only)."""
    @njit(fastmath=fastmath)  # not cached: variants share a source line, so a cache entry
    def kernel(x, y, repeat, a, b):
        for _ in range(repeat):
            for i in range(x.shape[0]):
                v0 = x[i]
                v1 = v0 + 1.00
                v2 = v0 + 2.00
                v3 = v0 + 3.00
                v4 = v0 + 4.00
                v5 = v0 + 5.00
                v6 = v0 + 6.00
                v7 = v0 + 7.00
                v8 = v0 + 8.00
                v9 = v0 + 9.00
                v10 = v0 + 10.00
                v11 = v0 + 11.00
                for _r in range(4):
                    v0 = a * v0 + b
                    v1 = a * v1 + b
                    v2 = a * v2 + b
                    v3 = a * v3 + b
                    v4 = a * v4 + b
                    v5 = a * v5 + b
                    v6 = a * v6 + b
                    v7 = a * v7 + b
                    v8 = a * v8 + b
                    v9 = a * v9 + b
                    v10 = a * v10 + b
                    v11 = a * v11 + b
                y[i] = (((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7))
                        + ((v8 + v9) + (v10 + v11)))
        return y[0]
    return kernel

def _array_square(fastmath):
    """12 chains of v = a v^2 + b an element: nothing to fold, fastmath or not."""
    @njit(fastmath=fastmath)  # not cached: variants share a source line, so a cache entry
    def kernel(x, y, repeat, a, b):
        for _ in range(repeat):
            for i in range(x.shape[0]):
                v0 = x[i]
                v1 = v0 + 0.05
                v2 = v0 + 0.10
                v3 = v0 + 0.15
                v4 = v0 + 0.20
                v5 = v0 + 0.25
                v6 = v0 + 0.30
                v7 = v0 + 0.35
                v8 = v0 + 0.40
                v9 = v0 + 0.45
                v10 = v0 + 0.50
                v11 = v0 + 0.55
                for _r in range(4):
                    v0 = v0 * v0 * a + b
                    v1 = v1 * v1 * a + b
                    v2 = v2 * v2 * a + b
                    v3 = v3 * v3 * a + b
                    v4 = v4 * v4 * a + b
                    v5 = v5 * v5 * a + b
                    v6 = v6 * v6 * a + b
                    v7 = v7 * v7 * a + b
                    v8 = v8 * v8 * a + b
                    v9 = v9 * v9 * a + b
                    v10 = v10 * v10 * a + b
                    v11 = v11 * v11 * a + b
                y[i] = (((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7))
                        + ((v8 + v9) + (v10 + v11)))
        return y[0]
    return kernel

array_muladd = _array_muladd(False)
array_square = _array_square(False)
array_square_fast = _array_square(True)


def _dot(fastmath):
    @njit(fastmath=fastmath)  # not cached: see _array_muladd
    def kernel(x, y, repeat):
        total = 0.0
        for _ in range(repeat):
            for i in range(x.shape[0]):
                total += x[i] * y[i]
        return total
    return kernel


dot = _dot(False)
dot_fast = _dot(True)


@njit(cache=True)
def div_dependent(n, a):
    x = 1.5
    for _ in range(n):
        x = a / x
    return x


@njit(cache=True)
def div_independent(n, a):
    x0 = 1.1
    x1 = 1.2
    x2 = 1.3
    x3 = 1.4
    for _ in range(n):
        x0 = a / x0
        x1 = a / x1
        x2 = a / x2
        x3 = a / x3
    return x0 + x1 + x2 + x3


@njit(cache=True)
def sqrt_dependent(n, a):
    x = 1.5
    for _ in range(n):
        x = np.sqrt(x + a)
    return x


@njit(cache=True)
def sqrt_independent(n, a):
    x0 = 1.1
    x1 = 1.2
    x2 = 1.3
    x3 = 1.4
    for _ in range(n):
        x0 = np.sqrt(x0 + a)
        x1 = np.sqrt(x1 + a)
        x2 = np.sqrt(x2 + a)
        x3 = np.sqrt(x3 + a)
    return x0 + x1 + x2 + x3


@njit(cache=True)
def array_div(x, y, repeat, a):
    for _ in range(repeat):
        for i in range(x.shape[0]):
            y[i] = a / x[i]
    return y[0]


@njit(cache=True)
def array_sqrt(x, y, repeat):
    for _ in range(repeat):
        for i in range(x.shape[0]):
            y[i] = np.sqrt(x[i])
    return y[0]


@njit(cache=True)
def triad(a, b, c, s, repeat):
    for _ in range(repeat):
        for i in range(a.shape[0]):
            a[i] = b[i] + s * c[i]
    return a[0]


def best(rounds: int, call) -> float:
    call()  # compile, warm the caches
    return best_cpu(call, rounds)


def cpu() -> tuple[str, list[str]]:
    text = Path("/proc/cpuinfo").read_text()
    model = next((ln.split(":", 1)[1].strip() for ln in text.splitlines()
                  if ln.startswith("model name")), "?")
    flags = next((ln.split(":", 1)[1].split() for ln in text.splitlines()
                  if ln.startswith("flags")), [])
    family = next((ln.split(":", 1)[1].strip() for ln in text.splitlines()
                   if ln.startswith("cpu family")), "?")
    number = next((ln.split(":", 1)[1].strip() for ln in text.splitlines()
                   if ln.startswith("model\t")), "?")
    vector = [f for f in flags if f in ("sse2", "avx", "fma", "avx2") or f.startswith("avx512")]
    return f"{model} (family {family}, model {number})", vector


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    a = parser.parse_args()
    r = a.rounds
    model, vector = cpu()
    print(f"CPU: {model}; vector flags: {' '.join(vector)}; no AVX-512: "
          f"{not any(f.startswith('avx512') for f in vector)}; load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    n = N_SCALAR
    rows = []
    t_dep = best(r, lambda: chain_dependent(n, 0.999999, 1e-7))
    ns_dep = t_dep / n * 1e9
    clock = 6.0 / ns_dep  # GHz: mulsd + addsd, 3 + 3 cycles a dependent mul-add
    rows.append(("scalar mul-add, one dependent chain", 2 * n / t_dep,
                 f"{ns_dep:.3f} ns a mul-add"))
    t = best(r, lambda: chain_independent(n // 2, 0.999999, 1e-7))
    rows.append(("scalar mul-add, 12 independent chains", 24 * (n // 2) / t, ""))
    x = np.random.default_rng(1).uniform(1.0, 2.0, L1_LEN)
    y = np.zeros(L1_LEN)
    rep = n // L1_LEN
    per = ARRAY_FLOPS
    t = best(r, lambda: array_muladd(x, y, rep // 4, 0.999999, 1e-7))
    rows.append(("array mul-add, 12 chains an element, IEEE", per * L1_LEN * (rep // 4) / t, ""))
    sq = SQUARE_FLOPS * L1_LEN * (rep // 4)
    t = best(r, lambda: array_square(x, y, rep // 4, 0.25, 0.5))
    rows.append(("array a v^2 + b, 12 chains an element, IEEE", sq / t, "2 vmulpd + vaddpd"))
    t = best(r, lambda: array_square_fast(x, y, rep // 4, 0.25, 0.5))
    rows.append(("array a v^2 + b, 12 chains, fastmath", sq / t, "vmulpd + vfmadd"))
    t = best(r, lambda: dot(x, y, rep))
    rows.append(("dot product, IEEE (one add chain)", 2 * L1_LEN * rep / t, ""))
    t = best(r, lambda: dot_fast(x, y, rep))
    rows.append(("dot product, fastmath (reassociated)", 2 * L1_LEN * rep / t, ""))
    print(f"clock from the dependent chain (3 + 3 cycles a mul-add): {clock:.2f} GHz")
    print(f"  {'kernel':48s} {'GFLOP/s':>8s} {'flop/cycle':>10s}")
    for name, rate, note in rows:
        print(f"  {name:48s} {rate / 1e9:8.2f} {rate / 1e9 / clock:10.2f}  {note}")
    nd = n // 4
    print(f"  {'division and square root':48s} {'ns/op':>8s} {'cycles/op':>10s}")
    for name, call, ops in (
            ("div, dependent (latency)", lambda: div_dependent(nd, 1.7), nd),
            ("div, 4 independent (throughput)", lambda: div_independent(nd, 1.7), 4 * nd),
            ("div over an array (IEEE)", lambda: array_div(x, y, nd // L1_LEN, 1.7),
             (nd // L1_LEN) * L1_LEN),
            ("sqrt(x + a), dependent (latency, add incl.)", lambda: sqrt_dependent(nd, 0.3), nd),
            ("sqrt(x + a), 4 independent (throughput)", lambda: sqrt_independent(nd, 0.3),
             4 * nd),
            ("sqrt over an array (IEEE)", lambda: array_sqrt(x, y, nd // L1_LEN),
             (nd // L1_LEN) * L1_LEN)):
        t = best(r, call)
        print(f"  {name:48s} {t / ops * 1e9:8.3f} {t / ops * 1e9 * clock:10.2f}")
    print(f"  {'triad a = b + s c (24 B an element)':48s} {'GB/s':>8s} {'B/cycle':>10s}")
    for name, length, rounds in (("L1-resident, 3 x 8 KB", L1_LEN, r),
                                 ("DRAM, 3 x 128 MB", DRAM_LEN, max(2, r // 2))):
        aa, bb, cc = np.zeros(length), np.ones(length), np.full(length, 2.0)
        rep = max(1, 40_000_000 // length)
        t = best(rounds, lambda aa=aa, bb=bb, cc=cc, rep=rep: triad(aa, bb, cc, 0.5, rep))
        bw = 24 * length * rep / t
        print(f"  {name:48s} {bw / 1e9:8.2f} {bw / 1e9 / clock:10.2f}")


if __name__ == "__main__":
    main()
