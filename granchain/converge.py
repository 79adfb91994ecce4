"""The speed/accuracy ladder of one scene: what each setting costs and how far it moves the answer.

For a scene, ``ladder`` builds rungs along each axis the scene's level has. The axes follow
the registry (granchain.models.registry): one per integrator the level runs, then the mesh
of levels with beam guides, the model levels and the sensitivity floor:

* ``dt``:    velocity Verlet at dt_safety 4, 2, 1 (the default), 1/2, 1/4, 1/8;
* ``ti``:    the Takahashi-Imada scheme at dt_safety 24, 16, 8, 4, 2, 1 (on the levels that
  run it, chain1d: its cheap, accurate end);
* ``rtol``:  DOPRI5 at rtol 1e-5 ... 1e-11 (or the tolerances given: on curved chains with
  friction the Coulomb cap's stick-slip switches at the guides' highest frequencies, and
  DOPRI5's steps shrink with the mesh, so a very tight rtol over a guide period can cost
  hours there; docs/accuracy.md);
* ``slow``:  velocity Verlet with the slow phase's step (solver.slow_dt_factor) at 1, 2, 5
  and 10 x dt, each held by the contacts' and the guides' limits (models.dem_plan), on the
  scenes that have a slow phase (the guides' motion after the force record);
* ``mesh``:  guide elements x 1/2, 1 (the default), 2, 4 (levels with beam guides: dem-fe);
* ``model``: every model level that holds the scene (a straight chain: all three);
* ``perturb``: the default setting with the impact speed perturbed by 1e-9 and 1e-6
  (relative), against the unperturbed default: the *sensitivity floor*. No setting can
  converge a quantity below the change a 1e-9 perturbation makes to it (the guides'
  maximum deflection is such a quantity, docs/accuracy.md); its rungs are not settings
  and stay off the Pareto front.

A newly registered fixed-step integrator gets a dt_safety axis named after it, an adaptive
one a tolerance axis.

Each rung is compared with a reference: for the time axes (dt and rtol together) the
finest DOPRI5 rung (the finest Verlet rung where DOPRI5 is not available), for the mesh
axis the finest mesh, for the model axis the full dem-fe model. The table gives the
relative error in peak force, transmitted energy, momentum and maximum deflection, with
wall time, steps and energy-balance error. The Pareto front is over wall time against the largest of
those errors. Wall times are measured one run at a time in this process, side by side.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from granchain import output_files, quantities
from granchain.models import registry
from granchain.scene import Scene, level_for, levels_holding
from granchain.sweep import execute

# The quantities the rungs are compared in, by stored name (granchain.quantities).
QUANTITIES = tuple(q.name for q in quantities.QUANTITIES if q.converge)
DT_SAFETY = (4.0, 2.0, 1.0, 0.5, 0.25, 0.125)
TI_DT_SAFETY = (24.0, 16.0, 8.0, 4.0, 2.0, 1.0)
RTOLS = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)
SLOW_FACTORS = (1, 2, 5, 10)
MESH_FACTORS = (0.5, 1.0, 2.0, 4.0)
PERTURBATIONS = (0.0, 1e-9, 1e-6)
# An integrator's axis is its name unless named here; its dt_safety factors are DT_SAFETY
# unless given here.
AXIS_NAMES = {"verlet": "dt", "takahashi_imada": "ti", "dopri5": "rtol"}
DT_FACTORS = {"takahashi_imada": TI_DT_SAFETY}
# fixed-step first: the adaptive axes end with the reference of the time axes
TIME_INTEGRATORS = tuple(sorted(registry.INTEGRATORS.values(), key=lambda i: i.adaptive))
# Where no adaptive rung runs, the finest rung of the first fixed-step integrator (Verlet) is
# the time axes' reference.
FALLBACK_REFERENCE = TIME_INTEGRATORS[0].name
TIME_AXES = tuple(AXIS_NAMES.get(i.name, i.name) for i in TIME_INTEGRATORS)
# axes whose rungs the time axes' reference measures
REFERENCED_BY_TIME = (*TIME_AXES, "slow")
AXES = (*TIME_AXES, "slow", "mesh", "model", "perturb")
DEFAULT_AXES = AXES


@dataclass(frozen=True)
class Rung:
    axis: str  # one of AXES
    label: str
    scene: Scene
    is_default: bool
    is_reference: bool


def _solver(scene: Scene, **changes) -> Scene:
    return scene.replace(solver=dataclasses.replace(scene.solver, **changes))


def ladder(scene: Scene, axes: tuple[str, ...] = DEFAULT_AXES,
           rtols: tuple[float, ...] = RTOLS) -> list[Rung]:
    level = level_for(scene)
    base = _solver(scene, model=level.name)
    rungs: list[Rung] = []
    for integrator in TIME_INTEGRATORS:
        axis = AXIS_NAMES.get(integrator.name, integrator.name)
        if axis in axes and integrator.name in level.integrators:
            rungs.extend(_time_rungs(scene, base, axis, integrator, rtols))
    if "slow" in axes and "verlet" in level.integrators and _has_slow_phase(base, level):
        own = scene.solver.slow_dt_factor if scene.solver.integrator == "verlet" else None
        for f in SLOW_FACTORS:
            rungs.append(Rung("slow", f"verlet slow x{f}",
                              _solver(base, integrator="verlet", slow_dt_factor=f),
                              f == own, False))
    timed = [r for r in rungs if r.axis in REFERENCED_BY_TIME]
    if timed and not any(r.is_reference for r in timed):  # e.g. --axes ti or slow alone
        rungs.append(_time_reference(scene, base, level, rtols))
    if "mesh" in axes and "beam_guides" in level.capabilities:
        n0 = scene.guides.elements
        for f in MESH_FACTORS:
            g = dataclasses.replace(scene.guides, elements=max(2, int(round(n0 * f))))
            rungs.append(Rung("mesh", f"{g.elements} elements", base.replace(guides=g),
                              f == 1.0, f == MESH_FACTORS[-1]))
    if "model" in axes:
        levels = levels_holding(scene)
        if len(levels) > 1:  # the fullest level is the reference
            for lv in levels:
                rungs.append(Rung("model", lv.name, _solver(base, model=lv.name), lv == level,
                                  lv == levels[-1]))
    if "perturb" in axes:
        for p in PERTURBATIONS:
            v = scene.striker.impact_velocity * (1.0 + p)
            s = base.replace(striker=dataclasses.replace(scene.striker, impact_velocity=v))
            rungs.append(Rung("perturb", "unperturbed" if p == 0 else f"impact speed x(1+{p:g})",
                              s, False, p == 0))
    return rungs


def applying_axes(scene: Scene, rtols: tuple[float, ...] = RTOLS) -> tuple[str, ...]:
    """The axes of AXES with at least one rung for ``scene`` at its level (slow and mesh
    only where the guides are beams, ti only on chain1d, model where levels hold it)."""
    return tuple(a for a in AXES if ladder(scene, (a,), rtols))


def check_axes(scenes: list[Scene], axes: tuple[str, ...],
               rtols: tuple[float, ...] = RTOLS) -> list[Scene]:
    """The scenes with at least one rung of ``axes``; a ConfigError in one line, naming the
    axes each level has, when none has any (``--axes slow`` on a chain1d scene ran nothing
    and died on the empty table)."""
    from granchain.config import ConfigError

    kept, has = [], {}
    for scene in scenes:
        applying = applying_axes(scene, rtols)
        has.setdefault(level_for(scene).name, applying)
        if set(applying) & set(axes):
            kept.append(scene)
    if not kept:
        levels = "; ".join(f"{name}: {', '.join(a)}" for name, a in has.items())
        raise ConfigError(f"--axes: expected an axis with rungs at the scenes' level "
                          f"({levels}), got {','.join(axes)!r}")
    return kept


def _has_slow_phase(scene: Scene, level: registry.Level) -> bool:
    """Whether Verlet's steps after the force record can grow: the plan at the largest
    factor switches before its end."""
    p = level.plan(_solver(scene, integrator="verlet", slow_dt_factor=SLOW_FACTORS[-1]))
    return p.slow_multiple > 1


def _time_rungs(scene: Scene, base: Scene, axis: str, integrator: registry.Integrator,
                rtols: tuple[float, ...]) -> list[Rung]:
    """An adaptive integrator at each tolerance, a fixed-step one at each dt_safety factor."""
    name, label = integrator.name, integrator.name.replace("_", "-")
    is_current = scene.solver.integrator == name
    if integrator.adaptive:
        return [Rung(axis, f"{label} rtol {r:.0e}", _solver(base, integrator=name, rtol=r),
                     is_current and r == scene.solver.rtol, r == min(rtols))
                for r in sorted(rtols, reverse=True)]
    factors = DT_FACTORS.get(name, DT_SAFETY)
    return [Rung(axis, f"{label} dt x{f:g}",
                 _solver(base, integrator=name, dt=None, dt_safety=f * scene.solver.dt_safety),
                 f == 1.0 and is_current, f == factors[-1] and name == FALLBACK_REFERENCE)
            for f in factors]


def _time_reference(scene: Scene, base: Scene, level: registry.Level,
                    rtols: tuple[float, ...]) -> Rung:
    """The time axes' reference rung alone (the finest adaptive rung, else the finest
    Verlet rung), for a ladder whose time-referenced axes do not include it."""
    for integrator in reversed(TIME_INTEGRATORS):  # the adaptive ones first
        if integrator.name in level.integrators and (
                integrator.adaptive or integrator.name == FALLBACK_REFERENCE):
            axis = AXIS_NAMES.get(integrator.name, integrator.name)
            finest = _time_rungs(scene, base, axis, integrator, rtols)[-1]
            return dataclasses.replace(finest, is_default=False)
    raise ValueError(f"{level.name}: no integrator for the time axes' reference")


def _rel(value: float, ref: float, floor: float = 0.0) -> float:
    if not (math.isfinite(value) and math.isfinite(ref)) or abs(ref) <= floor or ref == 0:
        return math.nan
    return abs(value / ref - 1.0)


def run_ladder(scene: Scene, axes: tuple[str, ...] = DEFAULT_AXES, progress=None,
               rtols: tuple[float, ...] = RTOLS) -> pd.DataFrame:
    """Run every rung (serially, for comparable wall times) and tabulate the trade."""
    rungs = ladder(scene, axes, rtols)
    # Load each kernel once, untimed, so no rung pays for numba's compile or cache load.
    for kind in {(r.scene.solver.model, r.scene.solver.integrator) for r in rungs}:
        execute(_solver(scene, model=kind[0], integrator=kind[1], t_end=1e-5))
    results = []
    for i, rung in enumerate(rungs, start=1):
        res = execute(rung.scene)
        results.append(res)
        if progress is not None:
            progress(rung, res, i, len(rungs))
    rows = []
    for rung, res in zip(rungs, results, strict=True):
        rows.append({"axis": rung.axis, "setting": rung.label, "default": rung.is_default,
                     "reference": rung.is_reference, "status": res.status, "error": res.error,
                     "model": res.model, "wall_time_s": res.wall_time, "n_steps": res.n_steps,
                     "dt_s": res.dt,
                     **{q: res.derived.get(q, math.nan) for q in QUANTITIES},
                     "energy_error_rel": res.derived.get("energy_error_rel", math.nan)})
    table = pd.DataFrame(rows)
    for q in QUANTITIES:
        table[f"err_{q}"] = math.nan
    table["ref_group"] = table["axis"].replace(dict.fromkeys(REFERENCED_BY_TIME, "time"))
    for _, group in table.groupby("ref_group"):
        ref = group[group["reference"] & (group["status"] == "ok")]
        if len(ref) > 1:  # fixed-step and adaptive finest rungs: the adaptive (last) one is
            table.loc[ref.index[:-1], "reference"] = False
            ref = ref.iloc[-1:]
        if ref.empty:
            continue
        for q in QUANTITIES:
            floor = quantities.BY_NAME[q].noise_floor
            table.loc[group.index, f"err_{q}"] = [
                _rel(v, ref[q].iloc[0], floor) for v in group[q]]
    errs = table[[f"err_{q}" for q in QUANTITIES]]
    table["err_max"] = errs.max(axis=1, skipna=True)
    settings = ~table["reference"] & (table["status"] == "ok") & (table["axis"] != "perturb")
    table["pareto"] = pareto_front(table["wall_time_s"].to_numpy(), table["err_max"].to_numpy(),
                                   settings.to_numpy())
    return table


def pareto_front(cost: np.ndarray, error: np.ndarray, eligible: np.ndarray) -> np.ndarray:
    """True where no other eligible point is both cheaper (or equal) and more accurate."""
    out = np.zeros(cost.shape, dtype=bool)
    for i in np.flatnonzero(eligible & np.isfinite(error)):
        others = eligible & np.isfinite(error) & (np.arange(cost.size) != i)
        dominated = others & (cost <= cost[i]) & (error <= error[i]) & (
            (cost < cost[i]) | (error < error[i]))
        out[i] = not dominated.any()
    return out


def plot_ladder(table: pd.DataFrame, title: str, path: Path) -> None:
    """Error against wall time, one marker style per axis, Pareto front joined, default ringed."""
    from granchain.report.figures import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    ok = table[(table["status"] == "ok") & ~table["reference"] & np.isfinite(table["err_max"])]
    markers = {"dt": "o", "ti": "v", "rtol": "s", "slow": "P", "mesh": "^", "model": "D"}
    floor = ok[(ok["axis"] == "perturb") & ok["setting"].str.contains("1e-09")]
    for value in floor["err_max"]:  # no setting can do better than this
        ax.axhline(max(value, 1e-16), color="0.4", ls=":", lw=0.8,
                   label="sensitivity floor (1e-9)")
    ok = ok[ok["axis"] != "perturb"]
    for axis, group in ok.groupby("axis"):
        ax.loglog(group["wall_time_s"], np.maximum(group["err_max"], 1e-16),
                  markers.get(axis, "o"), label=axis, alpha=0.85)
    front = ok[ok["pareto"]].sort_values("wall_time_s")
    if not front.empty:
        ax.loglog(front["wall_time_s"], np.maximum(front["err_max"], 1e-16), "k-", lw=0.8,
                  label="Pareto front")
    default = ok[ok["default"]]
    if not default.empty:
        ax.loglog(default["wall_time_s"], np.maximum(default["err_max"], 1e-16), "o", ms=12,
                  mfc="none", mec="crimson", label="default")
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("wall time per run (s)")
    ax.set_ylabel("max relative error vs reference")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        with output_files.replaced(path) as tmp:  # whole or not at all
            fig.savefig(tmp, format=Path(path).suffix.removeprefix(".") or "png")
    finally:
        plt.close(fig)
