"""granchain benchmarks (``make bench``): cost per step, scaling, baselines, end-to-end sweeps.

Every ratio is measured side by side in this one process run, each time under the rule of
benchmarks/timing.py (best of at least 5 calls and of as many as fit in 1 s), because
shared machines are noisy. Prints a markdown report (docs/performance.md quotes it)
and writes it to benchmarks/last_run.md.

    .venv/bin/python benchmarks/run.py [--quick] [--skip-sweep]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.chain1d_baselines import minimal_numba, solve_ivp_rk45  # noqa: E402
from benchmarks.timing import best_of  # noqa: E402
from granchain.core.chain1d import integrate_chain1d  # noqa: E402
from granchain.core.structs import Chain1dFixedSteps, Chain1dState, chain1d_samples  # noqa: E402
from granchain.models import chain1d  # noqa: E402
from granchain.models.base import run_plan  # noqa: E402
from tests.scenes import make_scene, with_solver  # noqa: E402

# rtol grid of both adaptive RK45/DOPRI5 implementations: each is taken at its cheapest
# setting that meets 1e-4 in peak force, from the same candidates
RTOLS = (1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6, 1e-7, 1e-8)
LINES: list[str] = []


def say(line: str = "") -> None:
    print(line, flush=True)
    LINES.append(line)




def kernel_inputs(sc):
    chain = chain1d.build_chain(sc)
    state = chain1d.initial_state(sc, chain)
    plan = run_plan(sc)  # the level's own dt, t_end and samples (models/chain1d_plan.py)
    dt, every, n_steps, n_samples = plan.dt, plan.strides["t"], plan.steps, plan.samples["t"]
    return chain, state, dt, every, n_steps, n_samples


def _kernel_pair(n: int) -> tuple[int, float, float]:
    """ns per step per body of the chain1d kernel and of the minimal loop, n beads."""
    sc = make_scene({"beads.count": n}, mass=28.2e-3, name="bench")
    chain, state, dt, every, n_steps, _ = kernel_inputs(sc)
    n_steps = min(n_steps, 200_000 // max(1, n // 21))
    n_samples = n_steps // every + 1
    z0, v0 = state
    nb = z0.size
    samples = chain1d_samples(n_samples, nb)
    out = np.zeros(n_samples)
    run = Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=every, energy_scale=1.0,
                            energy_tolerance=1e9)

    def full():
        integrate_chain1d(chain, Chain1dState(z0.copy(), v0.copy()), run, samples)

    def minimal():
        minimal_numba(z0.copy(), v0.copy(), chain.mass, chain.contact_length, chain.hertz_coef,
                      chain.tsuji_coef, chain.gravity, dt, n_steps, every, out)

    full(), minimal()  # compile or load the cache first
    t_full, t_min = best_of(full), best_of(minimal)
    per = 1e9 / (n_steps * nb)
    return n_steps, t_full * per, t_min * per


def bench_chain1d_vs_minimal() -> None:
    say("## chain1d kernel against a minimal hand-written numba loop")
    say()
    say("| beads | steps | chain1d ns/step/body | minimal ns/step/body | ratio |")
    say("|---|---|---|---|---|")
    for n in (21, 210, 2100):
        n_steps, full, minimal = _kernel_pair(n)
        say(f"| {n} | {n_steps} | {full:.2f} | {minimal:.2f} | {full / minimal:.2f} |")
    say()


def bench_solve_ivp() -> None:
    say("## chain1d against numpy + scipy.integrate.solve_ivp (RK45) at equal accuracy")
    say()
    sc = make_scene({}, mass=28.2e-3, name="bench")
    ref = chain1d.simulate(with_solver(sc, integrator="dopri5", rtol=1e-11))
    f_ref = ref.histories["sensor_force"]
    peak_ref = f_ref.max()
    t = ref.histories["t"]
    chain = chain1d.build_chain(sc)
    state = chain1d.initial_state(sc, chain)
    chosen = None
    for rtol in RTOLS:
        f, nfev = solve_ivp_rk45(chain, state, t[-1], t, rtol, 1e-12)
        err = abs(f.max() / peak_ref - 1)
        if err <= 1e-4:
            chosen = (rtol, err, nfev)
            break
    assert chosen is not None, "solve_ivp never reached 1e-4 in peak force"
    rtol, err_ivp, nfev = chosen

    def ivp():
        solve_ivp_rk45(chain, state, t[-1], t, rtol, 1e-12)

    def cheapest(variants):
        """The fastest granchain setting whose peak force is within 1e-4 of the reference."""
        best = None
        for label, s in variants:
            res = chain1d.simulate(s)
            err = abs(res.histories["sensor_force"].max() / peak_ref - 1)
            if err > 1e-4:
                continue
            wall = best_of(lambda s=s: chain1d.simulate(s))
            if best is None or wall < best[2]:
                best = (label, err, wall, res)
        return best

    verlet = cheapest([(f"Verlet dt_safety {f:g}", with_solver(sc, dt_safety=f))
                       for f in (1, 2, 4, 8, 16, 32)])
    ti = cheapest([(f"Takahashi-Imada dt_safety {f:g}",
                    with_solver(sc, integrator="takahashi_imada", dt_safety=f))
                   for f in (4, 8, 16, 24)])
    dopri = cheapest([(f"DOPRI5 rtol {r:g}", with_solver(sc, integrator="dopri5", rtol=r))
                      for r in RTOLS])
    default_wall = best_of(lambda: chain1d.simulate(sc))
    default = chain1d.simulate(sc)
    err_default = abs(default.histories["sensor_force"].max() / peak_ref - 1)
    t_ivp = best_of(ivp)
    say(f"Scene: paper chain, M = 28.2 g, t_end = {t[-1] * 1e3:.2f} ms, 1 MHz output; "
        "reference DOPRI5 rtol 1e-11. Each row is the cheapest setting of that "
        "implementation whose peak force is within 1e-4 of the reference (wall time of a "
        "whole run, best of repeats).")
    say()
    say("| implementation | setting | peak-force error | wall time (s) | vs solve_ivp |")
    say("|---|---|---|---|---|")
    say(f"| solve_ivp RK45 (numpy RHS) | rtol {rtol:g}, {nfev} RHS calls | {err_ivp:.1e} | "
        f"{t_ivp:.4f} | 1 |")
    for label, err, wall, res in (verlet, ti, dopri):
        say(f"| granchain chain1d | {label}, {res.n_steps} steps | {err:.1e} | {wall:.5f} | "
            f"{t_ivp / wall:.0f}x faster |")
    say(f"| granchain chain1d, defaults | Verlet dt {default.dt:.3g} s, {default.n_steps} steps "
        f"| {err_default:.1e} | {default_wall:.5f} | {t_ivp / default_wall:.0f}x faster |")
    say()
    t_ours = min(verlet[2], ti[2], dopri[2])
    say(f"Speed-up at equal or better accuracy: **{t_ivp / t_ours:.0f}x**.")
    say()


def bench_sweeps(quick: bool) -> None:
    say("## End-to-end sweeps (`granchain sweep`), cold and warm numba cache")
    say()
    exe = str(ROOT / ".venv" / "bin" / "granchain")
    configs = ["configs/straight.yaml"] + ([] if quick else ["configs/paper.yaml"])
    say("| config | workers | cache | wall time (s) |")
    say("|---|---|---|---|")
    for cfg in configs:
        cache = tempfile.mkdtemp(prefix="gc-numba-")
        for workers, label in ((2, "cold"), (2, "warm"), (1, "warm")):
            out = tempfile.mkdtemp(prefix="gc-bench-")
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            t0 = time.perf_counter()
            subprocess.run([exe, "sweep", cfg, "-o", f"{out}/s.h5", "-j", str(workers)],
                           cwd=ROOT, env=env, check=True, capture_output=True)
            say(f"| {cfg} | {workers} | {label} | {time.perf_counter() - t0:.1f} |")
            shutil.rmtree(out)
        shutil.rmtree(cache)
    say()


def bench_dem_scaling() -> None:
    from benchmarks.bench_dem_fe import scaling

    say("## dem-fe cost per step against bead count")
    say()
    say("Δ = 40.5 mm, guides.elements auto (3 (N - 1) per guide, 60 at 21 beads), no gravity")
    say("and no settle (a long curved chain in PTFE guides buckles under its own weight),")
    say("0.2 ms of simulated time; kernel time per step under the timing rule (lumped, and")
    say("consistent mass). Setup, likewise: the geometry, then frame + eigen (sparse K and M,")
    say("the first bending mode of each guide by eigsh, Irons' bound, the mass factor).")
    say()
    for line in scaling((21, 210, 2100)):
        say(line)
    say()


def bench_dem() -> None:
    script = ROOT / "benchmarks" / "bench_dem_fe.py"
    if not script.exists():
        say("## dem2d / dem-fe: benchmarks/bench_dem_fe.py not present")
        return
    say("## dem2d and dem-fe cost per step (benchmarks/bench_dem_fe.py)")
    say()
    out = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                         text=True, check=False)
    for line in out.stdout.strip().splitlines():
        say(line)
    if out.returncode:
        say(f"(failed: {out.stderr.strip().splitlines()[-1] if out.stderr else out.returncode})")
    say()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="straight sweeps only")
    ap.add_argument("--skip-sweep", action="store_true")
    args = ap.parse_args()
    say(f"# granchain benchmarks, {time.strftime('%Y-%m-%d %H:%M')}")
    say()
    say(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}. Command: `.venv/bin/python benchmarks/run.py"
        f"{' --quick' if args.quick else ''}`.")
    say()
    bench_chain1d_vs_minimal()
    bench_solve_ivp()
    bench_dem()
    bench_dem_scaling()
    if not args.skip_sweep:
        bench_sweeps(args.quick)
    (ROOT / "benchmarks" / "last_run.md").write_text("\n".join(LINES) + "\n")


if __name__ == "__main__":
    main()
