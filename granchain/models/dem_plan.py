"""dem2d's and dem-fe's numerics: their dt rule, t_end, samples and histories
(``registry.Level.plan``).

No numba here: the config checks every scene's plan at load, estimating the FE guides'
highest frequency and first bending period from closed forms (nothing is built);
models.dem runs by the same plan with the frequencies of the frame it built.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from granchain.models.base import (
    auto_dt,
    auto_t_end,
    force_record_end,
    state_every,
    state_rows,
    step_and_stride,
)
from granchain.models.plan import RunPlan, written

if TYPE_CHECKING:
    from granchain.models.registry import Level
    from granchain.scene import Scene

BEAM_DT_FRACTION = 0.5  # of the FE model's explicit stability limit 2 / omega_max
# dt: auto = this fraction of the stiffest contact's period (x solver.dt_safety): peak force,
# Psi and momentum within 1e-4 of the DOPRI5 reference on the paper scenes, ten times
# inside the 0.1 % target (docs/accuracy.md); half the cost of 1/400.
PERIOD_FRACTION = 1.0 / 200.0
# The slow phase's step (solver.slow_dt_factor) at most this fraction of the stiffest
# contact's period (x solver.dt_safety): ten times the force window's, six times inside
# Verlet's limit 1 / pi (docs/accuracy.md, "The slow phase's step")
SLOW_PERIOD_FRACTION = 1.0 / 20.0
# Irons' bound of one Euler-Bernoulli frame element of length l (core.beam): omega^2 =
# C_AXIAL E / (rho l^2) or C_BENDING E I / (rho A l^4), lumped (HRZ) and consistent mass.
IRONS_AXIAL = {"lumped": 4.0, "consistent": 12.0}
IRONS_BENDING = {"lumped": 516.0, "consistent": 8400.0}
# The element length the estimate takes: the straight guide's over the element count,
# lengthened by this margin so that curved guides' shorter elements keep the step count an
# underestimate (the level's exact count refuses the rest before it steps).
ELEMENT_LENGTH_MARGIN = 1.1
# beta_1 L of a uniform beam's first bending mode by its end conditions (bottom, top): each
# end clamped (lateral and rotation fixed), pinned (lateral fixed) or free.
FIRST_MODE_BETA_L = {("clamped", "clamped"): 4.7300, ("clamped", "pinned"): 3.9266,
                     ("pinned", "pinned"): math.pi, ("clamped", "free"): 1.8751}


def guide_count(scene: Scene) -> int:
    """The guides the 2-D levels build (geometry.build_geometry: one each side, left then
    right: histories.GUIDES)."""
    from granchain.histories import GUIDES

    return len(GUIDES)


def bends(scene: Scene, level: Level) -> bool:
    """Whether the level integrates the scene's guides as FE beams."""
    return "beam_guides" in level.capabilities and not scene.guides.rigid


def _end_condition(fixed: tuple[str, ...]) -> str:
    if "lateral" not in fixed:
        return "free"
    return "clamped" if "rotation" in fixed else "pinned"


def guide_bending_period(scene: Scene) -> float:
    """s: the first bending period of a straight guide as long as the chain (2 R N), a
    uniform Euler-Bernoulli beam with the guides' end conditions: an estimate of the FE
    model's (models.dem.guide_bending_period) that needs no mesh."""
    g, b = scene.guides, scene.beads
    ends = (_end_condition(g.bottom_fixed), _end_condition(g.top_fixed))
    beta_l = FIRST_MODE_BETA_L.get(ends, FIRST_MODE_BETA_L.get(ends[::-1], 1.8751))
    length = b.stack_length
    m = g.material
    modulus = m.youngs_modulus
    if m.viscoelastic:  # E_inf, then the storage modulus at the mode's own frequency
        from granchain import viscoelastic

        modulus = viscoelastic.relaxed_and_arms(m)[0]
    omega = beta_l**2 / length**2 * math.sqrt(modulus * g.second_moment / (m.density * g.area))
    if m.viscoelastic:
        omega = 2.0 * math.pi * viscoelastic.mode_frequency(m, omega / (2.0 * math.pi))
    return 2.0 * math.pi / omega


def beam_frequency_bound(scene: Scene) -> float:
    """rad/s: Irons' bound of the guides' elements, estimated (models.dem takes the built
    frame's)."""
    g, b = scene.guides, scene.beads
    mass = g.mass_matrix
    length = ELEMENT_LENGTH_MARGIN * b.stack_length / g.elements
    e, rho = g.material.youngs_modulus, g.material.density
    if g.material.viscoelastic:  # the instantaneous modulus E_inf + sum E_k
        from granchain import viscoelastic

        e = viscoelastic.instantaneous_modulus(g.material)
    axial = IRONS_AXIAL[mass] * e / (rho * length**2)
    bending = IRONS_BENDING[mass] * e * g.second_moment / (rho * g.area * length**4)
    return math.sqrt(max(axial, bending))


def beam_dt_bound(w: float, alpha: float, beta: float) -> float:
    """s: BEAM_DT_FRACTION of the explicit limit of the guides' highest mode ``w`` (rad/s)
    under Rayleigh damping (alpha, beta): h w <= 2 (sqrt(1 + xi^2) - xi), xi = (alpha / w +
    beta w) / 2, the damping force taken at the predicted velocity as the kernels take it.
    Undamped: 2 / w."""
    xi = 0.5 * (alpha / w + beta * w)
    return BEAM_DT_FRACTION * 2.0 / w * (math.sqrt(1.0 + xi * xi) - xi)


def slow_multiple(scene: Scene, dt: float, slow_every: int, beam_dt: float | None) -> int:
    """The slow phase's step as a multiple of dt: the largest divisor of the slow stride
    ``slow_every`` up to solver.slow_dt_factor whose step stays within SLOW_PERIOD_FRACTION
    of the stiffest contact's period and within ``beam_dt``, the guides' explicit bound
    (None: rigid guides); 1 off Verlet (the adaptive DOPRI5 chooses its own)."""
    s = scene.solver
    if s.slow_dt_factor <= 1 or s.integrator != "verlet":
        return 1
    limit = min(float(s.slow_dt_factor),
                auto_dt(scene, SLOW_PERIOD_FRACTION) / dt * (1.0 + 1e-12))
    if beam_dt is not None:
        limit = min(limit, beam_dt / dt * (1.0 + 1e-12))
    # 1 where even dt passes a limit (an explicit dt: the level's own check refuses it)
    for d in range(max(1, min(slow_every, int(limit))), 1, -1):
        if slow_every % d == 0:
            return d
    return 1


def plan(scene: Scene, level: Level, max_frequency: float | None = None,
         guide_period: float | None = None) -> RunPlan:
    """dt = min(models.base.auto_dt at PERIOD_FRACTION, ``beam_dt_bound``: BEAM_DT_FRACTION of
    the beam's explicit limit 2 / omega_max, less with Rayleigh damping); t_end: auto =
    models.base.auto_t_end with the guides' first bending period where they bend; forces
    sampled at solver.sample_rate up to force_record_end, the guides and energies at
    solver.slow_sample_rate to t_end; after the force record, steps of ``slow_multiple`` x
    dt.
    ``max_frequency`` (rad/s) and ``guide_period`` (s): the built frame's (models.dem), else
    estimated (``beam_frequency_bound``, ``guide_bending_period``)."""
    s = scene.solver
    beam = bends(scene, level)
    bound, rule = auto_dt(scene, PERIOD_FRACTION), "solver.dt_safety"
    period = 0.0
    beam_dt = None
    if beam:
        w = beam_frequency_bound(scene) if max_frequency is None else max_frequency
        if w > 0:
            beam_dt = beam_dt_bound(w, scene.guides.rayleigh_alpha, scene.guides.rayleigh_beta)
            if beam_dt < bound:
                bound, rule = beam_dt, "guides.elements"
        period = guide_bending_period(scene) if guide_period is None else guide_period
    if s.dt is not None:
        rule = "solver.dt"
    end = s.t_end if s.t_end is not None else auto_t_end(scene, period)
    dt, every = step_and_stride(scene, bound)
    steps = int(math.ceil(end / dt - 1e-9))
    slow_every = every * max(1, round(s.sample_rate / s.slow_sample_rate))
    n_fast = int(math.floor(min(end, force_record_end(scene)) / (dt * every) + 1e-9)) + 1
    strides = {"t": every, "t_guide": slow_every}
    n_slow = steps // slow_every + 1
    # the slow phase: from the first slow sample past the last fast one, m x dt a step
    m = slow_multiple(scene, dt, slow_every, beam_dt)
    switch = slow_every * ((n_fast - 1) * every // slow_every + 1)
    if m > 1 and switch < steps:
        coarse = int(math.ceil((end - switch * dt) / (m * dt) - 1e-9))
        steps = switch + coarse
        n_slow = switch // slow_every + coarse // (slow_every // m) + 1
    else:
        m, switch = 1, steps
    samples = {"t": n_fast, "t_guide": n_slow}
    k = state_every(scene)
    if k is not None:  # the state on t_state, every k-th force sample (solver.state_sample_rate)
        strides["t_state"], samples["t_state"] = every * k, state_rows(k, n_fast)
    return RunPlan(level=level.name, dt=dt, dt_max=bound, dt_rule=rule, t_end=end, steps=steps,
                   strides=strides, samples=samples,
                   histories=written(scene, level), guide_period=period, budgeted=True,
                   step_cost_s=level.step_cost_s, switch_step=switch, slow_multiple=m)
