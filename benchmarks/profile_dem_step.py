"""Where a dem step's time goes, part by part (issue 25 item 1).

    .venv/bin/python benchmarks/profile_dem_step.py [--level dem-fe] [--offset 40.5mm]
        [--mass 28.2g] [--at 0.5ms] [--repeat 1000] [--rounds 9]

The paper scene (default: Δ = 40.5 mm, 28.2 g, dem-fe, Verlet) is set up, settled and run
to ``--at`` (inside the impact, where the contacts are closed) exactly as
``granchain.models.dem.simulate`` does; from that state each part of the step is timed
alone in a compiled loop of ``--repeat`` calls (CPU time, the smallest of ``--rounds``):

* step: the whole Verlet step (integrate_dem2d for ``--repeat`` steps from the state: keep
  it short, 1000 steps = 0.25 ms, so the contacts stay about those the other parts see);
* forces: dem2d_forces, every contact and the guides' internal forces;
* forces, no bead-guide: the same on a copy of the model with no guide lines (so its
  difference from ``forces`` is the bead-guide contacts' share: search, law, spreading);
* forces, frictionless: the same with friction off (the Mindlin-Coulomb share);
* beam internal: the guides' K u alone as the step takes it (core.beam.internal_force_lanes;
  internal_force in a tree before it), and "beam internal, scalar": internal_force;
* guide acceleration: M^-1 f (lumped: a product; consistent: a banded solve);
* energy account: dem2d_energy as the kernel calls it at each slow sample (skip_open: the
  bead-guide pairs found open with a margin are not searched), and with every pair searched.

The rest of the step (``step`` minus ``forces`` minus ``guide acceleration``) is the
integrator's own bookkeeping: the kicks and drifts, extrema, powers, samples. Each loop
works on a copy of the state, so every part sees the same contacts. A shared, busy
machine: compare parts within one run, not across runs.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

import numpy as np
from numba import njit

# this tree's granchain and tests, whichever is installed
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import best_cpu
from granchain.core.beam import internal_force

try:
    from granchain.core.beam import internal_force_lanes
except ImportError:  # a tree before it (this script copied into an archive)
    internal_force_lanes = None
from granchain.core.dem2d import dem2d_energy, dem2d_forces, guide_acceleration, integrate_dem2d
from granchain.core.structs import (
    ENERGY_ENTRIES,
    FLAG_FRICTION,
    FLAG_LUMPED,
    Dem2dVelocities,
    Dem2dVerletRun,
    chain_laws_state,
    dem2d_histories,
)

try:
    from granchain.core.dem2d import dem2d_work
except ImportError:  # a tree with core.structs' Python twin only
    from granchain.core.structs import dem2d_work
from granchain.models import dem
from granchain.models.base import chain_laws, guide_laws
from granchain.scene import impact_energy
from granchain.units import to_si
from tests.scenes import make_scene


@njit(cache=True)
def _forces_loop(model, state, repeat, dt, work):
    springs = Dem2dVelocities(state.vel, state.spin, state.guide_vel)
    total = 0.0
    for _ in range(repeat):
        total += dem2d_forces(model, state, springs, dt, work)
    return total


@njit(cache=True)
def _internal_loop(u, elem_nodes, elem, fg, repeat):
    for _ in range(repeat):
        internal_force(u, elem_nodes, elem, fg)
    return fg[0]


if internal_force_lanes is not None:
    @njit(cache=True)
    def _lanes_loop(u, elem_nodes, lanes, fg, repeat):
        for _ in range(repeat):
            internal_force_lanes(u, elem_nodes, lanes, fg)
        return fg[0]


@njit(cache=True)
def _acceleration_loop(fg, minv, mchol, lumped, ga, repeat):
    for _ in range(repeat):
        guide_acceleration(fg, minv, mchol, lumped, ga)
    return ga[0]


@njit(cache=True)
def _energy_loop(model, state, work, en, repeat, skip_open):
    total = 0.0
    for _ in range(repeat):
        dem2d_energy(model, state, work, en, None, None, skip_open)
        total += en[0]
    return total


@njit(cache=True)
def _energy_loop_before(model, state, work, en, repeat):
    total = 0.0
    for _ in range(repeat):
        dem2d_energy(model, state, work, en)
        total += en[0]
    return total


# a tree before dem2d_energy's skip_open (timing an older tree side by side: --baseline)
HAS_SKIP = "skip_open" in inspect.signature(dem2d_energy.py_func).parameters


def _copy(state):
    return type(state)(*(np.array(a, copy=True) for a in state))


def mid_impact(level: str, offset: float, mass: float, at: float):
    """(scene, setup, model state at ``at``, run plan) as models.dem.simulate reaches it."""
    scene = make_scene({"solver.integrator": "verlet", "solver.t_end": f"{at * 1e3} ms"},
                       mass=mass, offset=offset, name="profile")
    s = dem.setup(scene, level)
    p = dem.run_plan(scene, s)
    x = dem.initial_state(s)
    laws = chain_laws_state(chain_laws(scene))
    guides = chain_laws_state(guide_laws(scene, s.model.guides.guide_elems.shape[0]))
    if laws is not None or guides is not None:
        raise SystemExit("profile_dem_step: a Hertz scene only")
    if scene.solver.settle and scene.gravity > 0:
        dem.settle(scene, s, x, laws=None, guide_laws=None)
    dem.at_impact(scene, s, x)
    out = dem2d_histories(p.samples["t"], p.samples["t_guide"], s.monitor)
    run = Dem2dVerletRun(dt=p.dt, n_steps=p.steps, fast_every=p.strides["t"],
                         slow_every=p.strides["t_guide"], energy_scale=impact_energy(scene),
                         energy_tolerance=scene.solver.energy_tolerance)
    integrate_dem2d(s.model, x, run, out, None, None, None)
    return scene, s, x, p


def add_scene_options(parser: argparse.ArgumentParser) -> None:
    """The scene and the moment ``mid_impact_of`` reads (shared with step_flops.py)."""
    parser.add_argument("--level", default="dem-fe")
    parser.add_argument("--offset", default="40.5 mm")
    parser.add_argument("--mass", default="28.2 g")
    parser.add_argument("--at", default="0.5 ms")


def mid_impact_of(args: argparse.Namespace):
    """``mid_impact`` of the options ``add_scene_options`` declares."""
    return mid_impact(args.level, to_si(args.offset, "length"), to_si(args.mass, "mass"),
                      to_si(args.at, "time"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_scene_options(parser)
    parser.add_argument("--repeat", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=9)
    a = parser.parse_args()
    scene, s, x, p = mid_impact_of(a)
    model, dt, n = s.model, p.dt, a.repeat
    nb, nd = x.pos.shape[0], x.guide_dof.shape[0]
    no_guides = model._replace(guides=model.guides._replace(
        guide_elems=model.guides.guide_elems[:0]))
    flags = model.flags.copy()
    flags[FLAG_FRICTION] = 0
    frictionless = model._replace(flags=flags)
    run = Dem2dVerletRun(dt=dt, n_steps=n, fast_every=n + 1, slow_every=n + 1,
                         energy_scale=impact_energy(scene), energy_tolerance=1e300)

    def step():
        out = dem2d_histories(1, 1, s.monitor)
        integrate_dem2d(model, _copy(x), run, out, None, None, None)

    # the K u's lanes table is the work's (a tree before it: dem2d_work(nb, nd))
    work = (dem2d_work(nb, nd, model.guides) if internal_force_lanes is not None
            else dem2d_work(nb, nd))
    fg = np.zeros(nd)
    ga = np.zeros(nd)
    en = np.zeros(ENERGY_ENTRIES)
    g = model.guides
    lumped = bool(model.flags[FLAG_LUMPED])
    parts = {
        "step": step,
        "forces": lambda: _forces_loop(model, _copy(x), n, dt, work),
        "forces, no bead-guide": lambda: _forces_loop(no_guides, _copy(x), n, dt, work),
        "forces, frictionless": lambda: _forces_loop(frictionless, _copy(x), n, dt, work),
        "beam internal": (
            (lambda: _lanes_loop(x.guide_dof, g.elem_nodes, work.guide_lanes, fg, n))
            if internal_force_lanes is not None
            else (lambda: _internal_loop(x.guide_dof, g.elem_nodes, g.elem, fg, n))),
        "beam internal, scalar": lambda: _internal_loop(x.guide_dof, g.elem_nodes, g.elem,
                                                        fg, n),
        "guide acceleration": lambda: _acceleration_loop(
            fg, g.inverse_mass_diagonal, g.mass_cholesky, lumped, ga, n),
        "energy account, every pair": (
            (lambda: _energy_loop(model, _copy(x), work, en, n, False)) if HAS_SKIP
            else (lambda: _energy_loop_before(model, _copy(x), work, en, n))),
        "energy account": (
            (lambda: _energy_loop(model, _copy(x), work, en, n, True)) if HAS_SKIP
            else (lambda: _energy_loop_before(model, _copy(x), work, en, n))),
    }
    for call in parts.values():  # compile
        call()
    times = {name: best_cpu(call, a.rounds) / n * 1e9 for name, call in parts.items()}
    print(f"{a.level}, Δ = {a.offset}, {a.mass}, state at {a.at}: {nb} beads, {nd} guide DOF, "
          f"{n} calls per part, CPU time, best of {a.rounds} (ns per call)")
    for name, ns in times.items():
        print(f"  {name:27s} {ns:9.1f}")
    rest = times["step"] - times["forces"] - times["guide acceleration"]
    print(f"  {'bookkeeping (the rest)':27s} {rest:9.1f}")
    print(f"  {'bead-guide share':27s} {times['forces'] - times['forces, no bead-guide']:9.1f}")
    print(f"  {'friction share':27s} {times['forces'] - times['forces, frictionless']:9.1f}")


if __name__ == "__main__":
    main()
