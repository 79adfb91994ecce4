"""Viscoelastic tubes on the 3-D frame element (granchain/core/prony3d.py; docs/model.md
section 15.12; issue 26 item 4): the Maxwell arms' forces are the frame's stiffness at the
arm's modulus, a held tube relaxes as the Prony series' closed form in each of its four
mechanisms, and the dem3d-fe kernel's energy account with the arms closes at second order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain import viscoelastic
from granchain.core.beam3d import (
    N_STRAIN3,
    STRAIN3_AXIAL,
    STRAIN3_BENDING_IN_PLANE,
    STRAIN3_BENDING_OUT_OF_PLANE,
    STRAIN3_TORSION,
    build_tube,
    circular_section,
    internal_force,
    strain_energy_by_mechanism,
)
from granchain.core.prony3d import (
    arm_coefficients,
    arm_table3d,
    prony3d_energy,
    prony3d_energy_by_mechanism,
    prony3d_forces,
    visco_state3d,
)
from granchain.core.structs3d import (
    ENERGY3_DISSIPATED_VISCOELASTIC,
    ENERGY3_ERROR,
    ENERGY3_TUBE_STRAIN,
)
from granchain.geometry3d import build_holder, tube_from_line
from tests.core.test_dem3d import _holder_model, _impact_energy, _run, _scene
from tests.scenes import reduced_scene

CLAMP = ("axial", "lateral", "rotation", "torsion")
NORMAL = np.array([0.0, 0.0, 1.0])


def _ptfe():
    """ptfe_viscoelastic's E_inf, arms (the constant-loss fit) and Poisson ratio."""
    mat = reduced_scene("dem-fe", guides__material="ptfe_viscoelastic").guides.material
    relaxed, arms = viscoelastic.relaxed_and_arms(mat)
    return relaxed, arms, mat.poisson_ratio


SECTION = circular_section(2.2e-6, 4.1e-13)


def test_at_short_times_each_arm_is_the_frame_at_its_own_modulus():
    """issue 26 item 4: over a step short against its relaxation time (tau = 1e30 s) an arm
    from rest is a spring of modulus E_k in every mechanism (its torsion at G_k = E_k / (2 (1
    + nu))): on a curved tube of geometry3d's holder (nodal frames, chord axes turned from
    them), for random nodal DOF u, its nodal forces are the frame's K u built at E_k (beam3d
    .internal_force), its stored energy 1/2 u^T K u and, by mechanism, beam3d's split (all to
    1e-13), and it dissipates nothing over the step (below 1e-12 of the energy)."""
    holder = build_holder("sine", 5e-3, 12, 4e-3, 1.5e-3, 0.0, 5, 2, math.radians(45.0))
    modulus, nu = 0.7e9, 0.46
    tube = tube_from_line(holder.tubes[1], modulus, nu, SECTION, 2000.0, bottom_fixed=CLAMP)
    u = np.random.default_rng(7).normal(size=tube.n_dof) * 1e-5
    arms = arm_table3d(((modulus, 1e30),), nu, SECTION)
    visco = visco_state3d(tube.elem.shape[0], arms)
    f, g = np.zeros(tube.n_dof), np.zeros(tube.n_dof)
    dt = 1e-6
    loss = prony3d_forces(dt, u / dt, tube.elem_nodes, tube.elem, arms, visco, f,
                          arm_coefficients(arms))
    internal_force(u, tube.elem_nodes, tube.elem, g)
    assert np.abs(f - g).max() <= 1e-13 * np.abs(g).max()
    stored = 0.5 * u @ (tube.stiffness @ u)
    assert prony3d_energy(tube.elem, arms, visco) == pytest.approx(stored, rel=1e-13)
    assert abs(loss) <= 1e-12 * stored
    mine, theirs = np.zeros(N_STRAIN3), np.zeros(N_STRAIN3)
    prony3d_energy_by_mechanism(tube.elem, arms, visco, NORMAL, mine)
    strain_energy_by_mechanism(u, tube.elem_nodes, tube.elem, NORMAL, theirs)
    assert theirs.min() > 0.0
    np.testing.assert_allclose(mine, theirs, rtol=1e-13, atol=0.0)


@pytest.mark.parametrize(("dof", "mechanism"), [
    (0, STRAIN3_AXIAL), (3, STRAIN3_TORSION), (1, STRAIN3_BENDING_IN_PLANE),
    (2, STRAIN3_BENDING_OUT_OF_PLANE)])
def test_a_held_cantilever_relaxes_as_the_prony_series(dof, mechanism):
    """issue 26 item 4: a cantilever (a straight tube of six elements along an oblique axis,
    clamped at its base; global frames at its interior nodes, so each element turns its DOF
    into its own axes) with ptfe_viscoelastic's arms, its tip's DOF ``dof`` (axial, twist,
    deflection in either bending plane) brought in one step of t_r = 10 ns to the elastic
    static shape, then held: every DOF's force is the relaxed frame's K u times one factor
    (to 1e-12 of sum_j |K_ij u_j|), so the free DOF stay in equilibrium, and the tip's
    reaction is the relaxed frame's times E_inf + sum_k E_k (tau_k / t_r) (1 - exp(-t_r /
    tau_k)) exp(-(t - t_r) / tau_k), the ramp's exact response to the
    Prony series (to 1e-12, over steps of any length from 10 us to 1 s), which is E(t) =
    E_inf + sum E_k exp(-t / tau_k) to t_r / (2 tau_min) (asserted 1e-3 against E(t -
    t_r / 2)); the torsion's with G = E / (2 (1 + nu)) in every arm. The stored energy is
    the mechanism's alone."""
    relaxed, arms, nu = _ptfe()
    tube = build_tube(np.zeros(3), np.array([1.0, 2.0, 0.5]), 0.3, 6, relaxed, nu, SECTION,
                      2200.0, bottom_fixed=CLAMP, reference=np.array([0.0, 0.0, 1.0]),
                      nodal_frames=False)
    tip = tube.n_dof - 6 + dof
    free = tube.free.copy()
    free[tip] = False
    k = tube.stiffness.toarray()
    u = np.zeros(tube.n_dof)
    u[tip] = 1e-4
    u[free] = np.linalg.solve(k[np.ix_(free, free)], -k[free, tip] * u[tip])
    elastic = k @ u
    rounding = np.abs(k) @ np.abs(u)  # each force's scale: sum_j |K_ij u_j|
    reaction = float(elastic[tip])
    table = arm_table3d(arms, nu, SECTION)
    visco = visco_state3d(tube.elem.shape[0], table)
    t_r = 1e-8
    coef = arm_coefficients(table)
    loss = prony3d_forces(t_r, u / t_r, tube.elem_nodes, tube.elem, table, visco,
                          np.zeros(tube.n_dof), coef)
    t = t_r
    e_k = np.array([e for e, _ in arms])
    tau = np.array([tt for _, tt in arms])
    assert tau.min() > 100 * t_r
    ramp = e_k * tau / t_r * -np.expm1(-t_r / tau)
    for dt in (1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1.0):
        f = np.zeros(tube.n_dof)
        internal_force(u, tube.elem_nodes, tube.elem, f)
        loss += prony3d_forces(dt, np.zeros(tube.n_dof), tube.elem_nodes, tube.elem, table,
                               visco, f, coef)
        t += dt
        closed = relaxed + float(np.sum(ramp * np.exp(-(t - t_r) / tau)))
        assert -f[tip] == pytest.approx(reaction * closed / relaxed, rel=1e-12)
        # every DOF's force is the relaxed frame's times the same factor: the free DOF stay
        # in equilibrium
        assert np.all(np.abs(-f - closed / relaxed * elastic) <= 1e-12 * closed / relaxed
                      * rounding)
        e_t = relaxed + float(np.sum(e_k * np.exp(-(t - 0.5 * t_r) / tau)))
        assert closed == pytest.approx(e_t, rel=1e-3)
    parts = np.zeros(N_STRAIN3)
    prony3d_energy_by_mechanism(tube.elem, table, visco, tube.axes[2], parts)
    stored = prony3d_energy(tube.elem, table, visco)
    assert parts[mechanism] == pytest.approx(stored, rel=1e-12) and stored > 0.0
    assert loss > 0.0  # the arms dissipated while they relaxed


def test_the_energy_account_with_maxwell_arms_closes_at_second_order():
    """issue 26 item 4: core.tests' second-order scene (tests/core/test_dem3d.py: a bead line
    bent 50 um out of the plane into four elastic tubes at 45 deg, struck at 0.443 m/s,
    damping and friction off) with two Maxwell arms on the tubes (E_k = E and E / 2, tau_k =
    20 and 200 us: the run is 300 us): the arms dissipate (more than 1e-3 of the impact
    energy; measured 5.4e-3), their stored energy is in the tubes' strain and the account,
    their dissipation booked, closes to 1e-4 of the impact energy (measured 7.6e-6, the
    elastic scene's), its largest error falling by 3.5-4.5 as dt halves (measured 3.98:
    velocity Verlet's second order, the exact update's trapezoid booking)."""
    s = _scene()
    e_in = _impact_energy(s)
    model, args = _holder_model(s, amplitude=50e-6)
    mat = s.guides.material
    section = circular_section(s.guides.area, s.guides.second_moment)
    arms = arm_table3d(((mat.youngs_modulus, 2e-5), (0.5 * mat.youngs_modulus, 2e-4)),
                       mat.poisson_ratio, section)
    model = model._replace(arms=arms)
    errors = []
    for dt in (2e-7, 1e-7):
        state_args = (*args, visco_state3d(model.elem_nodes.shape[0], arms))
        out, _state = _run(model, state_args, dt, int(round(3e-4 / dt)), int(round(2e-6 / dt)))
        errors.append(np.abs(out.energy[:, ENERGY3_ERROR]).max())
    lost = out.energy[:, ENERGY3_DISSIPATED_VISCOELASTIC]
    assert lost[0] == 0.0 and np.all(np.diff(lost) >= -1e-15 * e_in)
    assert lost[-1] > 1e-3 * e_in
    assert errors[0] < 1e-4 * e_in
    assert 3.5 < errors[0] / errors[1] < 4.5
    assert out.energy[:, ENERGY3_TUBE_STRAIN].max() > 1e-3 * e_in
