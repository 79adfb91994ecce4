"""The derived quantities, each declared once: name, unit, columns, display, spread, levels.

A derived quantity is one ``Quantity`` in ``QUANTITIES`` plus its pure function of the
histories in granchain/analysis.py. Everything else is generated from this list: the values
``derive`` returns (stored as run attributes), the fields of the store's ``/summary``, the
columns of ``report.summary_table`` and summary.csv (with their ``_spread`` columns), the
markdown table of report.md, the table of ``granchain show`` and the quantities the
converge ladder compares.

To add one (docs/report.md, "Adding a derived quantity"): write its function in
analysis.py, then append a declaration here, e.g. the peak's time::

    Quantity("peak_time_s", "s", "time of the peak force",
             lambda s: analysis.peak_time(s.t, s.force), column="peak_time_ms",
             column_scale=1e3, stored_summary=True)

Appending keeps every existing column in place (the first eleven columns of summary.csv
are a contract). A new quantity, or a change to how one is computed, bumps
ANALYSIS_VERSION.

Runs store their derived values with the ANALYSIS_VERSION that computed them; ``rederive``
computes them again from a stored run's histories and scene JSON, so a report never mixes
two definitions (docs/store.md, "Derived values and the analysis version").
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import numpy as np

from granchain import analysis
from granchain.scene import bead_sensor_hertz, impact_energy

NAN = math.nan
PRELOAD_CHOICES = ("keep", "subtract")

# Bumped whenever a derived quantity is added or computed differently. 2: peak_time_s, and
# max_deflection_m on dem-fe runs only (NaN on dem2d's rigid guides); 1: the definitions of
# the runs stored before the version was recorded (no ``analysis_version`` attribute).
ANALYSIS_VERSION = 2
UNRECORDED_ANALYSIS_VERSION = 1


@dataclass(frozen=True)
class AnalysisInputs:
    """What the derived quantities read from a scene besides the histories (SI)."""

    window: float  # s
    arrival_at: float  # s
    arrival_fraction: float
    preload: str  # keep | subtract
    a_wall: float  # Hertz coefficient of the last-bead / sensor contact, N / m^1.5
    impact_energy: float  # J

    @classmethod
    def of_scene(cls, scene) -> AnalysisInputs:
        """From a Scene, or anything with its attributes (the stored scene JSON read back)."""
        an = scene.analysis
        return cls(an.window, an.arrival_at, an.arrival_fraction, an.preload,
                   bead_sensor_hertz(scene), impact_energy(scene))


class RunSignals:
    """One run's histories and analysis inputs, with the values several quantities share
    (the analysed force, the arrival, the window) computed once.

    ``force`` is the sensor force the quantities analyse: the total force, or F - F(0)
    with ``preload="subtract"`` (analysis.PRELOAD_NOTE).
    """

    def __init__(self, histories: dict[str, np.ndarray], inputs: AnalysisInputs):
        if inputs.preload not in PRELOAD_CHOICES:
            raise ValueError(f"preload: expected 'keep' or 'subtract', got {inputs.preload!r}")
        self.histories = histories
        self.inputs = inputs
        self.t = histories["t"]
        measured = histories["sensor_force"]
        self.preload = analysis.static_preload(measured)
        subtract = inputs.preload == "subtract" and measured.size
        self.force = measured - self.preload if subtract else measured

    @cached_property
    def arrival(self) -> float:
        return analysis.arrival_time(self.t, self.force, self.inputs.arrival_fraction)

    @cached_property
    def window(self) -> tuple[float, float]:
        return analysis.analysis_window(self.arrival, self.inputs.window,
                                        self.inputs.arrival_at)

    def history(self, name: str) -> np.ndarray | None:
        return self.histories.get(name)


@dataclass(frozen=True)
class Display:
    """How a table shows a column: header, format, and a scale on top of the column's."""

    header: str
    fmt: str  # "{}": text, shown as it is
    scale: float = 1.0

    @property
    def is_text(self) -> bool:
        return self.fmt == "{}"

    def cell(self, value, missing: str) -> str:
        """``value`` as a table cell: text as it is, a number scaled and formatted, and
        ``missing`` for NaN."""
        if self.is_text:
            return self.fmt.format(value)
        value = float(value) * self.scale
        return missing if not math.isfinite(value) else self.fmt.format(value)


@dataclass(frozen=True)
class Quantity:
    name: str  # run attribute (SI), suffixed with its unit
    unit: str  # of the stored value; "1" for a ratio
    meaning: str
    # value of one run; None for a quantity of several runs (see ``of_runs``)
    compute: Callable[[RunSignals], float] | None
    column: str  # summary table / summary.csv column
    column_scale: float = 1.0  # stored value x column_scale = the column's value
    # from the summary's SI columns (one row per run) when the quantity needs several runs
    of_runs: Callable | None = None
    contract: bool = False  # one of summary.csv's contract columns (its first eleven)
    stored_summary: bool = False  # a field of the store's /summary
    spread: bool = False  # <column>_spread over a scene's replicas
    levels: tuple[str, ...] | None = None  # model levels it applies to (None: every level)
    markdown: Display | None = None  # report.md's per-run table
    show: Display | None = None  # granchain show's table
    converge: bool = False  # compared across the converge ladder's rungs
    noise_floor: float = 0.0  # below this |value| a relative error means nothing

    @property
    def column_unit(self) -> str:
        """The unit the column's name ends with (the stored unit when not rescaled)."""
        return self.column.rsplit("_", 1)[1] if self.column_scale != 1.0 else self.unit

    def applies_to(self, model: str | None) -> bool:
        return self.levels is None or model is None or model in self.levels


def _max_deflection(s: RunSignals) -> float:
    deflection = s.history("guide_deflection")
    return analysis.max_deflection(deflection) if deflection is not None else NAN


def _energy_error(s: RunSignals) -> float:
    error = s.history("energy_error")
    return (analysis.relative_energy_error(error, s.inputs.impact_energy)
            if error is not None else NAN)


QUANTITIES: tuple[Quantity, ...] = (
    Quantity("peak_force_N", "N", "peak sensor force", lambda s: analysis.peak_force(s.force),
             column="peak_force_N", contract=True, stored_summary=True, spread=True,
             markdown=Display("F_peak (N)", "{:.1f}"), show=Display("F_peak N", "{:.1f}"),
             converge=True),
    Quantity("arrival_s", "s", "arrival time at the sensor", lambda s: s.arrival,
             column="arrival_ms", column_scale=1e3, contract=True, stored_summary=True,
             markdown=Display("arrival (ms)", "{:.3f}"), show=Display("arrival ms", "{:.4f}")),
    Quantity("window_start_s", "s", "start of the analysis window", lambda s: s.window[0],
             column="window_start_ms", column_scale=1e3),
    Quantity("window_end_s", "s", "end of the analysis window", lambda s: s.window[1],
             column="window_end_ms", column_scale=1e3),
    Quantity("impulse_Ns", "N s", "momentum transferred, ∫F dt over the window",
             lambda s: analysis.impulse(s.t, s.force, *s.window),
             column="impulse_Ns", contract=True, stored_summary=True, spread=True,
             markdown=Display("∫F dt (mN s)", "{:.2f}", 1e3),
             show=Display("∫F dt mN·s", "{:.3f}", 1e3), converge=True),
    Quantity("energy_J", "J", "transmitted energy Ψ̄",
             lambda s: analysis.transmitted_energy(s.t, s.force, *s.window, s.inputs.a_wall),
             column="energy_J", contract=True, stored_summary=True, spread=True,
             markdown=Display("Ψ̄ (µJ)", "{:.2f}", 1e6), show=Display("Ψ̄ µJ", "{:.3f}", 1e6),
             converge=True),
    Quantity("energy_ratio", "1", "Ψ̄(Δ, M) / Ψ̄(0, M), over the matching straight run", None,
             column="energy_ratio", of_runs=lambda rows: analysis.energy_ratios(
                 rows, ["match_key"]),
             contract=True, spread=True, markdown=Display("Ψ̄/Ψ̄₀", "{:.3f}"),
             show=Display("ratio", "{:.3f}")),
    Quantity("max_deflection_m", "m", "max |δ| of the guide at mid-height", _max_deflection,
             column="max_deflection_mm", column_scale=1e3, contract=True, stored_summary=True,
             spread=True, levels=("dem-fe",),
             markdown=Display("max \\|δ\\| (mm)", "{:.4f}"), show=Display("max|δ| mm", "{:.4g}"),
             # a straight dem-fe chain shows ~1e-9 m of roundoff: 10 nm is noise
             converge=True, noise_floor=1e-8),
    Quantity("preload_N", "N", "F(0), the static preload on the sensor", lambda s: s.preload,
             column="preload_N"),
    Quantity("energy_error_rel", "1", "energy balance error / impact energy", _energy_error,
             column="energy_error_rel", stored_summary=True,
             markdown=Display("energy err.", "{:.1e}"), show=Display("E err", "{:.1e}")),
    Quantity("peak_time_s", "s", "time of the peak force",
             lambda s: analysis.peak_time(s.t, s.force), column="peak_time_ms",
             column_scale=1e3, stored_summary=True),
)

BY_NAME = {q.name: q for q in QUANTITIES}
PER_RUN = tuple(q for q in QUANTITIES if q.compute is not None)


def derive(histories: dict[str, np.ndarray], inputs: AnalysisInputs,
           model: str | None = None) -> dict[str, float]:
    """Every per-run quantity of one run, in SI, keyed by name as stored in its attributes.

    ``histories`` needs ``t`` and ``sensor_force``; a quantity whose history is absent, or
    that does not apply to ``model`` (None: apply every one), is NaN.
    """
    signals = RunSignals(histories, inputs)
    return {q.name: float(q.compute(signals)) if q.applies_to(model) else NAN
            for q in PER_RUN}


def analysis_version(attrs: dict) -> int:
    """The analysis version a stored run's derived values were computed with."""
    return int(attrs.get("analysis_version", UNRECORDED_ANALYSIS_VERSION))


def stored_scene(scene_json: str) -> SimpleNamespace:
    """A stored run's scene JSON with attribute access, as the scene's helpers read it."""
    return json.loads(scene_json, object_hook=lambda d: SimpleNamespace(**d))


def rederive(histories: dict[str, np.ndarray], scene_json: str,
             model: str | None) -> dict[str, float]:
    """``derive`` for a stored run: its histories, its scene JSON (attribute ``scene``) and
    its model; the values a run of this ANALYSIS_VERSION would have stored."""
    return derive(histories, AnalysisInputs.of_scene(stored_scene(scene_json)), model)
