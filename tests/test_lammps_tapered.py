"""The tapered chain of benchmarks/lammps_tapered.py (make bench-lammps), checked without
LAMMPS: the assembly's per-contact Hertz coefficients, effective radii and contact lengths of
the config's ``beads.radius: {taper: q, first: R}`` against the closed form of a geometric
taper, its masses against the density, its Tsuji coefficients and their LAMMPS restitution
against the two conventions, the granchain run's energy, and the LAMMPS input it writes
against the same chain (issue 23 item 7); every contact's force rebuilt from per-atom
z-forces, the LAMMPS input asking for them, and, where .venv-lammps exists (make
bench-lammps builds it; CI has none), the leading pulse's decay per bead against LAMMPS's
(issue 24 item 2).
"""

from __future__ import annotations

import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

from benchmarks.lammps_chain import (
    STRIKER_SPHERE_RADIUS,
    body_atom_ids,
    contact_forces_from_atoms,
    lammps_input,
    lammps_restitution,
    run_lammps,
    wave_of,
)
from benchmarks.lammps_tapered import (
    DECAY_TOLERANCE,
    LEVEL,
    ROOT,
    granchain_wall_force,
    simulate,
    tapered_scene,
)
from granchain.assembly import LAW_HERTZ_A, LAW_TSUJI, assemble
from granchain.models.chain1d import build_chain
from granchain.quantities import AnalysisInputs, derive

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


def _atom_forces(forces: np.ndarray) -> np.ndarray:
    """The z-force on each LAMMPS atom id 1..N + 1 of a 1-D chain whose contact c (0..N)
    pushes with forces[:, c], summed pair by pair as LAMMPS does: contact c pushes body c
    (the striker, bead c) up and bead c + 1 down; the wall contact N pushes bead N up."""
    n = forces.shape[1] - 1
    atom = np.zeros_like(forces)  # column k: atom id k + 1
    ids = body_atom_ids(n)  # body j (the striker, beads 1..N) -> atom id
    for c in range(n + 1):
        atom[:, ids[c] - 1] += forces[:, c]
        if c < n:
            atom[:, ids[c + 1] - 1] -= forces[:, c]
    return atom


def test_contact_forces_rebuilt_from_per_atom_forces_are_exact():
    """issue 24 item 2: the running sum from the striker contact of the bodies' z-forces
    (summed pair by pair, in LAMMPS's atom ids, read back in body order) gives every
    contact's force back to round-off, on random forces of a 7-bead chain and on the
    tapered chain's own ``contact_forces`` (granchain's run): 1e-13 of each contact's peak;
    the last is the wall force, and the rebuilt histories give granchain's wave analysis
    the run's own derived decay per bead (wave_decay_per_bead) to 1e-12."""
    rng = np.random.default_rng(24)
    synthetic = rng.uniform(0.0, 300.0, size=(50, 8))
    scene = tapered_scene()
    run = simulate(scene, LEVEL)
    h = run.histories
    for forces in (synthetic, h["contact_forces"]):
        n = forces.shape[1] - 1
        atoms = _atom_forces(forces)
        body = atoms[:, [i - 1 for i in body_atom_ids(n)]]  # as the fix print's columns
        rebuilt = contact_forces_from_atoms(body)
        peak = np.abs(forces).max(axis=0)
        assert (np.abs(rebuilt - forces).max(axis=0) <= 1e-13 * peak).all()
    np.testing.assert_allclose(rebuilt[:, -1], h["sensor_force"], rtol=0, atol=1e-13 * peak[-1])
    derived = derive(h, AnalysisInputs.of_scene(scene))["wave_decay_per_bead"]
    assert wave_of(scene, h["t"], rebuilt).decay == pytest.approx(derived, rel=1e-12)
    assert wave_of(scene, h["t"], h["contact_forces"]).decay == derived
    assert derived < 0.0  # the pulse weakens down a decreasing taper


def test_lammps_input_prints_every_body_force_at_the_sample_stride():
    """issue 24 item 2: the LAMMPS input prints, at the level's sample stride, the step, the
    wall force and the z-force of atom ids N + 1 (the striker), 1..N in that order, and the
    atoms were created with those ids (the i-th create_atoms is bead i of type i at bead
    i's height, the striker last); the map that fz[id] needs is on, and the print comes
    after the wall fix (its forces hold the wall's)."""
    scene = tapered_scene()
    n = assemble(scene).count
    text = lammps_input(scene, "out.txt")
    line = re.search(r'fix out all print (\d+) "(.*)" file out.txt screen no', text)
    assert int(line[1]) == LEVEL.plan(scene).strides["t"] == 10
    fields = line[2].split()
    assert fields[:2] == ["$(step)", "$(v_wall_force:%.17g)"]
    assert fields[2:] == [f"$(fz[{i}]:%.17g)" for i in [n + 1, *range(1, n + 1)]]
    created = re.findall(r"create_atoms (\d+) single 0 0 (\S+)", text)
    assert [int(t) for t, _ in created] == [*range(1, n + 1), n + 1]
    assert "atom_modify map array" in text
    assert text.index("fix wall all wall/gran") < text.index("fix out all print")
    short = lammps_input(scene, "out.txt", steps=500)
    assert re.search(r"^run (\d+)$", short, re.M)[1] == "500"


LMP = ROOT / ".venv-lammps" / "bin" / "lmp"


@pytest.mark.skipif(not LMP.exists(), reason="no .venv-lammps (make bench-lammps builds it)")
def test_tapered_decay_per_bead_against_lammps():
    """issue 24 item 2: on the tapered chain, pure Hertz at equal dt, granchain's wave
    analysis of LAMMPS's every-contact forces (rebuilt from its per-atom z-forces) gives
    granchain's leading-pulse decay per bead within 2 % (the must-show; measured: equal to
    the printed digits), every contact's amplitude within 1e-9 and every contact's history
    within 1e-6 of its peak (measured: 2.6e-9); the rebuilt wall contact is LAMMPS's own
    wall force to 1e-9 of its peak."""
    scene = tapered_scene()
    h = simulate(scene, LEVEL).histories
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "forces.txt"
        lammps = run_lammps(str(LMP), lammps_input(scene, str(out)), out)
    assert lammps.step.tolist() == list(range(0, 120_001, 10))
    ours = wave_of(scene, h["t"], h["contact_forces"])
    theirs = wave_of(scene, h["t"], lammps.contact_forces)
    assert abs(theirs.decay - ours.decay) <= DECAY_TOLERANCE * abs(ours.decay)
    np.testing.assert_allclose(theirs.amplitude, ours.amplitude, rtol=1e-9)
    peak = np.abs(h["contact_forces"]).max(axis=0)
    assert (np.abs(lammps.contact_forces - h["contact_forces"]).max(axis=0) < 1e-6 * peak).all()
    assert np.abs(lammps.contact_forces[:, -1] - lammps.wall_force).max() < 1e-9 * peak[-1]
