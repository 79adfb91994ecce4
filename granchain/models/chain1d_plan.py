"""chain1d's numerics: its dt rule, t_end, samples and histories (``registry.Level.plan``).

No numba here: the config checks every scene's plan at load; models.chain1d runs by it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from granchain.models.base import auto_dt, auto_t_end, sampling, state_every, state_rows
from granchain.models.plan import RunPlan, written
from granchain.models.registry import INTEGRATORS, Level

if TYPE_CHECKING:
    from granchain.scene import Scene

# dt: auto for chain1d, as a fraction of the stiffest contact period (models.base). A step
# costs ~0.1 us here, so the level affords the accuracy that keeps the undamped energy
# error below 1e-6 of the impact energy and moves no peak force by 1e-4 when dt halves
# (tests/core/test_chain1d.py, tests/models/test_chain1d.py).
PERIOD_FRACTION = 1.0 / 1000.0


def dt_max(scene: Scene) -> float:
    """s: dt: auto's bound, PERIOD_FRACTION of the stiffest contact's period."""
    return auto_dt(scene, PERIOD_FRACTION)


def t_end(scene: Scene) -> float:
    """solver.t_end, or t_end: auto (models.base.auto_t_end: the force window, or a heavy
    striker's loading term where that is later)."""
    return scene.solver.t_end if scene.solver.t_end is not None else auto_t_end(scene)


def plan(scene: Scene, level: Level) -> RunPlan:
    """Samples fall on steps; the run ends at the last sample at or before t_end. An adaptive
    integrator is not held to solver.max_steps (its step count is its own)."""
    bound = dt_max(scene)
    end = t_end(scene)
    dt, every, steps, n_samples = sampling(scene, end, bound)
    strides, samples = {"t": every}, {"t": n_samples}
    k = state_every(scene)
    if k is not None:  # the state on t_state, every k-th sample (solver.state_sample_rate)
        strides["t_state"], samples["t_state"] = every * k, state_rows(k, n_samples)
    return RunPlan(level=level.name, dt=dt, dt_max=bound,
                   dt_rule="solver.dt" if scene.solver.dt is not None else "solver.dt_safety",
                   t_end=end, steps=steps, strides=strides, samples=samples,
                   histories=written(scene, level), guide_period=0.0,
                   budgeted=not INTEGRATORS[scene.solver.integrator].adaptive,
                   step_cost_s=level.step_cost_s)
