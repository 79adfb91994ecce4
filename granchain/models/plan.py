"""A level's numerics plan: how it steps, samples and stores a scene (``Level.plan``).

Each level's own module of numerics (``Level.numerics``: models/chain1d_plan.py,
models/dem_plan.py) builds its plan from the scene alone; the level's run takes the same
plan with its exact guide frequencies. Importing this module (and the plan modules) loads no
level and no numba: the config checks every scene's plan at load.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from granchain import histories as declared

if TYPE_CHECKING:
    from granchain.models.registry import Level
    from granchain.scene import Scene

BYTES_PER_VALUE = 8  # histories are float64


@dataclass(frozen=True)
class History:
    """One history a level writes: its name, its time base (its rows are that base's
    samples; None: one row, a value over every step) and its columns."""

    name: str
    base: str | None
    columns: int = 1


def written(scene: Scene, level: Level) -> tuple[History, ...]:
    """Every history a run of ``scene`` at ``level`` writes, from their one declaration
    (granchain.histories), with its time base and its columns."""
    kernel = declared.kernel_of(level)
    return tuple(History(h.name, h.time_base(kernel), declared.columns(h, scene, kernel))
                 for h in declared.written(scene, level))


@dataclass(frozen=True)
class RunPlan:
    """What a scene's run does at its level: its step, its end, its samples, its histories."""

    level: str
    dt: float  # s, the fixed step (DOPRI5: its first step)
    dt_max: float  # s, the stable step the level's rule allows (dt: auto's bound)
    dt_rule: str  # the key that sets dt: solver.dt | guides.elements | solver.dt_safety
    t_end: float  # s (auto: as the level resolves it)
    steps: int  # fixed-step steps (the config's estimate: an underestimate where the guides'
    # mesh or period enter)
    strides: Mapping[str, int]  # steps between two samples, by time base
    samples: Mapping[str, int]  # rows, by time base
    histories: tuple[History, ...]  # every history the run writes
    guide_period: float  # s, the guides' first bending period (0: they do not bend)
    budgeted: bool  # the level refuses more than solver.max_steps steps before it runs
    step_cost_s: float  # s per step of the paper's 21-bead chain (sweep.run_cost)
    switch_step: int = 0  # the step after which the steps are slow_multiple x dt (dem levels)
    slow_multiple: int = 1

    def time_at(self, steps: int) -> float:
        """s after ``steps`` steps: dt each up to switch_step, slow_multiple x dt after."""
        fine = min(steps, self.switch_step) if self.slow_multiple > 1 else steps
        return (fine + (steps - fine) * self.slow_multiple) * self.dt

    @property
    def output_bytes(self) -> int:
        """The histories' size, float64, uncompressed."""
        return output_size(self.histories, self.samples)


def output_size(histories: tuple[History, ...], samples: Mapping[str, int]) -> int:
    """Bytes of ``histories`` with ``samples`` rows per time base: every value, float64."""
    return BYTES_PER_VALUE * sum(h.columns * (samples[h.base] if h.base is not None else 1)
                                 for h in histories)
