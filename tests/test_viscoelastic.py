"""Viscoelastic guides (issue 15 item 2): the Prony series, its constant-loss fit, the config
keys, and the Maxwell arms in the beam against theory (docs/model.md section 14)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain import viscoelastic
from granchain.assembly import bead_guide_contact_frequency, guide_contact_material
from granchain.config import ConfigError, build_config
from granchain.core.beam import build_frame, internal_force, stiffness_local
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.prony import arm_table, prony_energy, prony_forces, visco_state
from granchain.core.structs import (
    DISSIPATED_VISCOELASTIC,
    FLAG_VISCOELASTIC,
    SLOW_DISSIPATED,
    SLOW_ENERGY,
    Dem2dVerletRun,
    dem2d_histories,
)
from granchain.models.dem import initial_state, setup, simulate
from tests.scenes import make_scene, reduced_scene, with_solver

E_INF = 0.46e9


def _material_config(**props) -> dict:
    return {"materials": {"visco": {"youngs_modulus": "0.46 GPa", "poisson_ratio": 0.46,
                                    "density": 4302, **props}},
            "guides": {"material": "visco"}}


# --- the constant-loss fit ----------------------------------------------------------------


@pytest.mark.parametrize("eta, band", [(0.1, (1.0, 1e4)), (0.05, (1.0, 1e4)), (0.15, (1.0, 1e4)),
                                       (0.02, (10.0, 1e3)), (0.3, (0.5, 3e3)),
                                       (0.1, (1.0, 1e6))])
def test_constant_loss_fit_holds_tan_delta_over_the_band(eta, band):
    """issue 15 item 2: the fitted arms give tan delta = loss_factor within FIT_TOLERANCE (7 %)
    over the whole band, and E'(reference) = youngs_modulus exactly."""
    relaxed, arms = viscoelastic.fit_constant_loss(eta, band, 10.0, E_INF)
    f = np.logspace(math.log10(band[0]), math.log10(band[1]), 500)
    tan = np.array([viscoelastic.loss_tangent(relaxed, arms, x) for x in f])
    assert np.abs(tan / eta - 1).max() < viscoelastic.FIT_TOLERANCE
    assert viscoelastic.storage_modulus(relaxed, arms, 10.0) == pytest.approx(E_INF, rel=1e-12)
    assert 0 < relaxed < E_INF
    assert len(arms) <= round(math.log10(band[1] / band[0])) + 3  # one per decade, one beyond


def test_ptfe_viscoelastic_is_the_documented_constant_loss_material():
    """issue 15 item 2: the default ptfe_viscoelastic (tan delta 0.1 over 1 Hz - 10 kHz,
    E' = 0.46 GPa at 10 Hz) and what its numbers come to (docs/model.md section 14)."""
    m = build_config({"guides": {"material": "ptfe_viscoelastic"}}).scenes[0].guides.material
    assert (m.loss_factor, m.loss_band, m.reference_frequency) == (0.1, (1.0, 1e4), 10.0)
    relaxed, arms = viscoelastic.relaxed_and_arms(m)
    assert relaxed / 0.46e9 == pytest.approx(0.7844, abs=1e-3)
    assert viscoelastic.instantaneous_modulus(m) / 0.46e9 == pytest.approx(1.7016, abs=1e-3)
    # E' rises from 0.39 GPa at 1 Hz to 0.72 GPa at 10 kHz (a constant tan delta of 0.1 over
    # four decades needs a rise of about 10^(4 x 2 x 0.1 / pi) = 1.8x, Kramers-Kronig)
    assert viscoelastic.modulus_at(m, 1.0) / 1e9 == pytest.approx(0.3945, abs=1e-3)
    assert viscoelastic.modulus_at(m, 1e4) / 1e9 == pytest.approx(0.7198, abs=1e-3)
    assert [round(e / 1e6, 1) for e, _ in arms] == [66.0, 66.0, 78.1, 87.7, 124.0]


# --- config ---------------------------------------------------------------------------------


def test_prony_and_loss_keys_read_units():
    """issue 15 item 2: prony arms as [E_k, tau_k] with units, youngs_modulus = E_inf."""
    m = build_config(_material_config(prony=[["120 MPa", "1 ms"], [5e7, 0.1]])).scenes[0]
    m = m.guides.material
    assert m.prony == ((120e6, 1e-3), (5e7, 0.1)) and m.viscoelastic
    assert viscoelastic.relaxed_and_arms(m) == (0.46e9, ((120e6, 1e-3), (5e7, 0.1)))


@pytest.mark.parametrize("props, message", [
    ({"prony": [["120 MPa", "1 ms"]], "loss_factor": 0.1, "loss_band": ["1 Hz", "1 kHz"]},
     "<config>: materials.visco.loss_factor: expected either prony or loss_factor, not both "
     "(prony is given: [[120 MPa, 1 ms]]), got 0.1"),
    ({"loss_factor": 0.1},
     "<config>: materials.visco.loss_band: expected [f_lo, f_hi], the band over which "
     "loss_factor holds (e.g. [1 Hz, 10 kHz]), got null"),
    ({"loss_band": ["1 Hz", "1 kHz"]},
     "<config>: materials.visco.loss_band: expected no value without loss_factor (it shapes "
     "the constant-loss fit only), got [1 Hz, 1 kHz]"),
    ({"reference_frequency": "20 Hz"},
     "<config>: materials.visco.reference_frequency: expected no value without loss_factor "
     "(it shapes the constant-loss fit only), got '20 Hz'"),
    ({"prony": [["120 MPa", "-1 ms"]]},
     "<config>: materials.visco.prony[0]: expected a positive, finite modulus and relaxation "
     "time, got [120 MPa, -1 ms]"),
    ({"prony": [["120 MPa"]]},
     "<config>: materials.visco.prony[0]: expected [E_k, tau_k] (a modulus and a relaxation "
     "time), got [120 MPa]"),
    ({"prony": [["1 ms", "120 MPa"]]},
     "<config>: materials.visco.prony[0]: expected [E_k, tau_k] (a modulus and a relaxation "
     "time), got [1 ms, 120 MPa]: "),
    ({"prony": []},
     "<config>: materials.visco.prony: expected a non-empty list of [E_k, tau_k] Maxwell arms, "
     "each a positive modulus and a positive relaxation time (e.g. [[120 MPa, 1 ms]]), got []"),
    ({"loss_factor": 0.1, "loss_band": ["1 kHz", "1 Hz"]},
     "<config>: materials.visco.loss_band: expected [f_lo, f_hi], two frequencies with 0 < "
     "f_lo < f_hi (e.g. [1 Hz, 10 kHz]), got [1 kHz, 1 Hz]"),
    ({"loss_factor": 1.5, "loss_band": ["1 Hz", "1 kHz"]},
     "<config>: materials.visco.loss_factor: expected a loss factor tan delta below 1, got 1.5"),
    ({"loss_factor": 0.99, "loss_band": ["1 mHz", "1 GHz"], "reference_frequency": "1 GHz"},
     "<config>: materials.visco.loss_factor: expected a loss factor a Prony series can fit "
     "over loss_band (the fitted arms miss it by up to 52 % over the band, more than 7 %), "
     "got 0.99"),
])
def test_viscoelastic_config_errors_are_one_line(props, message):
    """issue 15 item 2: both forms refused together, the loss factor needs its band, the
    band's keys need the loss factor, arms and bands are checked, a fit without a positive
    relaxed modulus is refused; one line naming the key and the value as typed."""
    with pytest.raises(ConfigError) as info:
        build_config(_material_config(**props))
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(message)


def test_only_the_guides_may_be_viscoelastic():
    """issue 15 item 2: a viscoelastic bead, striker or sensor material is refused."""
    raw = _material_config(prony=[["120 MPa", "1 ms"]])
    raw["beads"] = {"material": "visco"}
    with pytest.raises(ConfigError, match=r"^<config>: beads.material: expected an elastic "
                       r"material \(only guides.material may have prony or loss_factor\), "
                       r"got 'visco'$"):
        build_config(raw)


def test_elastic_materials_are_unchanged():
    """issue 15 item 2: a material without prony / loss_factor is exactly today's: same run
    id as main's pinned paper ids (tests/test_run_ids.py), its own modulus everywhere."""
    scene = make_scene(offset=40.5e-3, mass=14.1e-3)
    assert guide_contact_material(scene) is scene.guides.material
    assert viscoelastic.relaxed_and_arms(scene.guides.material) == (0.46e9, ())


def test_contact_modulus_is_the_storage_modulus_at_the_contact_frequency():
    """issue 15 item 2: the bead-guide Hertz law takes E'(1 / t_c), t_c the Hertz impact time
    of a bead on the guide at v0 with that modulus (iterated once)."""
    from granchain.assembly import effective_modulus, hertz_contact_time

    scene = make_scene({"guides.material": "ptfe_viscoelastic"}, offset=40.5e-3, mass=14.1e-3)
    f = bead_guide_contact_frequency(scene)
    e = guide_contact_material(scene).youngs_modulus
    m = scene.guides.material
    assert e == viscoelastic.modulus_at(m, f)
    contact = guide_contact_material(scene)
    t_c = hertz_contact_time(scene.beads.mass, 0.656 * scene.beads.radius,
                             effective_modulus(scene.beads.material, contact),
                             scene.striker.impact_velocity)
    assert 1 / t_c == pytest.approx(f, rel=5e-3)  # the fixed point, to one iteration (0.34 %)
    assert 1.2e3 < f < 2.2e3 and e / 0.46e9 == pytest.approx(1.386, abs=0.01)


# --- the arms in the beam -------------------------------------------------------------------


def test_arm_forces_are_the_stiffness_of_their_modulus():
    """issue 15 item 2: an arm with tau -> infinity loaded from zero over one step is an
    elastic spring E_k: its nodal forces are E_k / E_inf times the frame's K u (the Gauss
    points integrate the element exactly), its stored energy (1/2) u^T K_k u."""
    ang = math.radians(17)
    nodes = np.array([[0.0, 0.0], [0.03 * math.cos(ang), 0.03 * math.sin(ang)],
                      [0.05, 0.04]])
    angles = np.array([ang, ang + 0.2, ang + 0.5])
    area, inertia = 1.3e-4, 2.2e-9
    frame = build_frame([(nodes, angles)], E_INF, area, inertia, 2000.0)
    arms = arm_table(((0.25 * E_INF, 1e30),), area, inertia)
    u = np.random.default_rng(3).normal(size=frame.n_dof) * 1e-5
    visco = visco_state(2, arms)
    f_arm = np.zeros(frame.n_dof)
    prony_forces(1e-6, u / 1e-6, frame.elem_nodes, frame.elem, arms, visco, f_arm, np.zeros(6))
    f_k = np.zeros(frame.n_dof)
    internal_force(u, frame.elem_nodes, frame.elem, f_k)
    np.testing.assert_allclose(f_arm, 0.25 * f_k, rtol=1e-9, atol=1e-12 * np.abs(f_k).max())
    assert prony_energy(frame.elem, arms, visco) == pytest.approx(
        0.125 * u @ (frame.stiffness @ u), rel=1e-9)
    assert stiffness_local(1.0, 1.0, 1.0)[1, 1] == 12.0  # the layout the kernel assumes


def _cantilever(tau: float, modulus: float, elements: int = 10):
    """A straight vertical cantilever (clamped at the bottom), 0.2 m, the paper's section."""
    length, radius = 0.2, 6.35e-3
    area, inertia = math.pi * radius**2, math.pi * radius**4 / 4
    y = np.linspace(0.0, length, elements + 1)
    nodes = np.column_stack([np.zeros_like(y), y])
    frame = build_frame([(nodes, np.full(y.size, math.pi / 2))], E_INF, area, inertia, 4302.0,
                        fixed=[(0, 0), (0, 1), (0, 2)])
    return frame, arm_table(((modulus, tau),), area, inertia), length, inertia


def test_a_static_load_creeps_as_the_single_arm_compliance_predicts():
    """issue 15 item 2: a tip load P held on a cantilever of one Maxwell arm (E_1, tau) over
    E_inf (quasi-static, each step's equilibrium on the kernel's arm forces): the tip
    deflection follows P L^3 / (3 I) J(t), the creep compliance of the standard linear solid
    J(t) = 1/E_inf - (1/E_inf - 1/E_0) exp(-t / tau_c), tau_c = tau E_0 / E_inf, E_0 = E_inf +
    E_1 (the correspondence principle: every section obeys the same law)."""
    tau, e1 = 0.01, 0.6 * E_INF
    frame, arms, length, inertia = _cantilever(tau, e1)
    free = np.flatnonzero(frame.free)
    n = frame.n_dof
    tip = 3 * (frame.nodes.shape[0] - 1) + 1  # lateral DOF of the top node
    load = np.zeros(n)
    load[tip] = 0.5  # N
    dt = tau / 200
    q = np.zeros(6)

    def residual(u, du, visco):
        f = load.copy()
        internal_force(u + du, frame.elem_nodes, frame.elem, f)
        v = visco.copy()
        prony_forces(dt, du / dt, frame.elem_nodes, frame.elem, arms, v, f, q)
        return f[free], v

    u = np.zeros(n)
    visco = visco_state(frame.elem_nodes.shape[0], arms)
    # the residual is affine in the step's increment: its matrix once, by columns
    r0, _ = residual(u, np.zeros(n), visco)
    tangent = np.empty((free.size, free.size))
    for j, dof in enumerate(free):
        du = np.zeros(n)
        du[dof] = 1e-6
        tangent[:, j] = (residual(u, du, visco)[0] - r0) / 1e-6
    e0 = E_INF + e1
    tau_c = tau * e0 / E_INF
    times, tips = [], []
    # the load is applied at t = 0 (the first step takes the instantaneous response)
    for step in range(1, 3001):  # 15 tau = 9.4 tau_c
        r0, _ = residual(u, np.zeros(n), visco)
        du = np.zeros(n)
        du[free] = np.linalg.solve(tangent, -r0)
        _, visco = residual(u, du, visco)
        u += du
        times.append(step * dt)
        tips.append(u[tip])
    # the first step ramps the strain from 0 over dt: to second order, a load applied at dt / 2
    t = np.array(times) - 0.5 * dt
    compliance = 1 / E_INF - (1 / E_INF - 1 / e0) * np.exp(-t / tau_c)
    expected = 0.5 * length**3 / (3 * inertia) * compliance
    np.testing.assert_allclose(np.array(tips), expected, rtol=2e-5)
    assert tips[-1] / tips[0] == pytest.approx(e0 / E_INF, rel=1e-3)  # creep ratio E_0 / E_inf


def _free_vibration(material_props: dict, periods: float = 12.0):
    """The right guide of a reduced dem-fe scene (bottom clamped, top held sideways), beads
    moved away, set vibrating in its first mode (of the frame at E_inf); the deflection at
    mid-height, sampled 100 times a period, and the setup."""
    scene = reduced_scene("dem-fe", gravity=0.0, solver__settle=False,
                          striker__impact_velocity=0.443,
                          **{f"materials__visco__{k}": v for k, v in material_props.items()},
                          materials__visco__youngs_modulus="0.46 GPa",
                          materials__visco__poisson_ratio=0.46,
                          materials__visco__density=4302, guides__material="visco")
    s = setup(scene, "dem-fe")
    x = initial_state(s)
    x.pos[:, 0] += 1.0  # away from the guides
    x.striker[:] = (10.0, 0.0)
    w, modes = s.frame.eigen(1, guide=1)
    x.guide_vel[:] = modes[:, 0] * (1e-3 / np.abs(modes[:, 0]).max())
    period = 2 * math.pi / w[0]
    dt = 0.2 / s.max_frequency
    every = max(1, int(period / 100 / dt))
    n_steps = int(periods * period / dt)
    out = dem2d_histories(2, n_steps // every + 1, s.monitor)
    run = Dem2dVerletRun(dt=dt, n_steps=n_steps, fast_every=n_steps, slow_every=every,
                         energy_scale=1.0, energy_tolerance=1e9)
    status, *_ = integrate_dem2d(s.model, x, run, out, None, None, None, mechanisms_of(s.model))
    assert status == 0
    return np.arange(out.slow.shape[0]) * dt * every, out.slow[:, 0], w[0], s, out


def _peaks(t, y):
    """(times, values) of the maxima of y, refined by a parabola through three samples."""
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    h = t[1] - t[0]
    return t[i] + shift * h, b - 0.25 * (a - c) * shift


def test_free_vibration_decays_with_the_decrement_of_the_complex_modulus():
    """issue 15 item 2: a single arm with its loss peak near the guide's first mode. The
    mode's complex frequency solves s^2 + w_inf^2 E(s) / E_inf = 0, E(s) = E_inf + E_1 s tau /
    (1 + s tau) (the modes of a uniformly viscoelastic beam are the elastic ones): the run's
    logarithmic decrement and frequency match it, and, to the small-loss approximation,
    delta = pi tan delta(f) and f = f_inf sqrt(E'(f) / E_inf)."""
    frame_w = setup(reduced_scene("dem-fe"), "dem-fe").frame.eigen(1, guide=1)[0][0]
    tau, e1 = 1.0 / frame_w, 0.2 * E_INF  # loss peak at the mode (w tau ~ 1)
    t, y, w_inf, s, _ = _free_vibration({"prony": [[e1, tau]]})
    times, values = _peaks(t, y)
    times, values = times[2:], values[2:]  # the relaxation transient (rate ~1/tau) gone
    decrement = np.mean(np.log(values[:-1] / values[1:]))
    frequency = 1 / np.mean(np.diff(times))
    # the exact pair: roots of (s^2 + w^2)(1 + s tau) + w^2 r s tau = 0, r = E_1 / E_inf
    r = e1 / E_INF
    roots = np.roots([tau, 1.0, w_inf**2 * tau * (1 + r), w_inf**2])
    pair = roots[np.argmax(roots.imag)]
    exact_decrement = -2 * math.pi * pair.real / pair.imag
    exact_frequency = pair.imag / (2 * math.pi)
    assert decrement == pytest.approx(exact_decrement, rel=3e-3)
    assert frequency == pytest.approx(exact_frequency, rel=1e-3)
    arms = ((e1, tau),)
    tan = viscoelastic.loss_tangent(E_INF, arms, frequency)
    # small loss (tan delta ~ 0.09 here): within 5 %
    assert decrement == pytest.approx(math.pi * tan, rel=0.05)
    f_storage = w_inf / (2 * math.pi) * math.sqrt(
        viscoelastic.storage_modulus(E_INF, arms, frequency) / E_INF)
    assert frequency == pytest.approx(f_storage, rel=0.01)
    assert frequency > 1.03 * w_inf / (2 * math.pi)  # stiffer than the relaxed beam


def test_free_vibration_of_ptfe_viscoelastic_follows_the_storage_modulus():
    """issue 15 item 2: the constant-loss material (tan delta = 0.1 over 1 Hz - 10 kHz): the
    decrement is pi tan delta at the mode (within the fit's ripple and the small-loss
    approximation), the frequency that of E'(f); and the energy balance closes with the
    arms' loss booked in energy_dissipated_viscoelastic."""
    t, y, w_inf, s, out = _free_vibration({"loss_factor": 0.1, "loss_band": ["1 Hz", "10 kHz"]})
    times, values = _peaks(t, y)
    times, values = times[2:], values[2:]
    decrement = np.mean(np.log(values[:-1] / values[1:]))
    frequency = 1 / np.mean(np.diff(times))
    relaxed, arms = viscoelastic.fit_constant_loss(0.1, (1.0, 1e4), 10.0, E_INF)
    assert decrement == pytest.approx(math.pi * 0.1, rel=0.08)
    assert decrement == pytest.approx(math.pi * viscoelastic.loss_tangent(relaxed, arms,
                                                                          frequency), rel=0.03)
    f_storage = w_inf / (2 * math.pi) * math.sqrt(
        viscoelastic.storage_modulus(relaxed, arms, frequency) / relaxed)
    assert frequency == pytest.approx(f_storage, rel=0.01)
    assert s.model.flags[FLAG_VISCOELASTIC] == 1
    slow = out.slow
    total = slow[:, SLOW_ENERGY:].sum(axis=1)  # the energies and every dissipation
    # most of the energy went into the arms
    assert slow[-1, SLOW_DISSIPATED + DISSIPATED_VISCOELASTIC] > 0.5 * total[0]
    assert np.abs(total - total[0]).max() < 1e-4 * total[0]


def _viscoelastic_run(dt_factor: float, material: str = "ptfe_viscoelastic"):
    scene = reduced_scene("dem-fe", guides__material=material, solver__t_end="2 ms")
    scene = with_solver(scene, dt=2e-7 * dt_factor)
    return simulate(scene, "dem-fe")


def test_energy_balance_closes_at_second_order_with_viscoelastic_guides():
    """issue 15 item 2: everything on (gravity, settle, Tsuji and tangential damping,
    friction) and the guides viscoelastic: the energy balance error falls about 4x per
    halving of dt, and the arms' loss is booked (and converges)."""
    runs = [_viscoelastic_run(f) for f in (2.0, 1.0, 0.5)]
    errors = [np.abs(r.histories["energy_error"]).max() / r.meta["impact_energy_J"]
              for r in runs]
    losses = [r.histories["energy_dissipated_viscoelastic"][-1] for r in runs]
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0
    assert errors[1] < 1e-4
    assert losses[1] > 0
    assert abs(losses[1] - losses[2]) < 0.5 * abs(losses[0] - losses[1])
    assert abs(losses[1] - losses[2]) < 1e-5 * losses[2]


# a top plate on the linkage's springs (tests/test_top_plate.py's), reduced_scene's spelling
PLATE = {"guides__top_fixed": (), "guides__top_plate__mass": "200 g",
         "guides__top_plate__inertia": "1e-4 kg*m^2",
         "guides__top_plate__lateral_stiffness": "1e4 N/m",
         "guides__top_plate__rotational_stiffness": "10 N*m"}


def test_the_top_plate_takes_the_arms_forces_on_its_top_nodes():
    """docs/model.md section 16.1: viscoelastic guides clamped to a top plate. The arms'
    forces on the guides' top nodes go to the plate (core.top_plate.plate_gather, after the
    arms, in Verlet's step and in DOPRI5's stage); left on the condensed top nodes they were
    lost, and the balance missed (measured without the gather: 3.8e-3 of the impact energy
    here at 2e-7 s, 1.1e-2 on the paper scene at 113 g over 5 ms; DOPRI5's 5.3e-4 at 0.6 ms).
    Everything on, as the plate-free test above: the error falls about 4 times per halving
    of dt (asserted > 3; measured 4.04, 4.02), below 2e-5 of the impact energy at 2e-7 s
    (measured 5.5e-6), the arms dissipating over a thousand times that; DOPRI5 over the
    first 0.6 ms books Verlet's loss (1e-4) and closes its balance to rtol's order (1e-7;
    measured 3.9e-9)."""
    runs = []
    for f in (2.0, 1.0, 0.5):
        scene = reduced_scene("dem-fe", guides__material="ptfe_viscoelastic",
                              solver__t_end="2 ms", **PLATE)
        runs.append(simulate(with_solver(scene, dt=2e-7 * f), "dem-fe"))
    errors = [np.abs(r.histories["energy_error"]).max() / r.meta["impact_energy_J"]
              for r in runs]
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0
    assert errors[1] < 2e-5
    loss = runs[1].histories["energy_dissipated_viscoelastic"][-1]
    assert loss > 1e3 * errors[1] * runs[1].meta["impact_energy_J"]
    short = [simulate(reduced_scene("dem-fe", integrator, guides__material="ptfe_viscoelastic",
                                    **PLATE), "dem-fe") for integrator in ("verlet", "dopri5")]
    verlet, dopri = (r.histories["energy_dissipated_viscoelastic"][-1] for r in short)
    assert verlet > 0.0 and dopri == pytest.approx(verlet, rel=1e-4)
    dopri = short[1]
    assert np.abs(dopri.histories["energy_error"]).max() < 1e-7 * dopri.meta["impact_energy_J"]


def test_dopri5_carries_the_arms_as_ode_states():
    """issue 15 item 2: DOPRI5 on the same scene books the same viscoelastic loss as
    Verlet (to their accuracies) and closes its balance to rtol's order."""
    verlet = simulate(reduced_scene("dem-fe", guides__material="ptfe_viscoelastic"), "dem-fe")
    dopri = simulate(reduced_scene("dem-fe", "dopri5", guides__material="ptfe_viscoelastic"),
                     "dem-fe")
    a = verlet.histories["energy_dissipated_viscoelastic"][-1]
    b = dopri.histories["energy_dissipated_viscoelastic"][-1]
    assert a > 0 and b == pytest.approx(a, rel=1e-4)
    assert np.abs(dopri.histories["energy_error"]).max() < 1e-7 * dopri.meta["impact_energy_J"]


def test_first_mode_and_settle_use_the_documented_moduli():
    """issue 15 item 2: t_end: auto's first mode at the storage modulus of its own frequency
    (f_inf sqrt(E'(f) / E_inf), two passes); the settle on the relaxed modulus (the frame is
    built with E_inf: the chain has rested on the guides far longer than any arm's tau)."""
    scene = reduced_scene("dem-fe", guides__material="ptfe_viscoelastic")
    s = setup(scene, "dem-fe")
    m = scene.guides.material
    relaxed, arms = viscoelastic.relaxed_and_arms(m)
    assert s.frame.elem[0, 11] == pytest.approx(relaxed * scene.guides.area, rel=1e-14)
    w_inf = min(s.frame.eigen(1, guide=g)[0][0] for g in range(2))
    f = s.first_bending_frequency
    fixed_point = w_inf / (2 * math.pi) * math.sqrt(
        viscoelastic.storage_modulus(relaxed, arms, f) / relaxed)
    assert f == pytest.approx(fixed_point, rel=2e-3)


def test_the_validity_check_sees_the_guide_at_its_contact_storage_modulus():
    """issue 15 item 2: the contact diagnostics (p0 against yield) use the modulus the
    bead-guide Hertz law uses, the storage modulus at the contact's frequency, not the
    relaxed youngs_modulus of a constant-loss material."""
    from granchain.assembly import effective_modulus
    from granchain.models.base import contact_kinds

    scene = make_scene({"guides.material": "ptfe_viscoelastic"}, offset=40.5e-3, mass=14.1e-3)
    guide = {k.name: k for k in contact_kinds(scene)}["bead_guide"]
    contacted = guide_contact_material(scene)
    assert guide.modulus == effective_modulus(scene.beads.material, contacted)
    assert contacted.youngs_modulus > 1.2 * scene.guides.material.youngs_modulus
