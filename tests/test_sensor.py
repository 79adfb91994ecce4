"""The sensor as the experiment had it: a cap on a spring, and the transducer's low-pass
(issue 15 item 5; docs/model.md sections 2.6 and 6.5)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from granchain import analysis
from granchain.assembly import bead_bead_hertz, bead_sensor_hertz, bead_striker_hertz
from granchain.config import ConfigError, build_config
from granchain.core.chain1d import integrate_chain1d
from granchain.core.status import STATUS_OK
from granchain.core.structs import Chain1d, Chain1dFixedSteps, Chain1dState, chain1d_samples
from granchain.models import chain1d, chain1d_plan, dem
from granchain.models.base import (
    SimulationError,
    max_contact_frequency,
    peak_force_bound,
    simulate,
)
from granchain.quantities import AnalysisInputs, derive
from tests.scenes import CONSERVATIVE, REDUCED_STRIKER_MASS, make_scene, reduced_scene

# PCB 208C class values (docs/model.md section 2.6)
K_S = 1e9  # N/m
M_C = 5.2e-3  # kg
SENSOR = {"sensor.stiffness": "1 kN/um", "sensor.cap_mass": "5.2 g"}
A_W = 1.41e10  # N/m^1.5, about the bead-sensor Hertz coefficient


def _run_cap(mass, height, cap, gravity, periods=6.0, steps_per_period=2000):
    """chain1d's Verlet on a far striker (body 0) and one bead (body 1) on the cap."""
    chain = Chain1d(mass=np.array([1.0, mass]), contact_length=np.array([0.01, 0.01]),
                    hertz_coef=np.array([A_W, A_W]), tsuji_coef=np.zeros(2), gravity=gravity,
                    sensor_stiffness=K_S, sensor_cap_mass=M_C)
    state = Chain1dState(height=np.array([10.0, height]), velocity=np.zeros(2),
                         cap=np.array([cap, 0.0]))
    period = 2 * math.pi * math.sqrt(M_C / K_S)
    dt = period / steps_per_period
    n = int(periods * steps_per_period)
    samples = chain1d_samples(n + 1, 2)
    run = Chain1dFixedSteps(dt=dt, n_steps=n, sample_every=1, energy_scale=1e-6,
                            energy_tolerance=1e3)
    status, _, rows = integrate_chain1d(chain, state, run, samples, None, None)
    assert status == STATUS_OK and rows == n + 1
    return np.arange(n + 1) * dt, samples


def _maxima_times(t, y):
    """Times of the interior local maxima of y, refined by a parabola through three samples."""
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    return t[i] + 0.5 * (a - c) / (a - 2 * b + c) * (t[1] - t[0])


def test_a_released_cap_rings_at_sqrt_k_over_m():
    """issue 15 item 5: the cap released from a displaced state, the bead out of reach,
    reads k_s w0 cos(omega t), omega = sqrt(k_s / m_c) (Verlet's phase error (omega dt)^2 / 24)."""
    w0 = -1e-8
    t, samples = _run_cap(mass=0.03, height=1.0, cap=w0, gravity=0.0)
    omega = math.sqrt(K_S / M_C)
    expected = -K_S * w0 * np.cos(omega * t)
    assert np.max(np.abs(samples.sensor_signal - expected)) < 1e-4 * K_S * abs(w0)
    period = np.diff(_maxima_times(t, samples.sensor_signal)).mean()
    assert period == pytest.approx(2 * math.pi / omega, rel=1e-6)
    # its kinetic and spring energy are the whole account, kept to Verlet's ~(omega dt)^2 / 4
    energy = samples.energy.sum(axis=1)
    assert energy[0] == pytest.approx(0.5 * K_S * w0**2, rel=1e-12)
    assert np.ptp(energy) < 0.3 * (2 * math.pi / 2000) ** 2 * energy[0]


def test_a_force_step_through_the_contact_rings_at_the_caps_frequency():
    """issue 15 item 5: a bead resting (at its rigid-face overlap, force F0) on the unloaded
    cap is a force step F0 on it; a bead this heavy barely moves in a few cap periods, so the
    cap rings at omega = sqrt((k_s + k_c) / m_c) (k_c the contact's stiffness at F0; here
    1.6 % of k_s: omega within 0.8 % of sqrt(k_s / m_c)) and reads
    F0 k_s / (k_s + k_c) (1 - cos omega t): up to twice the step."""
    f0 = 5.81  # N: the paper chain's preload
    heavy = 1e6 * M_C
    gravity = f0 / heavy
    delta0 = (f0 / A_W) ** (2 / 3)
    t, samples = _run_cap(mass=heavy, height=0.01 - delta0, cap=0.0, gravity=gravity)
    k_c = 1.5 * A_W * math.sqrt(delta0)
    omega = math.sqrt((K_S + k_c) / M_C)
    signal = samples.sensor_signal
    period = np.diff(_maxima_times(t, signal)).mean()
    assert period == pytest.approx(2 * math.pi / omega, rel=3e-4)
    assert abs(period * math.sqrt(K_S / M_C) / (2 * math.pi) - 1) > 5e-3  # k_c shows
    assert signal.max() == pytest.approx(2 * f0 * K_S / (K_S + k_c), rel=1e-3)
    assert samples.contact_force[0, -1] == pytest.approx(f0, rel=1e-9)


def test_the_lowpass_follows_its_transfer_function():
    """issue 15 item 5: a sine through analysis.sensor_lowpass (causal 2nd-order Butterworth
    at f_c, bilinear at the sample rate f_s) comes out with |H| = 1 / sqrt(1 + (tan(pi f /
    f_s) / tan(pi f_c / f_s))^4) (1 / sqrt(1 + (f / f_c)^4) to 3 % at 100 kHz) and, at f_c,
    90 degrees late: causal, not zero-phase."""
    fs, fc = 1e6, 36e3
    t = np.arange(40000) / fs
    for f in (5e3, fc, 100e3):
        out = analysis.sensor_lowpass(t, np.sin(2 * math.pi * f * t), fc)
        late = t > 5e-3  # past the start's transient
        basis = np.column_stack([np.sin(2 * math.pi * f * t[late]),
                                 np.cos(2 * math.pi * f * t[late])])
        (s, c), *_ = np.linalg.lstsq(basis, out[late], rcond=None)
        ratio = math.tan(math.pi * f / fs) / math.tan(math.pi * fc / fs)
        assert math.hypot(s, c) == pytest.approx(1 / math.sqrt(1 + ratio**4), rel=1e-4), f
        if f == fc:
            assert math.atan2(c, s) == pytest.approx(-math.pi / 2, abs=1e-4)
    # steady state at the first sample: a constant passes unchanged (the preload)
    assert np.allclose(analysis.sensor_lowpass(t, np.full(t.size, 5.81), fc), 5.81,
                       rtol=1e-12)
    assert analysis.sensor_lowpass(t, np.ones(t.size), None) is not None


def test_the_settled_chain_sits_on_the_cap_compressed_by_f0_over_k_s():
    """issue 15 item 5: chain1d's settle with the sensor is the rigid one moved down by the
    cap's static compression F0 / k_s = N m g / k_s; the transducer reads F0 at t = 0."""
    on = make_scene(SENSOR, mass=14.1e-3)
    off = make_scene(mass=14.1e-3)
    z_on = chain1d.initial_state(on, chain1d.build_chain(on))
    z_off = chain1d.initial_state(off, chain1d.build_chain(off))
    f0 = on.beads.count * on.beads.mass * on.gravity
    assert z_on.cap[0] == pytest.approx(-f0 / K_S, rel=1e-12)
    assert np.allclose(z_on.height[1:] - z_off.height[1:], -f0 / K_S, rtol=0, atol=1e-15)
    result = chain1d.simulate(on)
    h = result.histories
    assert h["sensor_signal"][0] == pytest.approx(f0, rel=1e-9)
    assert h["sensor_force"][0] == pytest.approx(f0, rel=1e-9)
    assert result.time_bases["sensor_signal"] == "t" and result.units["sensor_signal"] == "N"


def test_dt_auto_respects_the_caps_oscillator():
    """issue 15 item 5: omega_max is at least sqrt((k_contact + k_s) / m_c), k_contact the
    stiffest contact's at the force bound."""
    on = make_scene(SENSOR, mass=678e-3)
    a_max = max(bead_bead_hertz(on), bead_striker_hertz(on), bead_sensor_hertz(on))
    k = 1.5 * a_max ** (2 / 3) * peak_force_bound(on) ** (1 / 3)
    assert max_contact_frequency(on) == pytest.approx(math.sqrt((k + K_S) / M_C), rel=1e-12)
    assert chain1d_plan.dt_max(on) < chain1d_plan.dt_max(make_scene(mass=678e-3)) / 2


@pytest.mark.parametrize("level", ["chain1d", "dem2d", "dem-fe"])
def test_the_energy_balance_closes_with_the_sensor_on(level):
    """issue 15 item 5: the cap's kinetic and spring energy in the account: conservative
    runs keep the energy to Verlet's accuracy, and with damping, friction and gravity on the
    balance closes as it does without the sensor."""
    for overrides, bound in ((CONSERVATIVE, 1e-6), ({}, 1e-5)):
        keys = {**SENSOR, **overrides}
        scene = reduced_scene(level, **{k.replace(".", "__"): v for k, v in keys.items()})
        result = (chain1d.simulate(scene) if level == "chain1d"
                  else dem.simulate(scene, level))
        h = result.histories
        error = np.abs(h["energy_error"]).max() / result.meta["impact_energy_J"]
        assert error < bound, (level, overrides, error)
        assert h["sensor_signal"].shape == h["sensor_force"].shape
        assert h["sensor_signal"].max() > 10 * h["sensor_signal"][0]  # the wave reached it
    if level != "chain1d":
        assert result.meta["settle_sensor_cap_m"] == pytest.approx(
            -h["sensor_force"][0] / K_S, rel=1e-9)


def test_with_the_sensor_off_nothing_changes():
    """issue 15 item 5: the keys at null keep the run id and add no history."""
    base = make_scene(mass=14.1e-3)
    explicit = make_scene({"sensor.stiffness": None, "sensor.cap_mass": None,
                           "analysis.sensor_bandwidth": None, "analysis.signal": "contact"},
                          mass=14.1e-3)
    assert explicit.run_id == base.run_id and not explicit.sensor_spring
    assert "sensor_signal" not in chain1d.simulate(base).histories


def test_the_transducer_signal_feeds_the_derived_values():
    """issue 15 item 5: analysis.signal: transducer analyses the filtered sensor_signal (the
    kernels' step peak is the contact force's, so the transducer's peak is its samples')."""
    scene = make_scene({**SENSOR, "analysis.signal": "transducer",
                        "analysis.sensor_bandwidth": "36 kHz"}, mass=14.1e-3)
    h = chain1d.simulate(scene).histories
    got = derive(h, AnalysisInputs.of_scene(scene), "chain1d")
    filtered = analysis.sensor_lowpass(h["t"], h["sensor_signal"], 36e3)
    assert got["peak_force_N"] == float(filtered.max())
    contact = derive(h, AnalysisInputs.of_scene(make_scene(SENSOR, mass=14.1e-3)), "chain1d")
    assert contact["peak_force_N"] >= float(h["sensor_force"].max())
    # the cap's inertia lets the crystal overshoot the contact force; the low-pass takes
    # some of that off
    assert contact["peak_force_N"] < got["peak_force_N"] < float(h["sensor_signal"].max())
    assert got["preload_N"] == pytest.approx(h["sensor_signal"][0], rel=1e-12)


def _refusal(raw: dict) -> str:
    with pytest.raises(ConfigError) as info:
        build_config({"offsets": [0], "striker": {"masses": ["14.1 g"]}, **raw}, "c.yaml")
    return str(info.value)


def test_refusals_in_one_line():
    """issue 15 item 5: one of the two keys alone, an integrator that does not carry the cap,
    a bandwidth without the transducer signal or past the Nyquist frequency."""
    assert _refusal({"sensor": {"stiffness": "1 kN/um"}}) == (
        "c.yaml: sensor.stiffness: expected sensor.cap_mass as well (the transducer is a cap "
        "of mass sensor.cap_mass on a spring sensor.stiffness), or neither, got '1 kN/um'")
    assert _refusal({"sensor": {"cap_mass": "5 g"}}).startswith(
        "c.yaml: sensor.cap_mass: expected sensor.stiffness as well")
    sensor = {"stiffness": "1 kN/um", "cap_mass": "5.2 g"}
    assert _refusal({"sensor": sensor, "solver": {"integrator": "takahashi_imada"}}) == (
        "c.yaml: solver.integrator: expected verlet or dopri5 with sensor.stiffness and "
        "sensor.cap_mass set (takahashi_imada: its stiffness product K M^-1 F has no row for "
        "the cap), got 'takahashi_imada'")
    build_config({"offsets": [0], "striker": {"masses": ["14.1 g"]}, "sensor": sensor,
                  "solver": {"integrator": "dopri5"}}, "c.yaml")  # DOPRI5 carries the cap
    assert _refusal({"analysis": {"sensor_bandwidth": "36 kHz"}}) == (
        "c.yaml: analysis.sensor_bandwidth: expected null unless analysis.signal is "
        "transducer (the low-pass is the transducer's), got '36 kHz'")
    assert _refusal({"analysis": {"sensor_bandwidth": "600 kHz", "signal": "transducer"}}) == (
        "c.yaml: analysis.sensor_bandwidth: expected a frequency below half of "
        "solver.sample_rate (500000 Hz), got '600 kHz'")
    for message in (_refusal({"sensor": {"stiffness": "1 kN/um"}}),):
        assert "\n" not in message


def test_a_run_refuses_the_cap_on_takahashi_imada_as_the_config_does():
    """issue 23: the sensor-cap refusal is declared once, on the integrator
    (registry.Integrator.refuses_sensor_cap): a scene that reaches models.base.simulate
    without the config's check gets the config's own words."""
    scene = make_scene(SENSOR, mass=REDUCED_STRIKER_MASS)
    scene = dataclasses.replace(scene, solver=dataclasses.replace(
        scene.solver, integrator="takahashi_imada"))
    with pytest.raises(SimulationError) as caught:
        simulate(scene)
    assert str(caught.value) == (
        "solver.integrator must be verlet or dopri5 with sensor.stiffness and sensor.cap_mass "
        "set (takahashi_imada: its stiffness product K M^-1 F has no row for the cap)")


def _sensor_run(level: str, **solver: object):
    keys = {**SENSOR, **{f"solver.{k}": v for k, v in solver.items()}}
    if level == "chain1d":
        return chain1d.simulate(make_scene(keys, mass=REDUCED_STRIKER_MASS))
    scene = reduced_scene(level, **{k.replace(".", "__"): v for k, v in keys.items()})
    return dem.simulate(scene, level)


@pytest.mark.parametrize("level", ["chain1d", "dem-fe"])
def test_dopri5_carries_the_cap_as_verlet_does(level):
    """issue 15 item 5: DOPRI5 with the sensor on (the cap's (w, w') as states in the error
    norm) agrees with Verlet at a quarter of the auto step on sensor_signal and sensor_force.
    Verlet's error is second order: at dt_safety 0.25 both differ from DOPRI5 (rtol 1e-8) by
    2e-6 of the peak or less (measured: 1e-7 chain1d, 1.6e-6 signal / 3e-7 force dem-fe),
    so 1e-5 of the peak is a bound with margin that a cap left out (a fixed face: the
    signal would be missing, the force off by the cap's ring, ~1e-1) cannot meet. The
    energy balance closes to DOPRI5's accuracy with the cap's energies in it."""
    adaptive = _sensor_run(level, integrator="dopri5")
    fine = _sensor_run(level, dt_safety=0.25)
    assert adaptive.meta["integrator"] == "dopri5"
    for key in ("sensor_signal", "sensor_force"):
        a, b = adaptive.histories[key], fine.histories[key]
        assert a.shape == b.shape
        peak = np.abs(b).max()
        assert np.abs(a - b).max() < 1e-5 * peak, (key, np.abs(a - b).max() / peak)
    h = adaptive.histories
    assert h["sensor_signal"].max() > 10 * h["sensor_signal"][0]  # the wave reached it
    assert np.abs(h["energy_error"]).max() < 1e-6 * adaptive.meta["impact_energy_J"]


def test_dopri5_keeps_the_caps_energy_in_a_conservative_run():
    """issue 15 item 5: damping and gravity off, the cap's kinetic and spring energy in the
    account: DOPRI5 (chain1d) keeps the total to 1e-7 of the impact energy."""
    scene = make_scene({**SENSOR, **CONSERVATIVE, "solver.integrator": "dopri5"},
                       mass=REDUCED_STRIKER_MASS)
    result = chain1d.simulate(scene)
    h = result.histories
    assert np.abs(h["energy_error"]).max() < 1e-7 * result.meta["impact_energy_J"]
    assert h["energy_dissipated"].max() == 0.0
