"""dem3d-fe's step against dem-fe's on the paper scene, and where dem3d's time goes
(issue 26: "the cost per step of dem3d-fe on the paper scene ... at most 4 times dem-fe's").

    .venv/bin/python benchmarks/bench_dem3d_step.py [--at 0.35ms] [--repeat 1000] [--rounds 9]
        [--baseline COMMIT] [--pairs 11] [--consistent]

The paper scene in the four-tube holder (Δ = 40.5 mm, 28.2 g, ``guides.tubes_per_side: 2``
at 45 deg, unsettled: the 3-D settle is not built; 21 beads, 4 tubes of 60 elements,
clearance 0: at 0.35 ms half the 84 bead-tube pairs are closed and the open ones are
within a fraction of a micrometre, so most are searched every step). dem3d-fe (core.dem3d
on models.dem3d_setup's arrays) and dem-fe (core.dem2d on models.dem's) are each run from
the placed chain to ``--at`` (inside the impact), at dem-fe's step. From there each part
is timed in a compiled loop of ``--repeat`` calls on a copy of the state (CPU time, the
smallest of ``--rounds``, the parts alternated round by round so both levels see the same
machine):

* dem-fe step, dem3d step: integrate_dem2d / integrate_dem3d for ``--repeat`` steps;
* forces: dem3d_forces at the state (every contact, the tubes' internal force);
* forces, no bead-tube: the same with no tube in ``tube_elems`` (the internal force kept),
  so its difference from ``forces`` is the 84 bead-tube contacts' share;
* forces, frictionless: friction off (the Mindlin-Coulomb share);
* tube internal force: core.beam3d.internal_force_lanes (f -= K u, 240 elements, vectorised
  across elements: the step's), and ", scalar": internal_force (the same floats);
* energy account: dem3d_energy (once per sample in a run);
* closest point: core.tube_contact.closest_point for the 84 pairs (their share of a
  contact), and the Newton iterations per call it takes from the last step's answer.

With ``--baseline COMMIT`` it first runs that commit's kernels (its granchain/core, as
benchmarks/bench_dem_step.py does) and this tree's from the same state, checks whether their
histories and end states are bit-identical (else prints, per array, the largest difference
against the array's largest value), and times their steps in alternating pairs
(the median ratio new / old); the open-pair skip's bookkeeping (``tube_revisit``,
``travel``) is left out of the comparison.

With ``--consistent`` the same scene with ``guides.mass_matrix: consistent`` (core.mass3d:
the tubes' banded factor, the banded solve each step) is run to ``--at`` and its step and
energy account timed beside the lumped ones, in the same alternated rounds, at the same dt,
and the banded solve M^-1 f alone (core.beam.mass_solve on its factor).

A shared, busy machine: compare parts within one run, not across runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import best_cpu  # noqa: E402
from granchain.core.beam import mass_solve  # noqa: E402
from granchain.core.beam3d import E3_X1, internal_force, internal_force_lanes  # noqa: E402
from granchain.core.dem2d import integrate_dem2d  # noqa: E402
from granchain.core.dem3d import (  # noqa: E402
    dem3d_energy,
    dem3d_forces,
    dem3d_work,
    integrate_dem3d,
)
from granchain.core.structs import Dem2dVerletRun, dem2d_histories  # noqa: E402
from granchain.core.structs3d import (  # noqa: E402
    ENERGY3_ENTRIES,
    FLAG3_FRICTION,
    Dem3dRun,
    dem3d_histories,
)
from granchain.core.tube_contact import _local_curve, _to_axes, closest_point  # noqa: E402
from granchain.models import dem  # noqa: E402
from granchain.models.dem3d_setup import holder_setup, placed_state  # noqa: E402
from granchain.scene import impact_energy  # noqa: E402
from granchain.units import to_si  # noqa: E402
from tests.scenes import make_scene  # noqa: E402

HOLDER = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg", "solver.settle": False,
          "solver.model": "dem-fe", "solver.integrator": "verlet"}


def paper_scene(mass_matrix: str = "lumped"):
    return make_scene({**HOLDER, "guides.mass_matrix": mass_matrix}, mass=28.2e-3,
                      offset=40.5e-3, name="bench-dem3d")


def _copy(state):
    return type(state)(*(np.array(a, copy=True) for a in state))


def dem_fe_at(scene, at: float):
    """dem-fe's setup, state at ``at`` and step (as benchmarks/profile_dem_step.py)."""
    s = dem.setup(scene, "dem-fe")
    p = dem.run_plan(scene, s)
    x = dem.initial_state(s)
    dem.at_impact(scene, s, x)
    steps = int(round(at / p.dt))
    run = Dem2dVerletRun(dt=p.dt, n_steps=steps, fast_every=steps + 1, slow_every=steps + 1,
                         energy_scale=impact_energy(scene), energy_tolerance=1e300)
    integrate_dem2d(s.model, x, run, dem2d_histories(1, 1, s.monitor), None, None, None)
    return s, x, p.dt


def dem3d_run(scene, dt: float, n_steps: int, every: int, state=None, setup=None):
    """integrate_dem3d of the placed chain (or ``state``) for ``n_steps``; (setup, state,
    histories). The guard is off (tolerance 1e300): a timing, not a check."""
    setup = holder_setup(scene) if setup is None else setup
    x = placed_state(scene, setup) if state is None else state
    out = dem3d_histories(n_steps // every + 1, n_steps // every + 1, scene.beads.count)
    status, _, _, _ = integrate_dem3d(setup.model, x, Dem3dRun(dt, n_steps, every, every,
                                                            impact_energy(scene), 1e300, 0, 1),
                                   out)
    if status != 0:
        raise SystemExit(f"bench_dem3d_step: dem3d stopped with status {status}")
    return setup, x, out


@njit(cache=True)
def _forces_loop(model, state, repeat, dt, work):
    total = 0.0
    for _ in range(repeat):
        total += dem3d_forces(model, state.pos, state.vel, state.spin, state.vel, state.spin,
                              state.striker[0], state.striker[1], state.striker[1],
                              state.tube_dof, state.tube_vel, state.tube_vel, state, dt, work)
    return total


@njit(cache=True)
def _internal_loop(u, elem_nodes, elem, fg, repeat):
    for _ in range(repeat):
        internal_force(u, elem_nodes, elem, fg)
    return fg[0]


@njit(cache=True)
def _lanes_loop(u, elem_nodes, lanes, fg, repeat):
    for _ in range(repeat):
        internal_force_lanes(u, elem_nodes, lanes, fg)
    return fg[0]


@njit(cache=True)
def _solve_loop(low, loads, repeat):
    b = loads.copy()
    total = 0.0
    for _ in range(repeat):  # each from the same loads (in place, M^-1 would compound)
        b[:] = loads
        mass_solve(low, b)
        total += b[0]
    return total


@njit(cache=True)
def _energy_loop(model, state, work, en, repeat):
    dissipated = np.zeros(4)
    total = 0.0
    for _ in range(repeat):
        dem3d_energy(model, state, work, dissipated, en)
        total += en[0]
    return total


@njit(cache=True)
def _closest_loop(model, state, repeat, q):
    nt = model.tube_elems.shape[0]
    total = 0.0
    for _ in range(repeat):
        for i in range(state.pos.shape[0]):
            s = (state.pos[i, 0], state.pos[i, 1], state.pos[i, 2])
            for t in range(nt):
                k = i * nt + t
                e, xi = closest_point(state.tube_element[k], state.tube_xi[k],
                                      model.tube_elems[t, 0], model.tube_elems[t, 1], s,
                                      state.tube_dof, model.elem_nodes, model.elem, q)
                total += xi
    return total


def newton_iterations(model, before, after) -> tuple[float, int]:
    """Mean and largest count of Newton iterations closest_point takes for each pair at
    ``after``'s bead positions and tube DOF from ``before``'s answers (one step earlier):
    its loop replayed in Python (the same rule: stop once |step| < 1e-6)."""
    from granchain.core.tube_contact import element_dofs

    q = np.zeros(12)
    nt = model.tube_elems.shape[0]
    counts = []
    for i in range(after.pos.shape[0]):
        for t in range(nt):
            k = i * nt + t
            e, xi = int(before.tube_element[k]), float(before.tube_xi[k])
            element_dofs(e, after.tube_dof, model.elem_nodes, model.elem, q)
            row = model.elem[e]
            p = _to_axes(row, tuple(after.pos[i] - row[E3_X1:E3_X1 + 3]))
            n = 0
            for _ in range(8):
                n += 1
                pos, tan, curv = _local_curve(xi, row, q, True)
                r = np.subtract(pos, p)
                g1 = float(np.dot(r, tan))
                gn = float(np.dot(tan, tan))
                g2 = gn + r[1] * curv[1] + r[2] * curv[2]
                g2 = gn if g2 < 0.25 * gn else g2
                step = g1 / g2
                xi = min(1.5, max(-0.5, xi - step))
                if abs(step) < 1e-6:
                    break
            if not 0.0 <= xi <= 1.0:
                n += 100  # walked to a neighbour: counted apart
            counts.append(n)
    c = np.array(counts)
    return float(np.mean(c[c < 100])), int(np.count_nonzero(c >= 100))


def baseline(commit: str, pairs: int, scene, setup, x3, dt: float, n: int) -> None:
    """This tree's dem3d step against ``commit``'s from ``x3``: bit-identity, then timing."""
    import tempfile
    import time

    from benchmarks.bench_law_step import old_core

    with tempfile.TemporaryDirectory() as tmp:
        old_core(commit, Path(tmp))
        import oldcore.dem3d as old_kernel

        def run(kernel):
            x = _copy(x3)
            out = dem3d_histories(n // 50 + 1, n // 50 + 1, scene.beads.count)
            run_ = Dem3dRun(dt, n, 50, 50, impact_energy(scene), 1e300, 0, 1)
            t0 = time.process_time()
            kernel(setup.model, x, run_, out)
            # the open-pair skip's own bookkeeping (tube_revisit, travel) is not compared
            fields = {**out._asdict(), **x._asdict()}
            del fields["tube_revisit"], fields["travel"]
            return time.process_time() - t0, fields

        old, new = run(old_kernel.integrate_dem3d)[1], run(integrate_dem3d)[1]
        differ = [k for k in old if not np.array_equal(old[k], new[k])]
        print(f"{commit} and this tree, {n} steps from the state: histories and end states "
              f"{'bit-identical' if not differ else 'differ in ' + ', '.join(differ)}")
        for k in differ:  # how far: the largest difference against the largest value
            scale = float(np.max(np.abs(old[k]))) or 1.0
            print(f"  {k}: max |new - old| / max |old| = "
                  f"{float(np.max(np.abs(new[k] - old[k]))) / scale:.1e}")
        ratios = []
        for i in range(pairs):
            if i % 2 == 0:
                t_old, t_new = run(old_kernel.integrate_dem3d)[0], run(integrate_dem3d)[0]
            else:
                t_new, t_old = run(integrate_dem3d)[0], run(old_kernel.integrate_dem3d)[0]
            ratios.append(t_new / t_old)
            print(f"  pair {i}: old {t_old / n * 1e9:.0f} ns/step, new {t_new / n * 1e9:.0f} "
                  f"ns/step, ratio {t_new / t_old:.3f}")
        print(f"median ratio new / old: {np.median(ratios):.3f} over {pairs} pairs")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--at", default="0.35 ms")
    parser.add_argument("--repeat", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--baseline", default=None)
    parser.add_argument("--pairs", type=int, default=11)
    parser.add_argument("--consistent", action="store_true",
                        help="also time the step with consistent tube mass")
    a = parser.parse_args()
    at, n = to_si(a.at, "time"), a.repeat
    scene = paper_scene()
    s2, x2, dt = dem_fe_at(scene, at)
    setup, x3, _ = dem3d_run(scene, dt, int(round(at / dt)), int(round(at / dt)))
    model = setup.model
    nb, nd, nt = x3.pos.shape[0], x3.tube_dof.shape[0], model.tube_elems.shape[0]
    before = _copy(x3)
    _, after, _ = dem3d_run(scene, dt, 1, 1, _copy(x3), setup)
    iterations, walks = newton_iterations(model, before, after)
    if a.baseline:
        baseline(a.baseline, a.pairs, scene, setup, x3, dt, 4 * n)

    no_tubes = model._replace(tube_elems=model.tube_elems[:0])
    flags = model.flags.copy()
    flags[FLAG3_FRICTION] = 0
    frictionless = model._replace(flags=flags)
    run2 = Dem2dVerletRun(dt=dt, n_steps=n, fast_every=n + 1, slow_every=n + 1,
                          energy_scale=impact_energy(scene), energy_tolerance=1e300)

    def step2():
        integrate_dem2d(s2.model, _copy(x2), run2, dem2d_histories(1, 1, s2.monitor), None,
                        None, None)

    def step3():
        dem3d_run(scene, dt, n, n + 1, _copy(x3), setup)

    work = dem3d_work(nb, nt, nd)
    fg = np.zeros(nd)
    en = np.zeros(ENERGY3_ENTRIES)
    q = np.zeros(12)
    parts = {
        "dem-fe step": step2,
        "dem3d step": step3,
        "forces": lambda: _forces_loop(model, _copy(x3), n, dt, work),
        "forces, no bead-tube": lambda: _forces_loop(no_tubes, _copy(x3), n, dt, work),
        "forces, frictionless": lambda: _forces_loop(frictionless, _copy(x3), n, dt, work),
        "tube internal force": lambda: _lanes_loop(x3.tube_dof, model.elem_nodes,
                                                   model.elem_lanes, fg, n),
        "tube internal force, scalar": lambda: _internal_loop(x3.tube_dof, model.elem_nodes,
                                                              model.elem, fg, n),
        "energy account": lambda: _energy_loop(model, _copy(x3), work, en, n),
        "closest point (84 pairs)": lambda: _closest_loop(model, _copy(x3), n, q),
    }
    if a.consistent:  # the same scene with consistent tubes, from its own run to --at
        scene_c = paper_scene("consistent")
        setup_c, x3c, _ = dem3d_run(scene_c, dt, int(round(at / dt)), int(round(at / dt)))
        parts["dem3d step, consistent"] = lambda: dem3d_run(scene_c, dt, n, n + 1,
                                                            _copy(x3c), setup_c)
        parts["energy account, consistent"] = lambda: _energy_loop(setup_c.model, _copy(x3c),
                                                                   work, en, n)
        loads = np.where(setup_c.model.inverse_mass > 0.0, 1.0, 0.0)
        parts["banded solve M^-1 f"] = lambda: _solve_loop(setup_c.model.mass_cholesky,
                                                           loads, n)
    for call in parts.values():  # compile
        call()
    times = dict.fromkeys(parts, float("inf"))
    names = list(parts)
    for r in range(a.rounds):  # alternate: each round in the other order
        for name in (names if r % 2 == 0 else names[::-1]):
            times[name] = min(times[name], best_cpu(parts[name], 1) / n * 1e9)
    pairs = nb * nt
    print(f"paper scene in four tubes, Δ = 40.5 mm, 28.2 g, state at {a.at}: {nb} beads, "
          f"{nt} tubes x {model.elem.shape[0] // nt} elements ({nd} DOF), dt = "
          f"{dt * 1e9:.2f} ns; {n} calls per part, CPU time, best of {a.rounds} (ns per call)")
    for name, ns in times.items():
        print(f"  {name:30s} {ns:9.1f}")
    share = times["forces"] - times["forces, no bead-tube"]
    print(f"  {'bead-tube share':30s} {share:9.1f}  ({share / pairs:.1f} per contact)")
    print(f"  {'friction share':30s} {times['forces'] - times['forces, frictionless']:9.1f}")
    rest = times["dem3d step"] - times["forces"]
    print(f"  {'dem3d bookkeeping (the rest)':30s} {rest:9.1f}")
    print(f"  Newton iterations per closest-point call from the last step's answer: "
          f"{iterations:.2f} (walks to a neighbour: {walks} of {pairs})")
    print(f"ratio dem3d / dem-fe step: {times['dem3d step'] / times['dem-fe step']:.2f}")
    if a.consistent:
        print(f"ratio dem3d step consistent / lumped: "
              f"{times['dem3d step, consistent'] / times['dem3d step']:.3f}")


if __name__ == "__main__":
    main()
