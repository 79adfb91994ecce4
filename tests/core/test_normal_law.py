"""The normal-law interface (core/normal_law.py) and its twins (granchain/contact_laws.py):
Thornton's elastic-perfectly-plastic law against its closed forms, run by the chain1d kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.contact_laws import HERTZ_LAW, THORNTON_LAW, thornton_restitution
from granchain.core.chain1d import integrate_chain1d, integrate_chain1d_dopri5
from granchain.core.contact import hertz_normal_root
from granchain.core.normal_law import HERTZ, LAW_PARAMS, LAW_STATE, THORNTON, normal_force
from granchain.core.structs import (
    Chain1d,
    Chain1dAdaptiveSteps,
    Chain1dFixedSteps,
    Chain1dLaws,
    Chain1dState,
    chain1d_samples,
)

R = 5e-3  # a 440C bead (docs/validity.md: p_y = C(nu) Y = 3.0 GPa)
RHO, E_STEEL, NU = 7800.0, 200e9, 0.28
M = 4.0 / 3.0 * math.pi * R**3 * RHO
P_Y = 3.0e9


def _impact(law: int, r_eff: float, e_eff: float, m1: float, m2: float | None,
            speed: float, alpha: float = 0.0, integrator: str = "verlet"):
    """One impact on the chain1d kernel of ``integrator`` (verlet, 80000 steps; dopri5, rtol
    1e-10): a sphere of mass m1 at ``speed`` onto a flat (``m2`` None: bead 1 on the fixed
    sensor face) or onto a sphere of mass m2 at rest, far from the sensor. Returns (e, the
    laws, the parameter row)."""
    m_eff = m1 if m2 is None else m1 * m2 / (m1 + m2)
    twin = THORNTON_LAW if law == THORNTON else HERTZ_LAW
    p = twin.params(r_eff, e_eff, m_eff, alpha, P_Y if law == THORNTON else None)
    if m2 is None:  # striker far above, bead 1 just touching the sensor face
        mass, length = np.array([1.0, m1]), np.array([R, R])
        height, velocity = np.array([10.0, R]), np.array([0.0, -speed])
    else:  # bead 1 just touching bead 2, which hangs 1 m above the sensor
        mass, length = np.array([1.0, m1, m2]), np.array([R, 2 * R, R])
        height = np.array([10.0, 1.0 + 3 * R, 1.0 + R])
        velocity = np.array([0.0, -speed, 0.0])
    n = mass.shape[0]
    params = np.tile(p, (n, 1))
    chain = Chain1d(mass=mass, contact_length=length, hertz_coef=np.full(n, p[0]),
                    tsuji_coef=np.full(n, p[1]), gravity=0.0)
    laws = Chain1dLaws(law=np.full(n, law, np.int64), params=params,
                       state=np.zeros((n, LAW_STATE)), dissipated_plastic=np.zeros(5))
    state = Chain1dState(height=height, velocity=velocity)
    # the run: 8 x the Hertz contact time scale (a yielding contact lasts longer)
    t_c = 8.0 * (m_eff * m_eff / (p[0] ** 2 * speed)) ** 0.2
    steps = 80000
    samples = chain1d_samples(5, n)
    if integrator == "dopri5":
        run = Chain1dAdaptiveSteps(sample_interval=t_c / 4, n_samples=5, rtol=1e-10,
                                   atol=1e-20, first_step=t_c / steps,
                                   energy_scale=0.5 * m_eff * speed**2, energy_tolerance=1e-6)
        status, _, _ = integrate_chain1d_dopri5(chain, state, run, samples, laws, None)
    else:
        run = Chain1dFixedSteps(dt=t_c / steps, n_steps=steps, sample_every=steps // 4,
                                energy_scale=0.5 * m_eff * speed**2, energy_tolerance=1e-6)
        status, _, _ = integrate_chain1d(chain, state, run, samples, laws, None)
    assert status == 0
    parting = state.velocity[1] if m2 is None else state.velocity[1] - state.velocity[2]
    return parting / speed, laws, p


# Thornton's e and plastic work through each chain1d integrator that runs it (issue 23 item
# 2: dopri5 at rtol 1e-10 measured within 6e-9 and 2.3e-8, Verlet 1e-9 and 1.5e-8)
RESTITUTION_TOLERANCE = {"verlet": (1e-6, 1e-5), "dopri5": (1e-7, 1e-7)}


@pytest.mark.parametrize("integrator", ["verlet", "dopri5"])
@pytest.mark.parametrize("flat", [True, False], ids=["sphere-flat", "sphere-sphere"])
def test_thornton_restitution_closed_form(flat, integrator):
    """issue 23 item 2: Thornton's (1997) closed-form e(v_y / v) within 1 % (here 1e-6 on
    Verlet, 1e-7 on DOPRI5: RESTITUTION_TOLERANCE) over a decade of impact speeds above
    yield, on a flat and on an equal sphere; the plastic work is the impact energy e^2 does
    not give back, and below yield e = 1 exactly as Hertz."""
    e_eff = E_STEEL / (2 * (1 - NU**2))  # steel on steel, a flat or a sphere
    r_eff, m2 = (R, None) if flat else (R / 2, M)
    m_eff = M if flat else M / 2
    v_y = THORNTON_LAW.yield_speed(THORNTON_LAW.params(r_eff, e_eff, m_eff, 0.0, P_Y), m_eff)
    e_tol, work_tol = RESTITUTION_TOLERANCE[integrator]
    for ratio in (0.5, 0.2, 0.1, 0.05):
        e, laws, _p = _impact(THORNTON, r_eff, e_eff, M, m2, v_y / ratio,
                              integrator=integrator)
        assert e == pytest.approx(thornton_restitution(ratio), rel=e_tol)
        work = 0.5 * m_eff * (v_y / ratio) ** 2
        assert laws.dissipated_plastic[-1] == pytest.approx((1 - e * e) * work, rel=work_tol)
    e, laws, _p = _impact(THORNTON, r_eff, e_eff, M, m2, 0.9 * v_y, integrator=integrator)
    assert e == pytest.approx(1.0, abs=1e-8)
    assert laws.dissipated_plastic[-1] == 0.0


def test_thornton_below_yield_is_hertz_bit_for_bit():
    """issue 23 item 2: below yield Thornton's force is Hertz's, bit for bit, damping on,
    through the one entry; and the entry's HERTZ branch is contact.hertz_normal_root's."""
    p = THORNTON_LAW.params(R, 1.1e11, M, 0.05, P_Y)
    d_y = p[5]
    state = np.zeros(LAW_STATE)
    for d in np.linspace(1e-9, d_y, 7):
        f, f_el, _k, _e = normal_force(THORNTON, p, state, d, 0.3)
        g, g_el, _root = hertz_normal_root(d, 0.3, p[0], p[1])
        assert (f, f_el) == (g, g_el)
        f, f_el, _k, _e = normal_force(HERTZ, p, state, d, -0.2)
        assert (f, f_el) == hertz_normal_root(d, -0.2, p[0], p[1])[:2]


def test_thornton_unloading_and_twin_agree():
    """issue 23 item 2: the kernel's loading curve, stiffness and stored energy are the twin's;
    unloading from delta_m is Hertzian about R_p from delta_p: (4/3) E* sqrt(R_p) (d - d_p)^1.5
    (Thornton's eq.), and reloading retraces it up to delta_m."""
    e_eff = 1.1e11
    p = THORNTON_LAW.params(R, e_eff, M, 0.0, P_Y)
    assert p.shape == (LAW_PARAMS,)
    d_y = p[5]
    state = np.zeros(LAW_STATE)
    d_m = 8 * d_y
    for d in np.linspace(0, d_m, 50)[1:]:
        f, _f_el, k, e = normal_force(THORNTON, p, state, d, 0.0)
        assert f == pytest.approx(THORNTON_LAW.force_at_overlap(p, d), rel=1e-12)
        assert k == pytest.approx(THORNTON_LAW.stiffness_at_force(p, f), rel=1e-9)
        assert THORNTON_LAW.overlap_at_force(p, f) == pytest.approx(d, rel=1e-12)
        assert THORNTON_LAW.overlap_at_work(p, THORNTON_LAW.work_at_overlap(p, d)) == (
            pytest.approx(d, rel=1e-9))
    f_m, d_p, r_p = THORNTON_LAW.unloading(p, d_m)
    assert e == pytest.approx(0.4 * f_m * (d_m - d_p), rel=1e-12)
    for d in (d_m, 0.5 * (d_p + d_m), d_p + 1e-3 * (d_m - d_p), d_p):
        f, _f_el, _k, e = normal_force(THORNTON, p, state, d, 0.0)
        assert f == pytest.approx(4 / 3 * e_eff * math.sqrt(r_p) * (d - d_p) ** 1.5, rel=1e-9,
                                  abs=1e-12 * f_m)
        assert e == pytest.approx(0.4 * f * (d - d_p), rel=1e-9, abs=1e-15)
    assert state[0] == d_m


def test_law_layout_mirrored():
    """issue 23 item 2: the twins' law ids and row columns are the kernel entry's."""
    from granchain import contact_laws
    from granchain.core import normal_law

    names = [n for n in dir(normal_law) if n.startswith(("PARAM_", "STATE_", "LAW_"))]
    assert len(names) == 14
    for name in [*names, "HERTZ", "THORNTON"]:
        assert getattr(contact_laws, name) == getattr(normal_law, name), name
    assert {law.law_id for law in contact_laws.LAWS.values()} == {normal_law.HERTZ,
                                                                   normal_law.THORNTON}
