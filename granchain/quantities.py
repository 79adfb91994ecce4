"""The derived quantities, each declared once: name, unit, columns, display, spread, needs.

A derived quantity is one ``Quantity`` in ``QUANTITIES`` plus its pure function of the
histories in granchain/analysis.py. Everything else is generated from this list: the values
``derive`` returns (stored as run attributes), the fields of the store's ``/summary``, the
columns of ``report.summary_table`` and summary.csv (with their ``_spread`` columns), the
markdown table of report.md, the table of ``granchain show`` and the quantities the
converge ladder compares.

To add one (docs/report.md, "Adding a derived quantity"): write its function in
analysis.py, then append a declaration here, e.g. the peak's time as it was added::

    Quantity("peak_time_s", "s", "time of the peak force",
             lambda s: analysis.peak_time(s.t, s.measured), column="peak_time_ms",
             column_scale=1e3, stored_summary=True)

Appending keeps every existing column in place (the first eleven columns of summary.csv
are a contract). A new quantity, or a change to how one is computed, bumps
ANALYSIS_VERSION.

The histories a quantity reads are the sampled signals plus the kernels' small per-run
extrema: ``step_peak_force`` / ``step_peak_time`` / ``step_max_deflection`` (over every step,
so the peak force, its time and the maximum deflection do not depend on the output rate) and
``max_overlap`` (the largest overlap of each contact type, assembly.CONTACT_TYPES), from
which the contact diagnostics come (docs/validity.md). A run stored without one of them gets
the samples' value, or NaN for a contact diagnostic.

Runs store their derived values with the ANALYSIS_VERSION that computed them; ``rederive``
computes them again from a stored run's histories and scene JSON, so a report never mixes
two definitions (docs/store.md, "Derived values and the analysis version").
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from granchain import analysis, probes
from granchain.assembly import bead_sensor_hertz, contact_positions, yield_onset
from granchain.models import registry
from granchain.models.base import contact_kinds, normal_contacts
from granchain.scene import SIGNAL_CHOICES, Probe, Scene, from_dict, impact_energy

NAN = math.nan
PRELOAD_CHOICES = ("keep", "subtract")

# Bumped whenever a derived quantity is added or computed differently. 6: the bead-guide
# contact's max_overlap_ratio, max_contact_pressure_Pa and yield_onset_ratio per tube, at its
# approach cos(theta) of the in-plane overlap, with the ellipse's peak pressure
# (models.base.ContactKind; issue 26 item 1's elliptic Hertz); 5: the wave values
# from every contact's force (contact_forces) on every level, the 2-D levels' contact-probe
# subset no longer used (issue 24 item 2; a 2-D run stored without contact_forces gets NaN);
# 4: the leading
# pulse's speed, mean amplitude and decay per bead along the chain (wave_speed_m_s,
# wave_amplitude_N, wave_decay_per_bead; issue 24 item 2); 3: peak force, its
# time and max_deflection_m over every step as well as every sample (the step extrema), the
# arrival detected on the dynamic force F - F(0) at a fraction of its peak whatever the
# preload setting, and the contact diagnostics max_overlap_ratio, max_contact_pressure_Pa,
# yield_onset_ratio; 2: peak_time_s, and max_deflection_m on dem-fe runs only (NaN on dem2d's
# rigid guides); 1: the definitions of the runs stored before the version was recorded (no
# ``analysis_version`` attribute).
ANALYSIS_VERSION = 6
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
    # per contact type, in CONTACT_TYPES order: R_eff (m), E* (Pa), onset of yield (Pa, NaN:
    # no yield strength known); empty: no contact diagnostics
    contact_radius: tuple[float, ...] = ()
    contact_modulus: tuple[float, ...] = ()
    yield_onset: tuple[float, ...] = ()
    signal: str = "contact"  # contact | transducer (scene.SIGNAL_CHOICES)
    sensor_bandwidth: float | None = None  # Hz, the transducer's low-pass; None: none
    # the wave analysis: each contact's position along the chain (c = 0..N, m)
    contact_position: tuple[float, ...] = ()
    # wall | free (scene.far_end): a free end has no sensor face, so the values read from
    # the sensor force (F_peak, arrival, window, impulse, Ψ̄, F(0)) are NaN
    far_end: str = "wall"
    # per contact type: one contact's approach per unit of tracked overlap and its peak
    # pressure's R_p (models.base.ContactKind; empty: 1 and R_eff)
    contact_approach: tuple[float, ...] = ()
    contact_pressure_radius: tuple[float, ...] = ()
    # m: beads.out_of_plane.amplitude, the imperfection (0: none; dem3d-fe)
    out_of_plane_amplitude: float = 0.0

    @classmethod
    def of_scene(cls, scene) -> AnalysisInputs:
        """From a Scene, or anything with its attributes (the stored scene JSON read back)."""
        an = scene.analysis
        kinds = contact_kinds(scene)
        weaker = [k.weaker_material() for k in kinds]
        return cls(an.window, an.arrival_at, an.arrival_fraction, an.preload,
                   bead_sensor_hertz(scene), impact_energy(scene),
                   tuple(k.radius for k in kinds), tuple(k.modulus for k in kinds),
                   tuple(NAN if m is None else yield_onset(m) for m in weaker),
                   # a run stored before the keys existed analysed the contact force
                   getattr(an, "signal", "contact"), getattr(an, "sensor_bandwidth", None),
                   tuple(contact_positions(scene).tolist()),
                   getattr(scene, "far_end", "wall"),
                   contact_approach=tuple(k.approach for k in kinds),
                   contact_pressure_radius=tuple(k.pressure_radius or k.radius for k in kinds),
                   out_of_plane_amplitude=getattr(getattr(scene.beads, "out_of_plane", None),
                                                  "amplitude", 0.0))


class RunSignals:
    """One run's histories and analysis inputs, with the values several quantities share
    (the analysed force, the arrival, the window) computed once.

    ``measured`` is the signal (``inputs.signal``): the contact force ``sensor_force``, or
    what the transducer reads (``sensor_signal``, a rigid sensor's: the contact force) through
    its low-pass (analysis.sensor_lowpass); ``force`` the one the quantities analyse: that
    signal, or minus its F(0) with ``preload="subtract"`` (analysis.PRELOAD_NOTE).
    """

    def __init__(self, histories: dict[str, np.ndarray], inputs: AnalysisInputs):
        if inputs.preload not in PRELOAD_CHOICES:
            raise ValueError(f"preload: expected 'keep' or 'subtract', got {inputs.preload!r}")
        if inputs.signal not in SIGNAL_CHOICES:
            raise ValueError(f"signal: expected one of {SIGNAL_CHOICES}, got {inputs.signal!r}")
        self.histories = histories
        self.inputs = inputs
        self.t = histories["t"]
        contact = histories["sensor_force"]
        transducer = inputs.signal == "transducer"
        self.measured = (analysis.sensor_lowpass(self.t, histories.get("sensor_signal", contact),
                                                 inputs.sensor_bandwidth)
                         if transducer else contact)
        self.wall = inputs.far_end == "wall"  # else no sensor face: nothing to analyse
        self.preload = analysis.static_preload(self.measured) if self.wall else NAN
        self.subtract = inputs.preload == "subtract" and self.measured.size
        self.force = self.measured - self.preload if self.subtract else self.measured
        # the kernels' step extrema are the contact force's: the transducer has its samples
        self.step_peak = NAN if transducer else self.scalar("step_peak_force")
        self.step_peak_time = NAN if transducer else self.scalar("step_peak_time")

    @cached_property
    def peak_total(self) -> float:
        """max F over the run, preload included: every sample and every step."""
        return analysis.peak_force(self.measured, self.step_peak) if self.wall else NAN

    @cached_property
    def peak(self) -> float:
        """The peak of the analysed force (N)."""
        return self.peak_total - self.preload if self.subtract else self.peak_total

    @cached_property
    def peak_time(self) -> float:
        if not self.wall:
            return NAN
        return analysis.peak_time(self.t, self.measured, self.step_peak, self.step_peak_time)

    @cached_property
    def arrival(self) -> float:
        return analysis.arrival_time(self.t, self.measured, self.inputs.arrival_fraction,
                                     self.peak_total)

    @cached_property
    def window(self) -> tuple[float, float]:
        return analysis.analysis_window(self.arrival, self.inputs.window,
                                        self.inputs.arrival_at)

    def history(self, name: str) -> np.ndarray | None:
        return self.histories.get(name)

    @cached_property
    def wave(self) -> WaveProfile | None:
        """The leading pulse contact by contact (``wave_profile``); None without the
        contacts' forces or the scene's contact positions."""
        return wave_profile(self.histories, self.inputs)

    def scalar(self, name: str) -> float:
        """A one-value history (a step extremum); NaN when the run has none."""
        value = self.histories.get(name)
        return float(np.asarray(value).reshape(-1)[0]) if value is not None else NAN

    def contact_overlaps(self) -> np.ndarray | None:
        """The largest overlap of each contact type (m); None without the history or the
        scene's contact geometry."""
        overlaps = self.histories.get("max_overlap")
        return overlaps if overlaps is not None and self.inputs.contact_radius else None


@dataclass(frozen=True)
class WaveProfile:
    """The leading pulse at each contact whose force a run stores (docs/model.md, "Wave
    analysis"): contact indices c (0..N), their positions along the chain (m), the pulse's
    arrival (s: the time of its first maximum) and amplitude (N, above F(0)), and which of
    them the fits use (analysis.interior)."""

    contact: np.ndarray
    position: np.ndarray
    arrival: np.ndarray
    amplitude: np.ndarray
    fitted: np.ndarray  # bool

    @property
    def speed(self) -> float:
        """The leading pulse's speed fitted over the interior contacts (m/s)."""
        return analysis.wave_speed(self.position[self.fitted], self.arrival[self.fitted])

    @property
    def arrival_line(self) -> tuple[float, float]:
        """(slope s/m, intercept s) of the fitted arrival time against position over the
        interior contacts: the slope is 1 / ``speed`` (analysis.arrival_line)."""
        return analysis.arrival_line(self.position[self.fitted], self.arrival[self.fitted])

    @property
    def mean_amplitude(self) -> float:
        """Its mean amplitude over the interior contacts (N): the speed's amplitude."""
        return analysis.mean_amplitude(self.amplitude[self.fitted])

    @property
    def decay(self) -> float:
        """Its amplitude's decay rate per bead over the interior contacts (1/bead)."""
        return analysis.amplitude_decay(self.contact[self.fitted],
                                        self.amplitude[self.fitted])

    def rows(self) -> list[dict]:
        """One plain row per contact (``granchain show --format json``), SI, NaN as None."""
        def value(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return [{"contact": int(c), "position_m": value(x), "arrival_s": value(t),
                 "amplitude_N": value(a), "local_speed_m_s": value(v), "fitted": bool(f)}
                for c, x, t, a, v, f in zip(self.contact, self.position, self.arrival,
                                            self.amplitude, self.local_speed, self.fitted,
                                            strict=True)]

    @property
    def local_speed(self) -> np.ndarray:
        """m/s at each contact: dx/dt of the arrivals (central differences; NaN where
        fewer than two arrivals are known)."""
        if self.contact.size < 2:
            return np.full(self.contact.size, NAN)
        with np.errstate(divide="ignore", invalid="ignore"):  # NaN arrivals: NaN speeds
            return np.gradient(self.position, self.arrival)


def wave_forces(histories: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """(contacts c = 0..N, forces samples x contacts): every contact's normal force at
    solver.sample_rate, the run's ``contact_forces`` (every level stores it); None for a run
    stored without it on ``t`` (a 2-D run stored before analysis version 5)."""
    every = histories.get("contact_forces")
    samples = np.shape(histories.get("t", ()))[0]
    # on t (solver.sample_rate), not a coarser time base
    if every is None or np.ndim(every) != 2 or every.shape[0] != samples:
        return None
    return np.arange(every.shape[1]), every


# solver.state_sample_rate's normal force of every contact and its time base (issue 24
# item 1): columns 0..N the chain's contacts, as chain1d's contact_forces
STATE_FORCE_HISTORY = "contact_normal_force"
STATE_TIME_BASE = "t_state"


@dataclass(frozen=True)
class ContactForces:
    """Every contact's normal force a run stores: contacts c (0..N), their time base (s),
    the forces (N, samples x contacts) and the history(ies) they were read from."""

    contact: np.ndarray
    t: np.ndarray
    force: np.ndarray
    source: str


def contact_force_history(histories: dict[str, np.ndarray], inputs: AnalysisInputs,
                          time_bases: dict[str, str] | None = None) -> ContactForces | None:
    """The finest per-contact force history a run stores (the space-time diagram's data):
    ``contact_forces`` at solver.sample_rate (t, ``wave_forces``: every level), else, for a
    2-D run stored before the levels stored it, ``contact_normal_force`` at
    solver.state_sample_rate (its time base, ``t_state``); None without either."""
    found = wave_forces(histories)
    if found is not None:
        return ContactForces(found[0], histories["t"], found[1], "contact_forces")
    state = histories.get(STATE_FORCE_HISTORY)
    t_state = histories.get((time_bases or {}).get(STATE_FORCE_HISTORY, STATE_TIME_BASE))
    if (state is not None and t_state is not None and np.ndim(state) == 2
            and state.shape[0] == np.shape(t_state)[0] and state.shape[1] > 0):
        width = len(inputs.contact_position) or state.shape[1]  # the chain's N + 1
        return ContactForces(np.arange(min(width, state.shape[1])), t_state,
                             state[:, :width], STATE_FORCE_HISTORY)
    return None


def state_contact_forces(histories: dict[str, np.ndarray]) -> np.ndarray | None:
    """Every contact's normal force (N, state samples x contacts 0..N) at each state sample
    (``t_state``, whose values are values of ``t``, the same floats): ``contact_forces`` at
    those rows (every level), else, for a 2-D run stored before the levels stored it, the
    state history ``contact_normal_force``; None without either."""
    found, t_state = wave_forces(histories), histories.get(STATE_TIME_BASE)
    if found is not None and t_state is not None:
        t = histories["t"]
        rows = np.minimum(np.searchsorted(t, t_state), t.size - 1)
        if np.array_equal(t[rows], t_state):
            return found[1][rows]
    return histories.get(STATE_FORCE_HISTORY)


def wave_profile(histories: dict[str, np.ndarray],
                 inputs: AnalysisInputs) -> WaveProfile | None:
    """The leading pulse at each contact the run stores the force of (``wave_forces``);
    None without them or without the scene's contact positions."""
    if not inputs.contact_position:
        return None
    found = wave_forces(histories)
    if found is None:
        return None
    contacts, forces = found
    arrival, amplitude = analysis.leading_pulses(histories["t"], forces)
    position = np.asarray(inputs.contact_position)[contacts]
    bead_count = len(inputs.contact_position) - 1
    return WaveProfile(contacts, position, arrival, amplitude,
                       analysis.interior(contacts, bead_count))


def run_wave_profile(run) -> WaveProfile | None:
    """A stored run's (store.StoredRun) leading pulse contact by contact, from its stored
    histories and scene."""
    if "scene" not in run.attrs or "t" not in run.arrays:
        return None
    return wave_profile(run.arrays, AnalysisInputs.of_scene(stored_scene(run.attrs["scene"])))


def _wave(s: RunSignals, value: str) -> float:
    wave = s.wave
    return float(getattr(wave, value)) if wave is not None else NAN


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
    needs: str | None = None  # the capability of the levels it applies to (None: every level)
    markdown: Display | None = None  # report.md's per-run table
    show: Display | None = None  # granchain show's table
    converge: bool = False  # compared across the converge ladder's rungs
    noise_floor: float = 0.0  # below this |value| a relative error means nothing

    @property
    def column_unit(self) -> str:
        """The unit the column's name ends with (the stored unit when not rescaled)."""
        return self.column.rsplit("_", 1)[1] if self.column_scale != 1.0 else self.unit

    def applies_to(self, model: str | None) -> bool:
        """Whether a run at the level named ``model`` (None: any) reports it."""
        return self.needs is None or model is None or registry.has(model, self.needs)


def _max_deflection(s: RunSignals) -> float:
    deflection = s.history("guide_deflection")
    return (analysis.max_deflection(deflection, s.scalar("step_max_deflection"))
            if deflection is not None else NAN)


def _max_out_of_plane(s: RunSignals) -> float:
    z = s.history("bead_out_of_plane")
    return float(np.abs(z).max()) if z is not None and np.size(z) else NAN


def _out_of_plane_growth(s: RunSignals) -> float:
    amplitude = abs(s.inputs.out_of_plane_amplitude)
    return _max_out_of_plane(s) / amplitude if amplitude > 0.0 else NAN


def _approaches(s: RunSignals) -> np.ndarray | None:
    """One contact's approach of each type at its tracked largest overlap."""
    overlaps = s.contact_overlaps()
    if overlaps is None:
        return None
    return np.asarray(overlaps, dtype=float) * np.asarray(s.inputs.contact_approach or 1.0)


def _max_overlap_ratio(s: RunSignals) -> float:
    approaches = _approaches(s)
    return (analysis.largest(analysis.overlap_ratio(approaches, s.inputs.contact_radius))
            if approaches is not None else NAN)


def _contact_pressures(s: RunSignals) -> np.ndarray | None:
    approaches = _approaches(s)
    return (analysis.hertz_peak_pressure(
        approaches, s.inputs.contact_pressure_radius or s.inputs.contact_radius,
        s.inputs.contact_modulus) if approaches is not None else None)


def _max_contact_pressure(s: RunSignals) -> float:
    pressures = _contact_pressures(s)
    return analysis.largest(pressures) if pressures is not None else NAN


def _yield_onset_ratio(s: RunSignals) -> float:
    pressures = _contact_pressures(s)
    return (analysis.largest(pressures / np.asarray(s.inputs.yield_onset))
            if pressures is not None else NAN)


def _energy_error(s: RunSignals) -> float:
    error = s.history("energy_error")
    return (analysis.relative_energy_error(error, s.inputs.impact_energy)
            if error is not None else NAN)


QUANTITIES: tuple[Quantity, ...] = (
    Quantity("peak_force_N", "N", "peak sensor force", lambda s: s.peak,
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
             spread=True, needs="reports_deflection",
             markdown=Display("max \\|δ\\| (mm)", "{:.4f}"), show=Display("max|δ| mm", "{:.4g}"),
             # a straight dem-fe chain shows ~1e-9 m of roundoff: 10 nm is noise
             converge=True, noise_floor=1e-8),
    Quantity("preload_N", "N", "F(0), the static preload on the sensor", lambda s: s.preload,
             column="preload_N"),
    Quantity("energy_error_rel", "1", "energy balance error / impact energy", _energy_error,
             column="energy_error_rel", stored_summary=True,
             markdown=Display("energy err.", "{:.1e}"), show=Display("E err", "{:.1e}")),
    Quantity("peak_time_s", "s", "time of the peak force", lambda s: s.peak_time,
             column="peak_time_ms", column_scale=1e3, stored_summary=True),
    Quantity("max_overlap_ratio", "1",
             "largest contact approach over its effective radius δ/R_eff, of every contact type",
             _max_overlap_ratio, column="max_overlap_ratio"),
    Quantity("max_contact_pressure_Pa", "Pa",
             "largest Hertz peak pressure p0 = (2 E*/π) √(δ/R_p), of every contact type "
             "(R_p = R_eff, the ellipse's on a tube)",
             _max_contact_pressure, column="max_contact_pressure_GPa", column_scale=1e-9),
    Quantity("yield_onset_ratio", "1",
             "largest p0 over the onset of yield C(ν) Y of its weaker body (> 1: yields)",
             _yield_onset_ratio, column="yield_onset_ratio"),
    Quantity("wave_speed_m_s", "m/s",
             "leading pulse's speed along the chain, fitted over the interior contacts",
             lambda s: _wave(s, "speed"), column="wave_speed_m_s",
             show=Display("V wave m/s", "{:.1f}")),
    Quantity("wave_amplitude_N", "N",
             "leading pulse's mean amplitude F - F(0) over the interior contacts",
             lambda s: _wave(s, "mean_amplitude"), column="wave_amplitude_N"),
    Quantity("wave_decay_per_bead", "1",
             "leading pulse's amplitude decay rate per bead, d ln(amplitude) / d(contact)",
             lambda s: _wave(s, "decay"), column="wave_decay_per_bead"),
    # dem3d-fe (docs/model.md section 15.11)
    Quantity("max_out_of_plane_m", "m", "max |z| of any bead out of the bending plane",
             _max_out_of_plane, column="max_out_of_plane_um", column_scale=1e6,
             needs="out_of_plane"),
    Quantity("out_of_plane_growth", "1",
             "max |z| of any bead over the imperfection's amplitude beads.out_of_plane",
             _out_of_plane_growth, column="out_of_plane_growth", needs="out_of_plane",
             show=Display("z growth", "{:.3g}")),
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


def stored_scene(scene_json: str) -> Scene:
    """A stored run's scene JSON as the Scene it was (scene.from_dict: a key an older store
    lacks at its neutral value), so that the assembly and the scene's helpers read it."""
    return from_dict(json.loads(scene_json))


def rederive(histories: dict[str, np.ndarray], scene_json: str,
             model: str | None) -> dict[str, float]:
    """``derive`` for a stored run: its histories, its scene JSON (attribute ``scene``) and
    its model; the values a run of this ANALYSIS_VERSION would have stored."""
    return derive(histories, AnalysisInputs.of_scene(stored_scene(scene_json)), model)


# --- the force probes' table (granchain.probes; config sensors:) ------------------------------


def probe_hertz(scene: Scene, probe: Probe) -> float:
    """The Hertz coefficient A (N/m^1.5) of the contact whose energy a probe's Ψ̄ is: the
    wall's, contact k's, or for bead k its contact towards the wall (contact k; bead N: the
    wall's), from the levels' per-contact coefficients (models.base.normal_contacts)."""
    a = normal_contacts(scene)[0]
    return float(a[probes.contacts_of(probe, scene.beads.count)[-1]])


# the table's derived values: granchain.quantities' declarations, in this order
PROBE_TABLE_QUANTITIES = ("peak_force_N", "peak_time_s", "arrival_s", "window_start_s",
                    "window_end_s", "impulse_Ns", "energy_J", "preload_N")
PROBE_TABLE_DTYPE = np.dtype([("place", "S8"), ("index", "<i8"), ("history", "S32"),
                        ("hertz_coefficient", "<f8"),
                        *((name, "<f8") for name in PROBE_TABLE_QUANTITIES)])
PROBE_TABLE_UNITS = {"place": "", "index": "", "history": "", "hertz_coefficient": "N/m^1.5",
               **{name: BY_NAME[name].unit for name in PROBE_TABLE_QUANTITIES}}


def probe_table(scene: Scene, histories: dict[str, np.ndarray]) -> np.ndarray:
    """One row per probe of ``scene.sensors`` (PROBE_TABLE_DTYPE): where it is, its history, the
    Hertz coefficient its Ψ̄ uses, and its derived values by granchain.quantities' own
    definitions on its force, as the run's wall values are on ``sensor_force`` (the wall
    row's peak over every step too, ``step_peak_force``; the others over the samples)."""
    rows = np.zeros(len(scene.sensors), dtype=PROBE_TABLE_DTYPE)
    for i, probe in enumerate(scene.sensors):
        rows[i]["place"] = probe.place.encode()
        rows[i]["index"] = probe.index
        rows[i]["history"] = probes.history_name(probe, scene).encode()
        rows[i]["hertz_coefficient"] = probe_hertz(scene, probe)
    return _probe_values(rows, histories, AnalysisInputs.of_scene(scene))


def _probe_values(rows: np.ndarray, histories: dict[str, np.ndarray],
                  base: AnalysisInputs) -> np.ndarray:
    """``rows`` with their derived values (PROBE_TABLE_QUANTITIES) computed from where each
    row's force is (``history``) and its ``hertz_coefficient``."""
    for row in rows:
        history = row["history"].decode()
        own = {"t": histories["t"]}
        if history == probes.WALL_HISTORY:
            own.update({k: histories[k] for k in (probes.WALL_HISTORY, "step_peak_force",
                                                   "step_peak_time") if k in histories})
        else:  # probe_force[j]
            column = int(history[len(probes.PROBE_HISTORY) + 1:-1])
            own[probes.WALL_HISTORY] = histories[probes.PROBE_HISTORY][:, column]
        inputs = dataclasses.replace(base, a_wall=float(row["hertz_coefficient"]),
                                     signal="contact", sensor_bandwidth=None)
        signals = RunSignals(own, inputs)
        for name in PROBE_TABLE_QUANTITIES:
            row[name] = float(BY_NAME[name].compute(signals))
    return rows


def rederive_probe_table(table: np.ndarray, histories: dict[str, np.ndarray],
                         scene_json: str) -> np.ndarray:
    """A stored run's probe table as this ANALYSIS_VERSION computes it: its probes, their
    histories and Hertz coefficients as stored, the derived values again from the stored
    histories and scene JSON (as ``rederive`` does for the run's own values)."""
    rows = np.asarray(table).astype(PROBE_TABLE_DTYPE)
    return _probe_values(rows, histories, AnalysisInputs.of_scene(stored_scene(scene_json)))


def current_probe_table(run) -> np.ndarray | None:
    """A stored run's probe table (store.StoredRun) under this ANALYSIS_VERSION: as stored,
    or recomputed (``rederive_probe_table``) for a run of another analysis version."""
    if run.probes is None or analysis_version(run.attrs) == ANALYSIS_VERSION:
        return run.probes
    return rederive_probe_table(run.probes, run.arrays, run.attrs["scene"])


# how show and the report print a probe table: (field, show's header, markdown's header,
# format, scale); the derived values in their quantities' units of display
PROBE_TABLE_DISPLAY = (
    ("hertz_coefficient", "A N/m^1.5", "A (N/m^1.5)", "{:.4g}", 1.0),
    ("peak_force_N", "F_peak N", "F_peak (N)", "{:.1f}", 1.0),
    ("peak_time_s", "peak ms", "peak (ms)", "{:.4f}", 1e3),
    ("arrival_s", "arrival ms", "arrival (ms)", "{:.4f}", 1e3),
    ("impulse_Ns", "∫F dt mN·s", "∫F dt (mN s)", "{:.3f}", 1e3),
    ("energy_J", "Ψ̄ µJ", "Ψ̄ (µJ)", "{:.3f}", 1e6),
    ("preload_N", "F(0) N", "F(0) (N)", "{:.3f}", 1.0),
)


def probe_table_lines(table: np.ndarray, markdown: bool = False) -> list[str]:
    """A probe table (PROBE_TABLE_DTYPE) as text lines: aligned columns (``granchain show``)
    or a markdown table (report.md); NaN as ``-``."""
    header = ["probe", "history", *(d[2 if markdown else 1] for d in PROBE_TABLE_DISPLAY)]
    rows = []
    for row in table:
        place, index = row["place"].decode(), int(row["index"])
        cells = [place if place == "wall" else f"{place} {index}", row["history"].decode()]
        for name, _, _, fmt, scale in PROBE_TABLE_DISPLAY:
            value = float(row[name]) * scale
            cells.append(fmt.format(value) if math.isfinite(value) else "-")
        rows.append(cells)
    if markdown:
        return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                *("| " + " | ".join(r) + " |" for r in rows)]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in
                      enumerate(zip(r, widths, strict=True))).rstrip() for r in [header, *rows]]
