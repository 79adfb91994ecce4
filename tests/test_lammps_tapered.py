"""The tapered chain of benchmarks/lammps_tapered.py (make bench-lammps), checked without
LAMMPS: its per-contact Hertz coefficients and contact lengths against the closed form of a
geometric taper, its masses against the density, the uniform limit against chain1d's own
arrays, its Tsuji coefficients and their LAMMPS restitution against the two conventions, and
the LAMMPS input it writes against the same chain (issue 23 item 7).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from benchmarks.lammps_tapered import (
    PAPER,
    STRIKER_SPHERE_RADIUS,
    lammps_input,
    lammps_restitution,
    tapered_chain,
    touching_heights,
    tsuji_coefficients,
)
from granchain.config import load_config
from granchain.models.chain1d import build_chain

# configs/paper.yaml's steel_440c, written out: the closed form must not read the code's
E, NU, RHO = 200e9, 0.28, 7800.0
E_STAR = E / (2 * (1 - NU**2))  # 440C on 440C: every contact of the chain


@pytest.mark.parametrize("count, taper", [(12, 0.9), (5, 0.7)])
def test_tapered_hertz_coefficients_and_lengths_are_the_closed_form(count, taper):
    """issue 23 item 7: bead i has R_1 q^(i-1); contact c (1..N-1) joins beads c and c+1,
    R* = R_1 q^c / (1 + q), so A_c = (4/3) E* sqrt(R_1 q^c / (1 + q)); the flat striker and
    the flat wall see the bead's own radius: A_0 = (4/3) E* sqrt(R_1), A_N = (4/3) E*
    sqrt(R_1 q^(N-1)); L_c = R_1 q^(c-1) (1 + q), L_0 = R_1, L_N = R_N."""
    chain, _ = tapered_chain(count, 9.53e-3, taper)
    r1 = 9.53e-3
    c = np.arange(1, count)
    expected_a = 4 / 3 * E_STAR * np.sqrt(
        np.concatenate(([r1], r1 * taper**c / (1 + taper), [r1 * taper ** (count - 1)])))
    expected_length = np.concatenate(([r1], r1 * taper ** (c - 1) * (1 + taper),
                                      [r1 * taper ** (count - 1)]))
    np.testing.assert_allclose(chain.hertz, expected_a, rtol=1e-14)
    np.testing.assert_allclose(chain.contact_length, expected_length, rtol=1e-14)
    np.testing.assert_allclose(chain.radii, r1 * taper ** np.arange(count), rtol=1e-15)


def test_tapered_masses_follow_the_density():
    """issue 23 item 7: m_i = rho (4/3) pi R_i^3, so each bead is q^3 of the one before, and
    bead 1 (the paper's bead size) weighs the paper's measured 28.2 g to 0.3 %."""
    chain, _ = tapered_chain(12, 9.53e-3, 0.9)
    np.testing.assert_allclose(chain.masses, RHO * 4 / 3 * math.pi * chain.radii**3,
                               rtol=1e-14)
    np.testing.assert_allclose(chain.masses[1:] / chain.masses[:-1], 0.9**3, rtol=1e-13)
    assert chain.masses[0] == pytest.approx(28.2e-3, rel=3e-3)
    assert chain.striker_mass == pytest.approx(14.1e-3)  # the paper's lightest
    assert chain.impact_velocity == pytest.approx(math.sqrt(2 * 9.81 * 0.01))


def test_uniform_limit_is_chain1d_own_chain():
    """issue 23 item 7: at q = 1 the benchmark's per-contact arrays are, bit for bit, the
    ones models.chain1d builds for the paper's uniform 21-bead chain (one Hertz home)."""
    scene = min(load_config(PAPER).scenes, key=lambda s: s.striker.mass)
    chain, _ = tapered_chain(scene.beads.count, scene.beads.radius, 1.0)
    ours = build_chain(scene)
    assert np.array_equal(chain.hertz, ours.hertz_coef)
    assert np.array_equal(chain.contact_length, ours.contact_length)


def test_lammps_input_is_the_same_chain():
    """issue 23 item 7: in the LAMMPS input every contact just touches (centre distances
    R_i + R_{i+1}, bead N a radius above the wall, the striker sphere's bottom on the
    striker face), masses are the chain's, and each face's ``hertz k`` times sqrt(R*) of
    what LAMMPS sees (the stand-in sphere on bead 1; a flat wall: R_N) is the flat's A."""
    chain, bead = tapered_chain(12, 9.53e-3, 0.9)
    text = lammps_input(chain, bead, 1e-8, 100, 10, "out.txt")
    n = len(chain.radii)
    z = {int(i): float(v) for i, v in re.findall(r"create_atoms (\d+) single 0 0 (\S+)", text)}
    diameter = {int(i): float(v) for i, v in re.findall(r"set atom (\d+) diameter (\S+)", text)}
    mass = {int(i): float(v) for i, v in re.findall(r"set atom (\d+) mass (\S+)", text)}
    heights = touching_heights(chain.contact_length)
    assert [z[i] for i in range(1, n + 1)] == heights[1:].tolist()
    assert z[n] == chain.radii[-1]
    for i in range(1, n):
        assert z[i] - z[i + 1] == pytest.approx(chain.radii[i - 1] + chain.radii[i], rel=1e-15)
    rs = STRIKER_SPHERE_RADIUS
    assert diameter[n + 1] == 2 * rs
    assert z[n + 1] - rs == pytest.approx(heights[0], rel=1e-15)
    assert [diameter[i] / 2 for i in range(1, n + 1)] == chain.radii.tolist()
    assert [mass[i] for i in range(1, n + 1)] == chain.masses.tolist()
    assert mass[n + 1] == chain.striker_mass
    k_striker = float(re.search(rf"pair_coeff 1 {n + 1} hertz (\S+)", text)[1])
    r_star = chain.radii[0] * rs / (chain.radii[0] + rs)
    assert k_striker * math.sqrt(r_star) == pytest.approx(chain.hertz[0], rel=1e-15)
    k_wall = float(re.search(r"wall/gran granular hertz (\S+)", text)[1])
    assert k_wall * math.sqrt(chain.radii[-1]) == pytest.approx(chain.hertz[-1], rel=1e-15)
    # the bead pairs: LAMMPS's hertz/material forms (4/3) E/(2 (1 - nu^2)) from these two
    e, nu = map(float, re.search(r"pair_coeff \* \* hertz/material (\S+) 0.0 (\S+)", text)
                .groups())
    assert (e, nu) == (E, NU)


def test_tsuji_coefficients_and_their_lammps_restitution():
    """issue 23 item 7: gamma_c / d^(1/4) = alpha sqrt(m_c A_c), m_c the reduced mass of
    the striker and bead 1, of beads c and c + 1, and bead N's own on the fixed wall; the e
    given to LAMMPS's ``damping coeff_restitution`` makes its prefactor -sqrt(3/2) 2
    sqrt(5/6) ln e / sqrt(pi^2 + ln^2 e) (on sqrt(m* F_el / d) = sqrt(m* A) d^(1/4)) alpha."""
    chain, bead = tapered_chain(12, 9.53e-3, 0.9)
    alpha = 0.01
    m = np.concatenate(([chain.striker_mass], chain.masses))
    m_eff = np.concatenate((m[:-1] * m[1:] / (m[:-1] + m[1:]), [m[-1]]))
    np.testing.assert_allclose(tsuji_coefficients(chain, alpha),
                               alpha * np.sqrt(m_eff * chain.hertz), rtol=1e-14)
    assert not tsuji_coefficients(chain, 0.0).any()
    for a in (1e-3, 0.01, 0.3):
        log_e = math.log(lammps_restitution(a))
        lammps = -math.sqrt(1.5) * 2 * math.sqrt(5 / 6) * log_e / math.sqrt(math.pi**2
                                                                          + log_e**2)
        assert lammps == pytest.approx(a, rel=1e-12)
    text = lammps_input(chain, bead, 1e-8, 100, 10, "out.txt", alpha=alpha)
    e = lammps_restitution(alpha)
    for model in ("pair_coeff \\* \\* hertz/material \\S+", f"pair_coeff 1 {len(m)} hertz \\S+",
                  "wall/gran granular hertz \\S+"):
        spec = re.search(rf"{model} (\S+) (.*)", text)
        assert float(spec[1]) == e  # the damping argument of the normal model
        assert "damping coeff_restitution" in spec[2] and "limit_damping" in spec[2]
