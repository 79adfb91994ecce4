"""Derived quantities (docs/model.md, "Derived quantities"): pure functions of a run's arrays.

Every derived number in the store, the summary and the report comes from here; nothing
else computes a peak, an arrival, a window, an integral, a ratio or a contact diagnostic.
granchain/quantities.py declares which quantities a run gets and feeds these functions (its
``derive``).

Definitions (SI units; F is the sensor force, the normal force between the last bead and
the sensor face, *including* the static preload of the settled chain's weight):

* peak force: max F over the run, over every integration step as well as every sample (the
  kernels' step extrema ``step_peak_force`` and ``step_peak_time``; runs stored without them
  fall back to the samples); its time: that step's time, or the first sample where F is
  largest. So the peak does not depend on the output rate.
* arrival: the first time the dynamic force F - F(0) rises through ``arrival_fraction`` x
  its peak max(F) - F(0) (config ``analysis.arrival_fraction``), linearly interpolated
  between samples; the same with the preload kept or subtracted.
* analysis window [t_i, t_f]: ``analysis.window`` long, placed so the arrival sits
  ``analysis.arrival_at`` after t_i, as the paper aligns its signals; it leaves out the
  reflection from the striker. (Defaults: granchain.config.SCHEMA.)
* momentum transferred: integral of F dt over the window (N s).
* transmitted energy: Psi-bar = (2/5) A_w^(-2/3) (1 / (t_f - t_i)) integral of F^(5/3) dt over
  the window (J), A_w the Hertz coefficient of the last-bead / sensor contact. This is the
  Hertz energy stored in the wall contact, averaged over the window; for samples at rate f_s
  it is the paper's (2 / (5 f_s (t_f - t_i))) A_w^(-2/3) sum F^(5/3).
* energy ratio: Psi-bar(Delta, M) / Psi-bar(0, M), curved over the straight run that equals
  it in every other scene parameter (the store's ``match_key``).
* maximum guide deflection: max |delta(t)| over the run, over every step as well as every
  sample (``step_max_deflection``, dem-fe), as the peak force.
* energy balance error: max |energy account error| / impact energy.
* preload: F(t = 0), the static force of the settled chain on the sensor.
* the analysed signal (``analysis.signal``): the contact force F (``contact``), or what the
  transducer reads (``transducer``: ``sensor_signal``, the spring force of the sensor's cap,
  or F for a rigid sensor) through ``sensor_lowpass`` at ``analysis.sensor_bandwidth``.
* contact diagnostics (docs/validity.md), from the largest overlap delta of each contact
  type over the run (the ``max_overlap`` history): delta / R_eff, the overlap over the
  contact's effective radius, and the Hertz peak pressure p0 = (2 E* / pi) sqrt(delta / R_eff);
  p0 against the onset of yield, C(nu) Y.
* the wave along the chain (docs/model.md section 19), from each stored contact force: the
  leading pulse's arrival and amplitude at each contact (``leading_pulse``: the first
  maximum of F - F(0) once it reached WAVE_FRONT_FRACTION of its largest), its speed and
  its amplitude's decay per bead fitted over the interior contacts (WAVE_END_CONTACTS left
  out at each end).

Integrals over the window use the trapezoid rule on the sampled signal, with the window's
edges linearly interpolated, so they converge at second order in the sample interval and
do not depend on where samples happen to fall. Before t = 0 (the striker's first touch) the
chain is at rest, so where a window starts before the first sample the signal is taken as
its first sample (the static preload) there.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

NAN = float("nan")

# Why the preload matters (docs/report.md): with the chain settled under gravity the sensor
# carries ~5.8 N before the wave arrives; over a 1.2 ms window that is ~7 mN s, as much as the
# lightest striker's own momentum, and ~7 % of its Psi-bar (~2 % for the heaviest).
PRELOAD_NOTE = ("F includes the static preload F(0) of the settled chain unless "
                "preload='subtract'")


def largest(values) -> float:
    """The largest of ``values`` that is not NaN; NaN when all are (or there are none)."""
    finite = [float(v) for v in values if not math.isnan(v)]
    return max(finite) if finite else NAN


def peak_force(force: np.ndarray, step_peak: float = NAN) -> float:
    """Largest sensor force of the run (N): over the samples and, when given, the largest
    force over every integration step (``step_peak``); NaN for an empty signal without one."""
    return largest((float(np.max(force)) if force.size else NAN, step_peak))


def peak_time(t: np.ndarray, force: np.ndarray, step_peak: float = NAN,
              step_time: float = NAN) -> float:
    """Time of the peak force (s): the step extremum's time where the steps saw a larger
    force than any sample (an equal one: the earlier of the two), else the first sample
    where F is largest; NaN if both are empty."""
    sampled = float(np.max(force)) if force.size else NAN
    at_sample = float(t[int(np.argmax(force))]) if force.size else NAN
    if math.isnan(step_peak) or step_peak < sampled:
        return at_sample
    if step_peak == sampled:
        return min(at_sample, step_time)
    return step_time


LOWPASS_ORDER = 2  # analysis.sensor_bandwidth: a 2nd-order Butterworth


def sensor_lowpass(t: np.ndarray, signal: np.ndarray, bandwidth: float | None) -> np.ndarray:
    """The transducer's electronics: a causal 2nd-order Butterworth low-pass at
    ``bandwidth`` (Hz; None: the signal unchanged) on uniformly sampled ``signal``.

    Causal, as the real electronics (a zero-phase filter would move the arrival earlier):
    |H(f)| = 1 / sqrt(1 + (f / f_c)^4), a delay of sqrt(2) / (2 pi f_c) at low frequencies
    (6.3 us at 36 kHz; the bilinear transform's warping is below 1e-3 at a 1 MHz rate). The filter
    starts in its steady state at the first sample: before t = 0 the chain has rested on the
    sensor at F(0) for far longer than the filter's time constant. Needs f_c below half the
    sample rate (the config checks it).
    """
    if bandwidth is None or signal.size < 2:
        return signal
    from scipy.signal import butter, sosfilt, sosfilt_zi

    rate = (signal.size - 1) / float(t[-1] - t[0])
    sos = butter(LOWPASS_ORDER, bandwidth, btype="low", fs=rate, output="sos")
    filtered, _ = sosfilt(sos, signal, zi=sosfilt_zi(sos) * signal[0])
    return filtered


def static_preload(force: np.ndarray) -> float:
    """F(t = 0) (N): the settled chain's weight on the sensor, as the striker only just
    touches at t = 0; NaN for an empty signal."""
    return float(force[0]) if force.size else NAN


def arrival_time(t: np.ndarray, force: np.ndarray, fraction: float,
                 peak: float | None = None) -> float:
    """First time the dynamic force F - F(0) rises through ``fraction`` of its peak (s),
    interpolated between samples.

    ``peak`` is max F over the run (default: over the samples; the quantities pass the step
    extremum too), so the level is fraction x (peak - F(0)) above the static preload F(0),
    whether or not the preload is part of ``force``: a preload larger than fraction x peak
    cannot hide the wave. NaN when the dynamic peak is not positive or F never reaches the
    level between samples.
    """
    if not force.size:
        return NAN
    preload = float(force[0])
    rise = (peak_force(force) if peak is None else peak) - preload
    if not rise > 0:
        return NAN
    level = preload + fraction * rise  # F - F(0) = fraction x (peak - F(0))
    above = force >= level
    rising = np.flatnonzero(above[1:] & ~above[:-1]) + 1
    if rising.size == 0:
        return NAN
    i = int(rising[0])
    f0, f1 = force[i - 1], force[i]
    return float(t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1]))


def analysis_window(arrival: float, window: float, arrival_at: float) -> tuple[float, float]:
    """(t_i, t_f) in s: ``window`` long, with the arrival ``arrival_at`` after its start."""
    start = arrival - arrival_at
    return start, start + window


def window_integral(t: np.ndarray, y: np.ndarray, t_i: float, t_f: float) -> float:
    """Integral of y dt over [t_i, t_f] (trapezoid, edges interpolated).

    NaN when the window is not finite or ends after the last sample (the run is too short
    for it). Before t[0] the signal is held at y[0] (the system is at rest before t = 0).
    """
    if t.size < 2 or not (math.isfinite(t_i) and math.isfinite(t_f)):
        return NAN
    if t_f > t[-1] * (1 + 1e-12):
        return NAN
    before = 0.0
    if t_i < t[0]:
        before = float(y[0]) * (min(t_f, float(t[0])) - t_i)
        t_i = float(t[0])
    if t_f <= t_i:
        return before
    inside = (t > t_i) & (t < t_f)
    ts = np.concatenate(([t_i], t[inside], [t_f]))
    ys = np.concatenate(([np.interp(t_i, t, y)], y[inside], [np.interp(t_f, t, y)]))
    return before + float(np.trapezoid(ys, ts))


def impulse(t: np.ndarray, force: np.ndarray, t_i: float, t_f: float) -> float:
    """Momentum transferred to the sensor: integral of F dt over the window (N s)."""
    return window_integral(t, force, t_i, t_f)


def transmitted_energy(
    t: np.ndarray, force: np.ndarray, t_i: float, t_f: float, a_wall: float
) -> float:
    """Psi-bar = (2/5) A_w^(-2/3) <F^(5/3)> over the window (J).

    The Hertz energy of the wall contact (overlap (F/A_w)^(2/3)), averaged over the window
    (docs/model.md section 6). Negative samples (none for a contact force) count as 0.
    """
    mean = window_integral(t, np.maximum(force, 0.0) ** (5.0 / 3.0), t_i, t_f) / (t_f - t_i)
    return 0.4 * a_wall ** (-2.0 / 3.0) * mean


def max_abs(y: np.ndarray) -> float:
    """max |y| (for the guide deflection: the maximum deflection of the run); NaN if empty."""
    return float(np.max(np.abs(y))) if y.size else NAN


def max_deflection(deflection: np.ndarray, step_max: float = NAN) -> float:
    """Maximum |delta| of the guide's mid-height lateral deflection over the run (m): over
    the samples and, when given, over every step (``step_max``, already a magnitude)."""
    return largest((max_abs(deflection), step_max))


def overlap_ratio(overlap: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """delta / R_eff of each contact type: the overlap over the contact's effective radius,
    the strain scale of a Hertz contact (small-strain validity: docs/validity.md)."""
    return np.asarray(overlap, dtype=float) / np.asarray(radius, dtype=float)


def hertz_peak_pressure(overlap: np.ndarray, radius: np.ndarray,
                        modulus: np.ndarray) -> np.ndarray:
    """p0 = (2 E* / pi) sqrt(delta / R_eff) (Pa): the largest pressure of a Hertz contact at
    overlap delta, the centre of its contact circle (derivation: docs/validity.md).
    A negative overlap (apart) has no pressure."""
    ratio = np.maximum(overlap_ratio(overlap, radius), 0.0)
    return 2.0 * np.asarray(modulus, dtype=float) / math.pi * np.sqrt(ratio)


# Depths z / a at which the axial stresses below a Hertz circle are evaluated; the largest
# von Mises stress sits near z = 0.48 a (nu = 0.3), well inside (0, 3].
_DEPTHS = np.linspace(1e-4, 3.0, 30_000)


@functools.cache
def yield_onset_factor(poisson_ratio: float) -> float:
    """C(nu): first yield of a Hertz (sphere) contact when p0 = C(nu) x Y (von Mises).

    From the stresses on the contact's axis (Johnson, Contact Mechanics 1985, eq. 3.45),
    sigma_z / p0 = -1 / (1 + zeta^2) and sigma_r / p0 = -(1 + nu)(1 - zeta atan(1 / zeta))
    + 1 / (2 (1 + zeta^2)), zeta = z / a: the von Mises stress there is |sigma_r - sigma_z|, and
    C = 1 / its largest value over depth. C(0.3) = 1.61 (Johnson's 1.60 Y); 1.59 for 440C
    (nu = 0.28), 1.82 for PTFE (nu = 0.46); within 0.1 % of Green's fit 1.30075 + 0.87825 nu
    + 0.54373 nu^2 (Green 2005).
    """
    z = _DEPTHS
    axial = -1.0 / (1.0 + z * z)
    radial = -(1.0 + poisson_ratio) * (1.0 - z * np.arctan(1.0 / z)) - 0.5 * axial
    return float(1.0 / np.max(np.abs(radial - axial)))


def relative_energy_error(error: np.ndarray, impact_energy: float) -> float:
    """max |energy balance error| / impact energy: a diagnostic of accuracy."""
    return max_abs(error) / impact_energy


def energy_ratios(summary, match_on: list[str]) -> np.ndarray:
    """Psi-bar(Delta, M) / Psi-bar(0, M) for each row of ``summary`` (a DataFrame).

    ``summary`` needs columns status, offset_m, energy_J and those of ``match_on``. Each row
    is matched to the straight run (offset 0, status ok) with equal values in every column
    of ``match_on``: in the store that is ``match_key``, the run id of the scene with its
    offset set to 0, so striker mass and every other scene parameter must agree. Straight
    runs get 1. Where the straight run is absent or failed the ratio is NaN, with one
    warning naming how many runs had no match.
    """
    import pandas as pd

    if len(summary) == 0:
        return np.zeros(0)
    ok = summary[(summary["status"] == "ok") & (summary["offset_m"] == 0.0)]
    straight = ok.drop_duplicates(match_on).set_index(match_on)["energy_J"]
    if len(match_on) > 1:
        keys = pd.MultiIndex.from_frame(summary[match_on])
    else:
        keys = pd.Index(summary[match_on[0]])
    ref = straight.reindex(keys).to_numpy(dtype=float)
    ratio = summary["energy_J"].to_numpy(dtype=float) / ref
    # no straight run to match (a matched one whose Ψ̄ is NaN, as a free end's, is no slip)
    absent = ~np.asarray(keys.isin(straight.index))
    missing = int(np.sum(absent & (summary["status"] == "ok").to_numpy()))
    if missing:
        warnings.warn(f"energy_ratio: no straight run (offset 0) to match for {missing} "
                      "run(s); their ratio is NaN", stacklevel=2)
    return ratio


# --- the wave along the chain (docs/model.md, "Wave analysis") --------------------------------

# The leading pulse at a contact: its first maximum once the dynamic force has risen through
# this fraction of the contact's largest dynamic force (the half-maximum of its front).
WAVE_FRONT_FRACTION = 0.1
# Contacts left out at each end of the chain by the fits: near the striker the wave is still
# forming, near the sensor it meets its own reflection.
WAVE_END_CONTACTS = 5


def leading_pulse(t: np.ndarray, force: np.ndarray) -> tuple[float, float]:
    """(time s, amplitude N) of the leading pulse at one contact: the first local maximum of
    the dynamic force g = F - F(0) after g first reaches WAVE_FRONT_FRACTION x max g, refined
    by the parabola through that sample and its neighbours (time and height of its vertex).

    NaN, NaN when g never rises (max g <= 0) or is still rising at the last sample (the run
    ended before the pulse's peak passed). A later, larger event (the reflection) does not
    move the leading pulse as long as the leading pulse reaches half of it.
    """
    if force.size < 3:
        return NAN, NAN
    g = np.asarray(force, dtype=float) - float(force[0])
    top = float(np.max(g))
    if not top > 0:
        return NAN, NAN
    start = int(np.argmax(g >= WAVE_FRONT_FRACTION * top))
    falls = np.flatnonzero(np.diff(g[start:]) < 0)
    if falls.size == 0:
        return NAN, NAN
    i = start + int(falls[0])  # g[i] >= g[i - 1] and g[i + 1] < g[i]
    if i == 0:
        return float(t[0]), float(g[0])
    y0, y1, y2 = g[i - 1], g[i], g[i + 1]
    curvature = y0 - 2.0 * y1 + y2  # < 0 at a strict maximum
    shift = 0.5 * (y0 - y2) / curvature if curvature < 0 else 0.0
    dt = float(t[i + 1] - t[i])
    return float(t[i] + shift * dt), float(y1 - 0.25 * (y0 - y2) * shift)


def leading_pulses(t: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``leading_pulse`` of each column of ``forces`` (samples x contacts): arrival times (s)
    and amplitudes (N), one per contact."""
    pulses = [leading_pulse(t, forces[:, j]) for j in range(forces.shape[1])]
    times = np.array([p[0] for p in pulses], dtype=float)
    return times, np.array([p[1] for p in pulses], dtype=float)


def interior(contacts: np.ndarray, bead_count: int,
             cut: int = WAVE_END_CONTACTS) -> np.ndarray:
    """Mask of the contacts c (0..N) the fits use: cut <= c <= N - cut."""
    c = np.asarray(contacts)
    return (c >= cut) & (c <= bead_count - cut)


def arrival_line(position: np.ndarray, arrival: np.ndarray) -> tuple[float, float]:
    """(slope s/m, intercept s) of the least-squares line of the leading pulse's arrival
    time against the contacts' positions along the chain (the positions are exact, the
    times carry the error); NaN, NaN with fewer than 3 finite arrivals."""
    ok = np.isfinite(arrival)
    if ok.sum() < 3:
        return NAN, NAN
    slope, intercept = np.polyfit(np.asarray(position)[ok], np.asarray(arrival)[ok], 1)
    return float(slope), float(intercept)


def wave_speed(position: np.ndarray, arrival: np.ndarray) -> float:
    """Speed of the leading pulse (m/s): 1 / the slope of its ``arrival_line``; NaN with
    fewer than 3 finite arrivals or a slope that is not positive."""
    slope = arrival_line(position, arrival)[0]
    return 1.0 / slope if slope > 0 else NAN


def amplitude_decay(contacts: np.ndarray, amplitude: np.ndarray) -> float:
    """Decay rate of the leading pulse per bead: the least-squares slope b of ln A_c against
    the contact index c (A_c ~ A_0 e^(b c); negative: the pulse weakens along the chain);
    NaN with fewer than 3 positive amplitudes."""
    ok = np.isfinite(amplitude) & (amplitude > 0)
    if ok.sum() < 3:
        return NAN
    return float(np.polyfit(np.asarray(contacts, dtype=float)[ok], np.log(amplitude[ok]), 1)[0])


def mean_amplitude(amplitude: np.ndarray) -> float:
    """Mean of the finite amplitudes (N); NaN when there is none."""
    ok = np.isfinite(amplitude)
    return float(np.mean(amplitude[ok])) if ok.any() else NAN
