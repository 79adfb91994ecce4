"""chain1d against analytic limits: Hertz impact, restitution, solitary waves, invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granchain.assembly import (
    bead_striker_hertz,
    effective_modulus,
    hertz_contact_time,
    reduced_mass,
    tsuji_coefficient,
)
from granchain.core.chain1d import (
    chain1d_contacts,
    chain1d_energy,
    integrate_chain1d,
    integrate_chain1d_dopri5,
    integrate_chain1d_ti,
    integrate_chain1d_undamped,
    runs_undamped,
)
from granchain.core.status import STATUS_OK
from granchain.core.structs import (
    CHAIN1D_CONTACT_ENERGY,
    CHAIN1D_GRAVITY_ENERGY,
    CHAIN1D_KINETIC_ENERGY,
    Chain1d,
    Chain1dAdaptiveSteps,
    Chain1dFixedSteps,
    Chain1dState,
    chain1d_samples,
)
from granchain.models import chain1d
from granchain.scene import nesterenko_speed
from tests.conftest import CONSERVATIVE, make_scene, with_solver

R, M_BEAD = 9.53e-3, 28.2e-3


def two_body_impact(m_striker: float, v: float, alpha: float, steps_per_contact: int = 4000):
    """A flat striker hits a free bead far from the sensor; returns (contact time, e, v_out)."""
    scene = make_scene({"contact.alpha_n": alpha}, mass=m_striker)
    a = bead_striker_hertz(scene)
    m_eff = reduced_mass(m_striker, M_BEAD)
    e_eff = effective_modulus(scene.beads.material, scene.striker.material)
    t_c = hertz_contact_time(m_eff, R, e_eff, v)
    dt = t_c / steps_per_contact
    chain = Chain1d(mass=np.array([m_striker, M_BEAD]), contact_length=np.array([R, R]),
                    hertz_coef=np.array([a, a]),
                    tsuji_coef=np.array([tsuji_coefficient(alpha, m_eff, a), 0.0]), gravity=0.0)
    # bead 1 m above the sensor: only the impact happens
    state = Chain1dState(height=np.array([1.0 + R, 1.0]), velocity=np.array([-v, 0.0]))
    n = 2 * steps_per_contact
    samples = chain1d_samples(n + 1, 2)
    run = Chain1dFixedSteps(dt=dt, n_steps=n, sample_every=1,
                            energy_scale=0.5 * m_striker * v * v, energy_tolerance=1.0)
    status, _, _ = integrate_chain1d(chain, state, run, samples, None, None)
    assert status == STATUS_OK
    f = samples.contact_force[:, 0]
    on = np.flatnonzero(f > 0)
    # the contact closes between the last positive sample and the next one
    last = on[-1]
    frac = f[last] / (f[last] - f[last + 1]) if f[last + 1] == 0 else 0.0
    duration = (last + min(frac, 1.0)) * dt
    e = (state.velocity[0] - state.velocity[1]) / v  # separation over approach speed
    return duration, t_c, e


@pytest.mark.parametrize("m_striker", [14.1e-3, 28.2e-3, 678e-3])
def test_hertz_two_body_contact_time_and_elastic_rebound(m_striker):
    duration, t_c, e = two_body_impact(m_striker, 0.443, alpha=0.0)
    assert duration == pytest.approx(t_c, rel=3e-3)  # 2.87 is Hertz's 2.9432 (15/16)^0.4
    assert e == pytest.approx(1.0, abs=1e-7)


def tsuji_restitution_reference(alpha: float) -> float:
    """e from the scalar Tsuji-Hertz ODE in dimensionless form, solved by scipy."""
    # x'' = -(x^1.5 + alpha x^0.25 x')+ with x(0)=0, x'(0)=1: e is independent of m, A, v.
    def rhs(_, y):
        x, xd = y
        f = max(0.0, max(x, 0.0) ** 1.5 + alpha * max(x, 0.0) ** 0.25 * xd) if x > 0 else 0.0
        return [xd, -f]

    def leave(_, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    sol = solve_ivp(rhs, (0, 50), [1e-12, 1.0], events=leave, rtol=1e-11, atol=1e-14)
    return -sol.y_events[0][0][1]


@pytest.mark.parametrize("alpha", [0.01, 0.1])
def test_tsuji_restitution_matches_scalar_ode_and_is_speed_independent(alpha):
    e_ref = tsuji_restitution_reference(alpha)
    e_slow = two_body_impact(28.2e-3, 0.1, alpha)[2]
    e_fast = two_body_impact(28.2e-3, 1.0, alpha)[2]
    assert e_slow == pytest.approx(e_ref, abs=2e-4)
    assert e_fast == pytest.approx(e_ref, abs=2e-4)
    if alpha == 0.01:  # the stated convention (m_ij): docs/model.md section 8 expects 0.98-0.99
        assert 0.98 <= e_ref <= 0.995


def test_solitary_wave_speed_matches_nesterenko():
    scene = make_scene({**CONSERVATIVE, "beads.count": 70, "solver.sample_rate": "10 MHz"},
                       mass=0.5 * M_BEAD)
    res = chain1d.simulate(scene)
    t, f = res.histories["t"], res.histories["contact_forces"]

    def peak_time(c):
        i = int(np.argmax(f[:, c]))
        y0, y1, y2 = f[i - 1:i + 2, c]
        return t[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (t[1] - t[0])

    c1, c2 = 30, 55
    speed = (c2 - c1) * 2 * R / (peak_time(c2) - peak_time(c1))
    f_m = 0.5 * (f[:, c1].max() + f[:, c2].max())
    assert f[:, c2].max() == pytest.approx(f[:, c1].max(), rel=0.01)  # a steady wave
    v_s = nesterenko_speed(scene, f_m)
    assert speed == pytest.approx(v_s, rel=0.03)
    assert speed > v_s  # the discrete chain is slightly faster than the long-wave limit


def test_energy_conserved_without_damping_and_gravity():
    for mass in (14.1e-3, 678e-3):
        res = chain1d.simulate(make_scene(CONSERVATIVE, mass=mass))
        err = np.abs(res.histories["energy_error"]).max() / res.meta["impact_energy_J"]
        assert err < 1e-6
        assert res.histories["energy_dissipated"][-1] == 0.0


def test_energy_conserved_without_damping_with_gravity():
    # the settled chain under gravity: contact, kinetic and gravitational energy exchange
    for mass in (14.1e-3, 678e-3):
        res = chain1d.simulate(make_scene({"contact.alpha_n": 0.0}, mass=mass))
        err = np.abs(res.histories["energy_error"]).max() / res.meta["impact_energy_J"]
        assert err < 1e-6
        assert res.histories["energy_dissipated"][-1] == 0.0


def test_damped_energy_balance_closes_with_the_dissipation_booked_per_contact():
    res = chain1d.simulate(make_scene({}, mass=14.1e-3))
    h, e_in = res.histories, res.meta["impact_energy_J"]
    assert h["energy_dissipated"][-1] > 0.1 * e_in  # damping does take energy out
    assert np.all(np.diff(h["energy_dissipated"]) >= 0.0)
    assert np.abs(h["energy_error"]).max() < 1e-6 * e_in


def _fixed_steps(dt: float, n_steps: int, sample_every: int = 1,
                 energy_tolerance: float = 1.0) -> Chain1dFixedSteps:
    return Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=sample_every,
                             energy_scale=1.0, energy_tolerance=energy_tolerance)


def _direct_energy(chain: Chain1d, state: Chain1dState) -> np.ndarray:
    """chain1d_energy's (kinetic, contact, gravity) at ``state``."""
    out = np.zeros(3)
    chain1d_energy(state.height, state.velocity, chain.contact_length, chain.hertz_coef,
                   chain.mass, chain.gravity, out)
    return out


def _verlet_state(scene, n_steps, dt=2e-7):
    """Run n_steps; return (chain, state, recorded force row, recorded energy row) at the
    end."""
    chain = chain1d.build_chain(scene)
    state = chain1d.initial_state(scene, chain)
    samples = chain1d_samples(2 if n_steps else 1, state.height.size)
    status, _, _ = integrate_chain1d(chain, state, _fixed_steps(dt, n_steps, max(n_steps, 1),
                                                                1e9), samples, None, None)
    assert status == STATUS_OK
    return chain, state, samples.contact_force[-1], samples.energy[-1]


def test_contact_energy_from_the_force_loop_equals_the_direct_hertz_formula():
    # the kernels book (2/5) d f_el from the force loop; chain1d_energy is (2/5) A d^(5/2)
    scene = make_scene({}, mass=56.5e-3)
    open_counts = []
    for n in (0, 2000, 20000):  # all contacts preloaded; the wave inside; gaps behind it
        chain, state, f_row, e_row = _verlet_state(scene, n)
        direct = _direct_energy(chain, state)
        contact, kinetic, gravity = (CHAIN1D_CONTACT_ENERGY, CHAIN1D_KINETIC_ENERGY,
                                     CHAIN1D_GRAVITY_ENERGY)
        assert e_row[contact] == pytest.approx(direct[contact], rel=1e-14)
        assert e_row[kinetic] == direct[kinetic] and e_row[gravity] == direct[gravity]
        open_counts.append(int((f_row == 0.0).sum()))
    assert open_counts[0] == 0 and open_counts[-1] > 5  # open contacts book exactly nothing

    # DOPRI5: its last sample (dense output at the final step's end) against the final state
    chain = chain1d.build_chain(scene)
    state = chain1d.initial_state(scene, chain)
    samples = chain1d_samples(501, state.height.size)
    run = Chain1dAdaptiveSteps(sample_interval=1e-6, n_samples=501, rtol=1e-8, atol=1e-12,
                               first_step=1e-8, energy_scale=1.0, energy_tolerance=1e9)
    status, _, _ = integrate_chain1d_dopri5(chain, state, run, samples, None, None)
    assert status == STATUS_OK
    assert samples.energy[-1, :3] == pytest.approx(_direct_energy(chain, state), rel=1e-10)


def test_contacts_are_branch_free_zero_when_open():
    # d <= 0 is evaluated at d = 0: exactly zero force, damping power and work, even closing
    z = np.array([1.0, 0.5])  # striker far above bead 1, bead 1 pressed 1 um into the sensor
    v = np.array([-3.0, 0.0])
    chain = Chain1d(mass=np.ones(2), contact_length=np.array([0.01, 0.5 + 1e-6]),
                    hertz_coef=np.array([1e10, 1e10]), tsuji_coef=np.array([50.0, 50.0]),
                    gravity=0.0)
    force, power, work = np.full(2, np.nan), np.full(2, np.nan), np.full(2, np.nan)
    chain1d_contacts(z, v, chain, force, power, work)
    assert force[0] == 0.0 and power[0] == 0.0 and work[0] == 0.0
    assert force[1] == pytest.approx(1e10 * 1e-9, rel=1e-9)  # A d^(3/2), at rest
    assert work[1] == pytest.approx(1e-6 * force[1], rel=1e-12) and power[1] == 0.0


def test_an_undamped_chain_skips_the_dampings_root_bit_for_bit():
    """Without damping (every Tsuji coefficient 0: Chain1d.damped False, as build_chain sets
    it) the contact loop leaves out the damping's square root and gives, bit for bit and
    with the same signed zeros, what the damped loop gives at gamma = 0: open, closing and
    opening contacts; and a whole undamped run by integrate_chain1d_undamped (whose step
    also skips the velocity predictor and the booking of a damping power that is exactly 0)
    is integrate_chain1d's, damped flag on or off: histories, extrema, largest overlaps,
    dissipation by contact, final state; with the sensor face and with a free end."""
    rng = np.random.default_rng(7)
    n = 23
    spacing = rng.uniform(0.01895, 0.01905, n - 1)  # about half the contacts overlapping
    z = np.concatenate([np.cumsum(spacing[::-1])[::-1], [0.0]]) + 0.01899
    v = rng.normal(0.0, 0.4, n)
    base = dict(mass=np.ones(n), contact_length=np.full(n, 0.019),
                hertz_coef=rng.uniform(1e9, 2e10, n), tsuji_coef=np.zeros(n), gravity=9.81)
    out = {}
    for damped in (True, False):
        arrays = [np.full(n, np.nan) for _ in range(3)]
        chain1d_contacts(z, v, Chain1d(**base, damped=damped), *arrays)
        out[damped] = arrays
    for a, b in zip(out[True], out[False], strict=True):
        assert a.tobytes() == b.tobytes()
    assert (out[False][0] > 0).sum() > 3 and (out[False][0] == 0).sum() > 3
    assert np.signbit(out[False][1]).any()  # the opening contacts' -0.0 power, kept
    scene = make_scene({"contact.alpha_n": 0.0}, mass=113e-3)
    chain = chain1d.build_chain(scene)
    assert not chain.damped and chain1d.build_chain(make_scene({}, mass=113e-3)).damped
    free = make_scene({"contact.alpha_n": 0.0, "far_end": "free", "solver.settle": False},
                      mass=113e-3)
    for case in (scene, free):
        chain = chain1d.build_chain(case)
        assert runs_undamped(chain, None)
        histories = []
        for c, kernel in ((chain, integrate_chain1d_undamped), (chain, integrate_chain1d),
                          (chain._replace(damped=True), integrate_chain1d)):
            state = chain1d.initial_state(case, c)
            samples = chain1d_samples(201, case.beads.count + 1)
            run = Chain1dFixedSteps(dt=5e-8, n_steps=4000, sample_every=20, energy_scale=1.0,
                                    energy_tolerance=1e9)
            assert kernel(c, state, run, samples, None)[0] == STATUS_OK
            histories.append(b"".join(np.ascontiguousarray(a).tobytes() for a in (
                samples.contact_force, samples.energy, samples.extrema, samples.max_overlap,
                samples.dissipated_by_contact, state.height, state.velocity)))
        assert histories[0] == histories[1] == histories[2]
        assert samples.contact_force[:, 0].max() > 0  # the striker hit the chain


def test_the_undamped_kernel_refuses_a_chain_whose_damping_or_cap_it_would_leave_out():
    """integrate_chain1d_undamped drops the damping's terms and runs the rigid sensor's
    contact: a damped chain, or one on a sensor cap, raises instead of losing them."""
    for overrides in ({}, {"contact.alpha_n": 0.0, "sensor.stiffness": 1e8,
                           "sensor.cap_mass": 0.01}):
        scene = make_scene(overrides, mass=113e-3)
        chain = chain1d.build_chain(scene)
        assert not runs_undamped(chain, None)
        run = Chain1dFixedSteps(dt=5e-8, n_steps=10, sample_every=5, energy_scale=1.0,
                                energy_tolerance=1e9)
        with pytest.raises(ValueError, match="expected runs_undamped"):
            integrate_chain1d_undamped(chain, chain1d.initial_state(scene, chain), run,
                                       chain1d_samples(3, scene.beads.count + 1), None)


@pytest.mark.parametrize("kernel", [integrate_chain1d, integrate_chain1d_ti])
def test_impulse_balance_with_gravity_and_damping(kernel):
    # Takahashi-Imada: the sum over bodies of its modified force telescopes to the sensor's
    # processed (recorded) force, so the balance is as exact as Verlet's
    scene = make_scene({}, mass=56.5e-3)
    chain = chain1d.build_chain(scene)
    state = chain1d.initial_state(scene, chain)
    dt, n = 2e-7, 10000
    p0 = float(np.dot(chain.mass, state.velocity))
    samples = chain1d_samples(n + 1, scene.beads.count + 1)
    status, _, _ = kernel(chain, state, _fixed_steps(dt, n), samples)
    assert status == STATUS_OK
    p1 = float(np.dot(chain.mass, state.velocity))
    sensor_impulse = np.trapezoid(samples.contact_force[:, -1], dx=dt)
    gravity_impulse = chain.mass.sum() * scene.gravity * n * dt
    assert sensor_impulse > 0.01
    assert p1 - p0 == pytest.approx(sensor_impulse - gravity_impulse, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("kernel", [integrate_chain1d, integrate_chain1d_ti])
def test_settled_chain_is_in_static_equilibrium(kernel):
    # (Takahashi-Imada: at rest every acceleration is zero, and so are its corrections)
    scene = make_scene({}, mass=14.1e-3)
    chain = chain1d.build_chain(scene)
    z = chain1d.initial_state(scene, chain).height
    z[0] += 1.0  # lift the striker away: the settled chain alone must stay put
    state = Chain1dState(height=z, velocity=np.zeros_like(z))
    n = 2000
    samples = chain1d_samples(n + 1, scene.beads.count + 1)
    z_start = z.copy()
    status, steps, rows = kernel(chain, state, _fixed_steps(1e-7, n), samples)
    assert (status, steps, rows) == (STATUS_OK, n, n + 1)  # every step run, every row written
    weight = scene.beads.count * scene.beads.mass * scene.gravity
    assert samples.contact_force[0, -1] == pytest.approx(weight, rel=1e-10)
    assert np.abs(z[1:] - z_start[1:]).max() < 1e-12


def test_peak_force_converges_at_second_order_in_dt():
    scene = make_scene(CONSERVATIVE, mass=28.2e-3)
    peaks = {}
    for k in (2, 4, 8, 64):  # dt = 1 us / k, samples on the same 1 MHz grid
        res = chain1d.simulate(with_solver(scene, dt=1e-6 / k))
        peaks[k] = res.histories["sensor_force"]
    i = int(np.argmax(peaks[64]))
    err = {k: abs(peaks[k][i] - peaks[64][i]) for k in (2, 4, 8)}
    order1 = math.log2(err[2] / err[4])
    order2 = math.log2(err[4] / err[8])
    assert 1.8 < order1 < 2.2
    assert 1.8 < order2 < 2.3
