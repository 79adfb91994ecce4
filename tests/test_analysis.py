"""Derived quantities against hand-computed values on synthetic half-sine force pulses."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pandas as pd
import pytest

from granchain import analysis, quantities
from granchain.config import SCHEMA
from granchain.quantities import AnalysisInputs
from tests.helpers_store import half_sine, half_sine_integrals

A_W = 1.0e10  # N / m^1.5, a Hertz coefficient of the right order for 440C on a flat
F0, T0, T = 400.0, 0.6e-3, 0.1e-3  # amplitude N, start s, duration s of the pulse
WINDOW, ARRIVAL_AT, FRACTION = 1.2e-3, 0.45e-3, 0.05
INPUTS = AnalysisInputs(window=WINDOW, arrival_at=ARRIVAL_AT, arrival_fraction=FRACTION,
                        preload="keep", a_wall=A_W, impact_energy=1e-3)


def derive(histories, **changes):
    return quantities.derive(histories, dataclasses.replace(INPUTS, **changes))


def sampled(dt: float = 1e-6, t_end: float = 2.5e-3) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    return t, half_sine(t, T0, T, F0)


def exact_arrival() -> float:
    return T0 + T / math.pi * math.asin(FRACTION)


def test_half_sine_closed_forms_by_quadrature():
    # The helper's Beta-function integrals, checked once by brute force.
    t = np.linspace(0.0, T, 200_001)
    f = F0 * np.sin(np.pi * t / T)
    momentum, psi_integral = half_sine_integrals(F0, T)
    assert np.trapezoid(f, t) == pytest.approx(momentum, rel=1e-9)
    assert np.trapezoid(f ** (5 / 3), t) == pytest.approx(psi_integral, rel=1e-8)


def test_arrival_is_the_first_crossing_of_the_fraction_of_the_peak():
    t, f = sampled()
    assert analysis.peak_force(f) == pytest.approx(F0, rel=1e-6)
    assert analysis.arrival_time(t, f, FRACTION) == pytest.approx(exact_arrival(), abs=2e-8)
    assert SCHEMA["analysis"]["arrival_fraction"].default == FRACTION  # the config's default
    # a later, larger fraction arrives later
    assert analysis.arrival_time(t, f, 0.5) > analysis.arrival_time(t, f, 0.05)


def test_arrival_ignores_a_preload_above_the_level():
    t, f = sampled()
    preload = np.where(t < 0.2e-3, 0.1 * F0, 0.0)  # starts above 5 % of the peak, then drops
    arrival = analysis.arrival_time(t, f + preload, FRACTION)
    assert arrival == pytest.approx(exact_arrival(), abs=2e-8)


def test_no_signal_has_no_arrival():
    t = np.linspace(0, 1e-3, 11)
    assert math.isnan(analysis.arrival_time(t, np.zeros_like(t), FRACTION))
    assert math.isnan(analysis.peak_force(np.array([])))


def test_window_places_the_arrival_at_arrival_at():
    t_i, t_f = analysis.analysis_window(0.7e-3, WINDOW, ARRIVAL_AT)
    assert t_i == pytest.approx(0.25e-3) and t_f == pytest.approx(1.45e-3)
    t, f = sampled()
    d = derive({"t": t, "sensor_force": f})
    assert d["arrival_s"] - d["window_start_s"] == pytest.approx(ARRIVAL_AT)
    assert d["window_end_s"] - d["window_start_s"] == pytest.approx(WINDOW)
    assert math.isnan(d["max_deflection_m"]) and math.isnan(d["energy_error_rel"])


@pytest.mark.parametrize("dt", [1e-6, 2.5e-7])
def test_momentum_and_psi_bar_against_the_closed_form(dt):
    t, f = sampled(dt)
    arrival = analysis.arrival_time(t, f, FRACTION)
    t_i, t_f = analysis.analysis_window(arrival, WINDOW, ARRIVAL_AT)
    momentum, psi_integral = half_sine_integrals(F0, T)
    expected_psi = 0.4 * A_W ** (-2 / 3) * psi_integral / WINDOW
    # trapezoid: second order; 100 samples per pulse at 1 MHz give ~1e-4
    rel = 3e-4 * (dt / 1e-6) ** 2
    assert analysis.impulse(t, f, t_i, t_f) == pytest.approx(momentum, rel=rel)
    assert analysis.transmitted_energy(t, f, t_i, t_f, A_W) == pytest.approx(expected_psi,
                                                                           rel=rel)


def test_psi_bar_equals_the_papers_sampled_sum():
    # MODEL.md: (2 / (5 f_s (t_f - t_i))) A_w^(-2/3) sum F^(5/3) over the window's samples
    dt = 1e-6
    t, f = sampled(dt)
    t_i, t_f = 0.2e-3, 0.2e-3 + WINDOW  # on sample points
    inside = (t >= t_i - dt / 2) & (t < t_f - dt / 2)
    paper = 2.0 / (5.0 * (1 / dt) * WINDOW) * A_W ** (-2 / 3) * np.sum(f[inside] ** (5 / 3))
    assert analysis.transmitted_energy(t, f, t_i, t_f, A_W) == pytest.approx(paper, rel=1e-9)


def test_window_edges_are_interpolated_not_snapped():
    t, f = sampled(1e-6)
    a = analysis.impulse(t, f, 0.2e-3, 0.65e-3)
    b = analysis.impulse(t, f, 0.2e-3, 0.65e-3 + 0.3e-6)  # between samples: a little more
    assert b > a
    assert b - a == pytest.approx(F0 * np.sin(np.pi * 0.05e-3 / T) * 0.3e-6, rel=1e-3)


def test_window_beyond_the_run_is_nan_and_before_it_holds_the_first_sample():
    t, f = sampled(1e-6, t_end=1.0e-3)
    assert math.isnan(analysis.impulse(t, f, 0.5e-3, 0.5e-3 + WINDOW))
    preload = 5.0
    early = analysis.window_integral(t, f + preload, -0.2e-3, 1.0e-3)
    momentum, _ = half_sine_integrals(F0, T)
    assert early == pytest.approx(momentum + preload * 1.2e-3, rel=1e-4)


def test_max_deflection_is_the_largest_magnitude():
    y = np.array([0.0, 1e-4, -3e-4, 2e-4])
    assert analysis.max_deflection(y) == pytest.approx(3e-4)
    t, f = sampled()
    d = derive({"t": t, "sensor_force": f, "guide_deflection": y,
                "energy_error": np.array([0.0, -2e-6])})
    assert d["max_deflection_m"] == pytest.approx(3e-4)
    assert d["energy_error_rel"] == pytest.approx(2e-3)


def summary(rows):
    return pd.DataFrame(rows, columns=["run_id", "status", "offset_m", "match_key", "energy_J"])


def test_energy_ratio_matches_on_the_key_not_on_mass_alone():
    s = summary([
        ("s1", "ok", 0.0, "k1", 2.0),
        ("s2", "ok", 0.0, "k2", 4.0),
        ("c1", "ok", 0.0114, "k1", 1.0),  # -> s1
        ("c2", "ok", 0.0405, "k2", 1.0),  # -> s2
        ("c3", "ok", 0.0114, "k3", 1.0),  # same mass as c1 elsewhere, but no straight twin
        ("sf", "failed", 0.0, "k4", np.nan),
        ("c4", "ok", 0.0114, "k4", 1.0),  # its straight run failed
        ("c5", "failed", 0.0114, "k1", np.nan),
    ])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = analysis.energy_ratios(s, ["match_key"])
    assert r[:4] == pytest.approx([1.0, 1.0, 0.5, 0.25])
    assert np.isnan(r[4]) and np.isnan(r[6]) and np.isnan(r[7]) and np.isnan(r[5])
    assert len(caught) == 1 and "2 run(s)" in str(caught[0].message)  # c3, c4 (ok rows)


def test_energy_ratio_without_any_straight_run_warns():
    s = summary([("c1", "ok", 0.0114, "k1", 1.0)])
    with pytest.warns(UserWarning, match="no straight run"):
        r = analysis.energy_ratios(s, ["match_key"])
    assert np.isnan(r[0])
    assert analysis.energy_ratios(summary([]), ["match_key"]).size == 0


def test_preload_is_reported_and_can_be_subtracted():
    t, f = sampled()
    static = 5.8
    total = derive({"t": t, "sensor_force": f + static})
    dynamic = derive({"t": t, "sensor_force": f + static}, preload="subtract")
    bare = derive({"t": t, "sensor_force": f})
    assert total["preload_N"] == dynamic["preload_N"] == pytest.approx(static)
    assert total["peak_force_N"] == pytest.approx(F0 + static)
    for key in ("peak_force_N", "arrival_s", "impulse_Ns", "energy_J"):
        assert dynamic[key] == pytest.approx(bare[key], rel=1e-12), key
    assert total["impulse_Ns"] == pytest.approx(bare["impulse_Ns"] + static * WINDOW, rel=1e-3)
    with pytest.raises(ValueError):
        derive({"t": t, "sensor_force": f}, preload="tare")
