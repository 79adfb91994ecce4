"""The dem2d / dem-fe kernel on small hand-built systems (docs/model.md sections 2-3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.beam import build_frame, internal_force
from granchain.core.dem2d import (
    dem2d_energy,
    dem2d_forces,
    dem2d_work,
    integrate_dem2d,
    mechanisms_of,
)
from granchain.core.lanes import NO_LANES
from granchain.core.status import STATUS_OK
from granchain.core.structs import (
    BEAD_DRAG,
    DISSIPATED_SLIDING,
    DISSIPATED_TANGENTIAL,
    ENERGY_CONTACT,
    ENERGY_ENTRIES,
    ENERGY_GRAVITY,
    ENERGY_STRAIN,
    FLAG_RAYLEIGH,
    PAIR_COLUMNS,
    PAIR_HERTZ,
    SEARCH_REVISIT,
    SEARCH_TRAVEL,
    SEARCH_XI,
    SLOW_DISSIPATED,
    TANGENTIAL_COLUMNS,
    Dem2dContacts,
    Dem2dGuides,
    Dem2dModel,
    Dem2dState,
    Dem2dVelocities,
    Dem2dVerletRun,
    dem2d_bodies,
    dem2d_flags,
    dem2d_histories,
    dem2d_monitor,
    guide_contact_law,
)

R, M = 9.53e-3, 28.2e-3
E_G, NU_G, RHO_G, R_G = 0.46e9, 0.46, 4302.0, 6.35e-3
E_S, NU_S = 200e9, 0.28
E_EFF = 1.0 / ((1 - NU_S**2) / E_S + (1 - NU_G**2) / E_G)
B = 4.0 / 3.0 * math.sqrt(0.656 * R) * E_EFF
AREA, INERTIA = math.pi * R_G**2, 0.25 * math.pi * R_G**4
G = 9.81


class Kernel:
    """One bead (or a few) and one horizontal guide at height ``y0``; no striker, no sensor."""

    def __init__(self, beads, length=0.2, elements=10, y0=1.0, beam=False, mu=0.0,
                 gamma_n=0.0, gamma_t=0.0, k_t=0.0, fixed=None, gravity=G):
        nodes = np.column_stack([np.linspace(-0.5 * length, 0.5 * length, elements + 1),
                                 np.full(elements + 1, y0)])
        self.frame = build_frame([(nodes, np.zeros(elements + 1))], E_G, AREA, INERTIA, RHO_G,
                                 fixed=fixed or [])
        nb = len(beads)
        nd = self.frame.n_dof
        self.state = Dem2dState(
            pos=np.array(beads, float), vel=np.zeros((nb, 2)), spin=np.zeros(nb),
            striker=np.array([100.0, 0.0]),  # out of reach
            guide_dof=np.zeros(nd), guide_vel=np.zeros(nd),
            tan_pairs=np.zeros((nb + 1, TANGENTIAL_COLUMNS)),
            tan_guides=np.zeros((nb, TANGENTIAL_COLUMNS)),
            guide_element=np.full((nb, 1), elements // 2, dtype=np.int64),
            guide_search=np.zeros((nb + 1, 2)))
        self.state.guide_search[:-1, SEARCH_XI] = 0.5
        self.pos, self.vel, self.omg, self.u = (self.state.pos, self.state.vel,
                                                self.state.spin, self.state.guide_dof)
        pairs = np.zeros((nb + 1, PAIR_COLUMNS))
        pairs[:, PAIR_HERTZ] = 1e10
        guide = np.tile(guide_contact_law(B, gamma_n, k_t, gamma_t, mu, R_G, length / elements),
                        (nb, 1))
        self.flags = dem2d_flags(beam=beam, incremental=True, friction=mu > 0, lumped=True,
                                 rayleigh=True)
        self.ray = np.zeros(3)  # Rayleigh alpha, beta, bead drag
        f = self.frame
        self.model = Dem2dModel(
            dem2d_bodies(np.full(nb, R), np.full(nb, M), np.full(nb, 0.4 * M * R * R), 1.0,
                         gravity), Dem2dContacts(pairs, guide),
            Dem2dGuides(f.elem_nodes, f.elem, f.element_stiffness, f.element_mass,
                        f.guide_elems, f.mass_diagonal(), f.inverse_mass_diagonal(),
                        np.zeros((1, 1)), self.ray),
            self.flags)

    def run(self, dt, n_steps, slow_every=None):
        slow_every = slow_every or n_steps
        out = dem2d_histories(1, n_steps // slow_every + 1, dem2d_monitor(-1, 0.0))
        status, steps, _kf, ks = integrate_dem2d(
            self.model, self.state, Dem2dVerletRun(dt, n_steps, n_steps, slow_every, 1.0, 1e300),
            out, None, None, None, mechanisms_of(self.model))
        assert status == STATUS_OK
        return out.slow[:ks]

    def forces(self):
        work = dem2d_work(self.pos.shape[0], self.frame.n_dof, self.model.guides)
        x = self.state
        dem2d_forces(self.model, x, Dem2dVelocities(x.vel, x.spin, x.guide_vel), 0.0, work,
                     None, None, mechanisms_of(self.model))
        return work.bead_force, work.bead_torque, work.guide_force

    def potential(self):
        out = np.zeros(ENERGY_ENTRIES)
        dem2d_energy(self.model, self.state, dem2d_work(self.pos.shape[0], self.frame.n_dof,
                                                                self.model.guides),
                     out, None, None, False, mechanisms_of(self.model))
        return out[ENERGY_CONTACT] + out[ENERGY_STRAIN] + out[ENERGY_GRAVITY]


def test_lone_bead_rests_at_hertz_overlap_on_rigid_guide():
    k = Kernel([[0.0, 1.0 + R + R_G]])
    k.ray[BEAD_DRAG] = 400.0  # drag: settles in a few contact periods
    k.run(2e-6, 40000)
    overlap = R + R_G - (k.pos[0, 1] - 1.0)
    assert overlap == pytest.approx((M * G / B) ** (2 / 3), rel=1e-4)
    assert abs(k.pos[0, 0]) < 1e-12


def test_bead_on_flexible_beam_deflects_it_by_beam_theory():
    """Simply supported beam, bead over the mid node: drop = P L^3 / (48 E I) + (P / B)^(2/3)."""
    length, n = 0.2, 10
    k = Kernel([[0.0, 1.0 + R + R_G]], length=length, elements=n, beam=True,
               fixed=[(0, 0), (0, 1), (n, 1)])
    w1 = math.pi**2 / length**2 * math.sqrt(E_G * INERTIA / (RHO_G * AREA))
    k.ray[:] = (w1, 0.0, w1)
    k.flags[FLAG_RAYLEIGH] = 1
    k.run(1e-5, 30000)
    beam = M * G * length**3 / (48 * E_G * INERTIA)
    drop = R + R_G + 1.0 - k.pos[0, 1]
    assert drop == pytest.approx(beam + (M * G / B) ** (2 / 3), rel=1e-3)
    assert -k.u[3 * (n // 2) + 1] == pytest.approx(beam, rel=1e-3)


def test_the_step_takes_the_guides_internal_force_bit_for_bit_from_the_lanes():
    """docs/performance.md "The guides' internal force vectorised across elements": with no
    bead on the guide, dem2d_forces' guide loads are core.beam.internal_force's -K u bit
    for bit, from the work's structure-of-arrays table (Dem2dWork.guide_lanes, built by
    dem2d_work: internal_force_lanes) on a guide of 21 elements (two blocks of lanes, the
    second padded), at a random u; a work without the table is refused in one line."""
    k = Kernel([[0.0, 1.5]], elements=21, beam=True)  # the bead far above the guide
    u = np.random.default_rng(21).standard_normal(k.frame.n_dof) * 1e-4
    k.u[:] = u
    _fb, _tb, fg = k.forces()
    want = np.zeros(k.frame.n_dof)
    internal_force(u, k.frame.elem_nodes, k.frame.elem, want)
    assert np.abs(want).max() > 0.0
    assert np.array_equal(fg.view(np.uint64), want.view(np.uint64))
    x = k.state
    work = dem2d_work(1, k.frame.n_dof, k.model.guides)._replace(guide_lanes=NO_LANES)
    with pytest.raises(ValueError, match="expected core.beam.element_lanes") as err:
        dem2d_forces(k.model, x, Dem2dVelocities(x.vel, x.spin, x.guide_vel), 0.0, work,
                     None, None, mechanisms_of(k.model))
    assert "\n" not in str(err.value)


def test_forces_are_minus_the_energy_gradient():
    """Frictionless contact forces on beads and guide DOF are work-consistent with the energy."""
    length, n = 0.2, 7
    rng = np.random.default_rng(1)
    beads = [[-0.031, 1.0 + R + R_G - 3e-6], [0.0123, 1.0 + R + R_G - 5e-6],
             [0.055, 1.0 - R - R_G + 4e-6]]  # one bead under the guide
    # gravity off: its large potential would drown the contact energy's variations
    k = Kernel(beads, length=length, elements=n, beam=True, fixed=[(0, 0), (0, 1), (n, 1)],
               gravity=0.0)
    k.u[:] = 2e-6 * rng.standard_normal(k.u.size)
    k.u[2::3] *= 20.0  # rotations: a few 1e-5 rad
    fb, _tb, fg = k.forces()
    h = 1e-10
    for arr, idx, f in [(k.pos, (i, c), fb[i, c]) for i in range(3) for c in range(2)] + \
            [(k.u, (j,), fg[j]) for j in range(k.u.size) if abs(fg[j]) > 1e-3]:
        arr[idx] += h
        ep = k.potential()
        arr[idx] -= 2 * h
        em = k.potential()
        arr[idx] += h
        grad = -(ep - em) / (2 * h)
        assert grad == pytest.approx(f, rel=2e-4, abs=5e-7)


def test_coulomb_sliding_dissipates_mu_fn_times_slip():
    """A bead launched sliding on a rigid guide: slides, spins up, rolls at 5/7 v0.

    Sliding dissipation = mu f_n x slip distance = m v0^2 / 7, and the r_c x f_t torque
    sign is what makes the slip stop (the wrong sign would spin the bead the other way).
    """
    mu, v0 = 0.3, 0.1
    k_t = 8 * math.sqrt(0.656 * R) * 2e9  # a Mindlin-like stiffness; value is not critical
    static = (M * G / B) ** (2 / 3)
    # a tangential dashpot (inactive while sliding) damps the elastic ringing once it rolls
    k = Kernel([[-0.05, 1.0 + R + R_G - static]], mu=mu, k_t=k_t, gamma_t=3000.0)
    k.vel[0, 0] = v0
    dt, chunk = 2e-7, 50
    slip, last, slide, damped, sliding = 0.0, v0, 0.0, 0.0, True
    e0 = 0.5 * M * v0**2
    for _ in range(2400):  # 24 ms: the slip phase lasts v0 / (3.5 mu g) = 9.7 ms
        out = k.run(dt, chunk)
        slide += out[-1, SLOW_DISSIPATED + DISSIPATED_SLIDING]
        damped += out[-1, SLOW_DISSIPATED + DISSIPATED_TANGENTIAL]
        now = k.vel[0, 0] + R * k.omg[0]  # speed of the bead's contact point
        if sliding:  # until the contact point first stops (then it rolls)
            sliding = now > 0.0
            slip += 0.5 * (last + max(now, 0.0)) * dt * chunk
        last = now
    assert slide == pytest.approx(mu * M * G * slip, rel=2e-3)
    assert slide == pytest.approx(M * v0**2 / 7, rel=2e-3)
    assert k.vel[0, 0] == pytest.approx(5 / 7 * v0, rel=2e-3)
    assert k.omg[0] == pytest.approx(-5 / 7 * v0 / R, rel=2e-3)  # rolls towards +x
    kinetic = 0.5 * M * (k.vel[0] ** 2).sum() + 0.2 * M * R * R * k.omg[0] ** 2
    assert kinetic + slide + damped == pytest.approx(e0, rel=2e-3)


def test_closest_point_from_any_start_finds_the_global_minimum():
    """The local search (warm start, walk, node kinks) agrees with a brute-force scan."""
    from granchain.core.guide_contact import closest_point, curve_position

    rng = np.random.default_rng(3)
    n = 12
    ang = np.linspace(-0.6, 0.6, n + 1)
    nodes = np.column_stack([0.3 * np.cos(ang), 0.3 * np.sin(ang)])
    frame = build_frame([(nodes, ang + math.pi / 2)], E_G, AREA, INERTIA, RHO_G)
    u = np.zeros(frame.n_dof)
    u[1::3] = 2e-3 * rng.standard_normal(n + 1)  # lateral wiggles: kinks at some nodes
    u[2::3] = 0.05 * rng.standard_normal(n + 1)
    q = np.zeros(6)
    dense = []
    for e in range(n):
        from granchain.core.beam import element_local_dofs

        element_local_dofs(e, u, frame.elem_nodes, frame.elem, q)
        dense += [(e, xi, *curve_position(e, xi, frame.elem, q))
                  for xi in np.linspace(0, 1, 401)]
    dense = np.array(dense)
    for _ in range(2000):
        j = rng.integers(len(dense))
        p = dense[j, 2:] * (1 + rng.uniform(-0.02, 0.02))  # off the curve, either side
        e, xi = closest_point(int(rng.integers(n)), rng.uniform(0, 1), 0, n, p[0], p[1], u,
                              True, frame.elem_nodes, frame.elem, q)
        c = curve_position(e, xi, frame.elem, q)
        got = math.hypot(*(p - np.array(c)))
        best = np.hypot(*(dense[:, 2:] - p).T).min()
        assert got <= best + 1e-9


def test_energy_skipping_pairs_found_open_is_the_full_energy_bit_for_bit():
    """The integrator's energy account passes over the bead-guide pairs the last force call
    found open by more than the travel since (skip_open); they hold no energy, so the
    account equals the one that searches every pair, to the bit (issue 25 item 1)."""
    beads = [[0.0, 1.0 + R + R_G - 2e-6],     # resting on the guide
             [0.05, 1.0 + R + R_G + 1e-2],    # 1 cm above it: open, skipped
             [-0.05, 1.0 + R + R_G + 1e-7]]   # just open: looked at every step
    k = Kernel(beads, beam=True, fixed=[(0, 0), (0, 1), (10, 1)])
    k.vel[1, 1] = -0.3  # closing, but not within the run
    k.run(2e-7, 200)
    search = k.state.guide_search
    travel = search[3, SEARCH_TRAVEL]
    assert travel > 0.0 and travel < search[1, SEARCH_REVISIT]  # bead 1's pair is skipped
    full, skipping = np.zeros(ENERGY_ENTRIES), np.zeros(ENERGY_ENTRIES)
    work = dem2d_work(3, k.frame.n_dof, k.model.guides)
    dem2d_energy(k.model, k.state, work, full, None, None, False)
    dem2d_energy(k.model, k.state, work, skipping, None, None, True)
    assert full[ENERGY_CONTACT] > 0.0
    assert np.array_equal(full, skipping)
