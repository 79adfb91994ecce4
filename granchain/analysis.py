"""Derived quantities (MODEL.md section 6): pure functions of a run's arrays.

Every derived number in the store, the summary and the report comes from here.
Integrals over the analysis window use the trapezoid rule on the sampled signal, with
the window's edges linearly interpolated, so they converge at second order in the
sample interval and do not depend on where samples happen to fall.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

NAN = float("nan")


def peak_force(force: np.ndarray) -> float:
    return float(np.max(force)) if force.size else NAN


def arrival_time(t: np.ndarray, force: np.ndarray, fraction: float) -> float:
    """First time the force reaches ``fraction`` of its peak (linear interpolation)."""
    peak = peak_force(force)
    if not peak > 0:
        return NAN
    level = fraction * peak
    i = int(np.argmax(force >= level))
    if i == 0:
        return float(t[0])
    f0, f1 = force[i - 1], force[i]
    return float(t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1]))


def analysis_window(arrival: float, window: float, arrival_at: float) -> tuple[float, float]:
    """(t_i, t_f): ``window`` long, with the arrival ``arrival_at`` after its start."""
    start = arrival - arrival_at
    return start, start + window


def window_integral(t: np.ndarray, y: np.ndarray, t_i: float, t_f: float) -> float:
    """Integral of y dt over [t_i, t_f] (trapezoid, edges interpolated); NaN if not covered."""
    if not (math.isfinite(t_i) and math.isfinite(t_f)) or t_f > t[-1] * (1 + 1e-12):
        return NAN
    t_i = max(t_i, float(t[0]))  # y = 0 before the impact for forces at the sensor
    inside = (t > t_i) & (t < t_f)
    ts = np.concatenate(([t_i], t[inside], [t_f]))
    ys = np.concatenate(([np.interp(t_i, t, y)], y[inside], [np.interp(t_f, t, y)]))
    return float(np.trapezoid(ys, ts))


def impulse(t: np.ndarray, force: np.ndarray, t_i: float, t_f: float) -> float:
    """Momentum transferred: integral of F dt over the window (N s)."""
    return window_integral(t, force, t_i, t_f)


def transmitted_energy(
    t: np.ndarray, force: np.ndarray, t_i: float, t_f: float, a_wall: float
) -> float:
    """Psi-bar = (2/5) A_w^(-2/3) <F^(5/3)> over the window (J): the Hertz energy of the wall
    contact, averaged over the window (MODEL.md section 6)."""
    mean = window_integral(t, np.maximum(force, 0.0) ** (5.0 / 3.0), t_i, t_f) / (t_f - t_i)
    return 0.4 * a_wall ** (-2.0 / 3.0) * mean


def max_abs(y: np.ndarray) -> float:
    return float(np.max(np.abs(y))) if y.size else NAN


def derive(
    histories: dict[str, np.ndarray],
    *,
    window: float,
    arrival_at: float,
    arrival_fraction: float,
    a_wall: float,
    impact_energy: float,
) -> dict[str, float]:
    """All per-run derived quantities, in SI, keyed as stored in the run's attributes."""
    t, f = histories["t"], histories["sensor_force"]
    arrival = arrival_time(t, f, arrival_fraction)
    t_i, t_f = analysis_window(arrival, window, arrival_at)
    out = {
        "peak_force_N": peak_force(f),
        "arrival_s": arrival,
        "window_start_s": t_i,
        "window_end_s": t_f,
        "impulse_Ns": impulse(t, f, t_i, t_f),
        "energy_J": transmitted_energy(t, f, t_i, t_f, a_wall),
        "max_deflection_m": max_abs(histories["guide_deflection"])
        if "guide_deflection" in histories else NAN,
        "energy_error_rel": max_abs(histories["energy_error"]) / impact_energy
        if "energy_error" in histories else NAN,
    }
    return out


def energy_ratios(summary, match_on: list[str]) -> np.ndarray:
    """Psi-bar(Delta, M) / Psi-bar(0, M) for each row of ``summary`` (a DataFrame).

    Rows are matched to the straight run (offset 0) with equal values in every column of
    ``match_on`` (striker mass and every other scene parameter). Where the straight run is
    absent or failed the ratio is NaN, with a warning naming how many.
    """
    import pandas as pd

    ok = summary[(summary["status"] == "ok") & (summary["offset_m"] == 0.0)]
    straight = ok.drop_duplicates(match_on).set_index(match_on)["energy_J"]
    keys = pd.MultiIndex.from_frame(summary[match_on]) if len(match_on) > 1 else summary[
        match_on[0]]
    ref = straight.reindex(keys).to_numpy(dtype=float)
    ratio = summary["energy_J"].to_numpy(dtype=float) / ref
    missing = int(np.sum(np.isnan(ref) & (summary["status"] == "ok").to_numpy()))
    if missing:
        warnings.warn(f"energy_ratio: no straight run (offset 0) to match for {missing} run(s)",
                      stacklevel=2)
    return ratio
