"""The tapered chain of benchmarks/lammps_tapered.py (make bench-lammps), checked without
LAMMPS: the assembly's per-contact Hertz coefficients, effective radii and contact lengths of
the config's ``beads.radius: {taper: q, first: R}`` against the closed form of a geometric
taper, its masses against the density, its Tsuji coefficients and their LAMMPS restitution
against the two conventions, the granchain run's energy, and the LAMMPS input it writes
against the same chain (issue 23 item 7).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from benchmarks.lammps_tapered import (
    LEVEL,
    STRIKER_SPHERE_RADIUS,
    granchain_wall_force,
    lammps_input,
    lammps_restitution,
    simulate,
    tapered_scene,
)
from granchain.assembly import LAW_HERTZ_A, LAW_TSUJI, assemble
from granchain.models.chain1d import build_chain

# benchmarks/lammps_tapered.yaml's steel_440c, written out: the closed form must not read
# the code's
E, NU, RHO = 200e9, 0.28, 7800.0
E_STAR = E / (2 * (1 - NU**2))  # 440C on 440C: every contact of the chain
R1 = 9.53e-3


@pytest.mark.parametrize("count, taper", [(12, 0.9), (5, 0.7)])
def test_tapered_hertz_coefficients_and_lengths_are_the_closed_form(count, taper):
    """issue 23 item 7: bead i has R_1 q^(i-1); contact c (1..N-1) joins beads c and c+1,
    R* = R_1 q^c / (1 + q), so A_c = (4/3) E* sqrt(R_1 q^c / (1 + q)); the flat striker and
    the flat wall see the bead's own radius: A_0 = (4/3) E* sqrt(R_1), A_N = (4/3) E*
    sqrt(R_1 q^(N-1)); chain1d's contact lengths L_c = R_1 q^(c-1) (1 + q), L_0 = R_1,
    L_N = R_N."""
    scene = tapered_scene(f"beads.count={count}",
                          f"beads.radius={{taper: {taper}, first: 9.53 mm}}")
    x = assemble(scene)
    c = np.arange(1, count)
    r_star = np.concatenate(([R1], R1 * taper**c / (1 + taper), [R1 * taper ** (count - 1)]))
    np.testing.assert_allclose(x.radius[1:], R1 * taper ** np.arange(count), rtol=1e-14)
    np.testing.assert_allclose(x.r_eff[x.chain], r_star, rtol=1e-14)
    np.testing.assert_allclose(x.params[x.chain, LAW_HERTZ_A],
                               4 / 3 * E_STAR * np.sqrt(r_star), rtol=1e-14)
    expected_length = np.concatenate(([R1], R1 * taper ** (c - 1) * (1 + taper),
                                      [R1 * taper ** (count - 1)]))
    np.testing.assert_allclose(build_chain(scene).contact_length, expected_length, rtol=1e-14)


def test_tapered_masses_follow_the_density():
    """issue 23 item 7: with no beads.mass, m_i = rho (4/3) pi R_i^3, so each bead is q^3 of
    the one before, and bead 1 (the paper's bead size) weighs the paper's measured 28.2 g to
    0.3 %; the striker is the paper's lightest at the paper's v0 = sqrt(2 g h), h = 1 cm,
    given as a speed since the run has g = 0 (LAMMPS's side has no gravity)."""
    scene = tapered_scene()
    x = assemble(scene)
    masses = x.mass[1:]
    np.testing.assert_allclose(masses, RHO * 4 / 3 * math.pi * x.radius[1:] ** 3, rtol=1e-14)
    np.testing.assert_allclose(masses[1:] / masses[:-1], 0.9**3, rtol=1e-13)
    assert masses[0] == pytest.approx(28.2e-3, rel=3e-3)
    assert x.mass[0] == pytest.approx(14.1e-3)
    assert scene.striker.impact_velocity == pytest.approx(math.sqrt(2 * 9.81 * 0.01), rel=1e-15)
    assert scene.gravity == 0.0 and not scene.solver.settle


def test_tsuji_coefficients_and_their_lammps_restitution():
    """issue 23 item 7: the assembly's gamma_c / d^(1/4) = alpha sqrt(m_c A_c), m_c the
    reduced mass of the striker and bead 1, of beads c and c + 1, and bead N's own on the
    fixed wall; the e given to LAMMPS's ``damping coeff_restitution`` makes its prefactor
    -sqrt(3/2) 2 sqrt(5/6) ln e / sqrt(pi^2 + ln^2 e) (on sqrt(m* F_el / d) =
    sqrt(m* A) d^(1/4)) alpha."""
    alpha = 0.01
    scene = tapered_scene(alpha=alpha)
    x = assemble(scene)
    m = x.mass
    m_eff = np.concatenate((m[:-1] * m[1:] / (m[:-1] + m[1:]), [m[-1]]))
    np.testing.assert_allclose(x.params[x.chain, LAW_TSUJI],
                               alpha * np.sqrt(m_eff * x.params[x.chain, LAW_HERTZ_A]),
                               rtol=1e-14)
    undamped = assemble(tapered_scene())
    assert not undamped.params[undamped.chain, LAW_TSUJI].any()
    for a in (1e-3, 0.01, 0.3):
        log_e = math.log(lammps_restitution(a))
        lammps = -math.sqrt(1.5) * 2 * math.sqrt(5 / 6) * log_e / math.sqrt(math.pi**2
                                                                          + log_e**2)
        assert lammps == pytest.approx(a, rel=1e-12)
    text = lammps_input(scene, "out.txt")
    e = lammps_restitution(alpha)
    for model in ("pair_coeff \\* \\* hertz/material \\S+", f"pair_coeff 1 {len(m)} hertz \\S+",
                  "wall/gran granular hertz \\S+"):
        spec = re.search(rf"{model} (\S+) (.*)", text)
        assert float(spec[1]) == e  # the damping argument of the normal model
        assert "damping coeff_restitution" in spec[2] and "limit_damping" in spec[2]


def test_lammps_input_is_the_same_chain():
    """issue 23 item 7: in the LAMMPS input every contact just touches (centre distances
    R_i + R_{i+1}, bead N a radius above the wall, the striker sphere's bottom on the
    striker face R_1 above bead 1's centre), masses are the assembly's, each face's
    ``hertz k`` times sqrt(R*) of what LAMMPS sees (the stand-in sphere on bead 1; a flat
    wall: R_N) is the flat's A, and LAMMPS steps and prints as the level's plan (dt, steps,
    the sample stride)."""
    scene = tapered_scene()
    x = assemble(scene)
    radii, hertz = x.radius[1:], x.params[x.chain, LAW_HERTZ_A]
    text = lammps_input(scene, "out.txt")
    n = x.count
    z = {int(i): float(v) for i, v in re.findall(r"create_atoms (\d+) single 0 0 (\S+)", text)}
    diameter = {int(i): float(v) for i, v in re.findall(r"set atom (\d+) diameter (\S+)", text)}
    mass = {int(i): float(v) for i, v in re.findall(r"set atom (\d+) mass (\S+)", text)}
    assert z[n] == pytest.approx(radii[-1], rel=1e-15)
    for i in range(1, n):
        assert z[i] - z[i + 1] == pytest.approx(radii[i - 1] + radii[i], rel=1e-13)
    rs = STRIKER_SPHERE_RADIUS
    assert diameter[n + 1] == 2 * rs
    assert z[n + 1] - rs - z[1] == pytest.approx(radii[0], rel=1e-12)
    assert [diameter[i] / 2 for i in range(1, n + 1)] == radii.tolist()
    assert [mass[i] for i in range(1, n + 1)] == x.mass[1:].tolist()
    assert mass[n + 1] == x.mass[0] == pytest.approx(14.1e-3)
    k_striker = float(re.search(rf"pair_coeff 1 {n + 1} hertz (\S+)", text)[1])
    r_star = radii[0] * rs / (radii[0] + rs)
    assert k_striker * math.sqrt(r_star) == pytest.approx(hertz[0], rel=1e-15)
    k_wall = float(re.search(r"wall/gran granular hertz (\S+)", text)[1])
    assert k_wall * math.sqrt(radii[-1]) == pytest.approx(hertz[-1], rel=1e-15)
    # the bead pairs: LAMMPS's hertz/material forms (4/3) E/(2 (1 - nu^2)) from these two
    e, nu = map(float, re.search(r"pair_coeff \* \* hertz/material (\S+) 0.0 (\S+)", text)
                .groups())
    assert (e, nu) == (E, NU)
    assert float(re.search(r"timestep (\S+)", text)[1]) == 1e-8
    assert int(re.search(r"run (\d+)", text)[1]) == 120_000
    assert int(re.search(r"fix out all print (\d+)", text)[1]) == 10
    finer = lammps_input(tapered_scene(refine=4), "out.txt")
    assert float(re.search(r"timestep (\S+)", finer)[1]) == 2.5e-9
    assert int(re.search(r"fix out all print (\d+)", finer)[1]) == 40


def test_granchain_side_conserves_energy_and_samples_as_lammps_prints():
    """issue 23 item 7: the granchain side, the config run by models.base.simulate at the
    chain1d level: undamped and at g = 0, kinetic + contact energy stays the striker's
    (1/2) m v0^2 to 1e-6; the wall force is 0 until the wave has crossed the chain (it
    arrives at 0.19 ms: after 0.1 ms, before its peak); its samples are LAMMPS's (step 0,
    10, ..., 120000), at dt and at dt/2, and halving dt moves it by less than 1e-5 of the
    peak (the benchmark's for-scale column: 2.3e-6)."""
    scene = tapered_scene()
    result = simulate(scene, LEVEL)
    h = result.histories
    e0 = 0.5 * 14.1e-3 * scene.striker.impact_velocity**2
    assert np.abs(h["energy_kinetic"] + h["energy_contact"] - e0).max() < 1e-6 * e0
    assert h["energy_dissipated"].max() == 0.0
    force = h["sensor_force"]
    assert force.shape == (12_001,)
    np.testing.assert_allclose(h["t"], np.arange(12_001) * 1e-7, rtol=1e-12, atol=0)
    arrival = h["t"][np.argmax(force > 0)]
    assert 0.1e-3 < arrival < force.argmax() * 1e-7
    half, _ = granchain_wall_force(tapered_scene(refine=2))
    assert np.abs(half - force).max() < 1e-5 * force.max()
