"""A tapered chain's wall force: granchain's chain1d kernel against LAMMPS (issue 23 item 7).

    make bench-lammps
    .venv/bin/python benchmarks/lammps_tapered.py --lmp .venv-lammps/bin/lmp

``make bench-lammps`` builds .venv-lammps (LAMMPS from its PyPI wheel, ``lammps[mpi]``, and
the ``mpich`` wheel its mpi extra pulls in, both pinned in the Makefile's LAMMPS_PINS; the
wheel's ``lmp`` puts mpich's libmpi.so.12 on its own library path) and runs this script
with the project's .venv: granchain runs here, LAMMPS runs serially as a child process
(``lmp -in``) in its own environment, and the two exchange two small text files (the
LAMMPS input this script writes, the wall-force history LAMMPS prints). Not run by CI;
tests/test_lammps_tapered.py checks the chain this script builds without LAMMPS.

The chain: N steel beads numbered 1..N from the striker end, bead 1 of radius R = 9.53 mm,
each next one q = 0.9 times the one before, masses from the density of configs/paper.yaml's
steel_440c (E, nu from there too), a flat striker of the paper's lightest mass at the
paper's v0, a fixed flat wall under bead N. Pure Hertz (no damping), then Tsuji damping
alpha_n = 0.01 on every contact; no friction, g = 0, the same velocity-Verlet step dt on
both sides, every contact just touching at t = 0. With damping the two differ at O(dt):
LAMMPS evaluates the damping force with the half-step velocity, granchain with a
second-order predictor of the end-of-step one (core/chain1d.py), so the damped case is
also run at dt/2 and dt/4.

How LAMMPS holds it (units si, atom_style sphere, pair_style granular, fix nve/sphere):
* bead i is atom type i, so every bead pair has its own pair_coeff: ``hertz/material E 0
  nu`` (LAMMPS forms E* and F = (4/3) E* sqrt(R*) d^(3/2) itself from 440C's E and nu);
* the flat striker is a sphere of radius STRIKER_SPHERE_RADIUS (type N + 1) given the
  striker's mass, with ``hertz k`` per type pair, k = A_0 / sqrt(R* of that sphere on
  bead 1): LAMMPS's hertz force k sqrt(R* d) d is then exactly the flat's A_0 d^(3/2);
* the wall is ``fix wall/gran ... granular hertz k ... zplane 0 NULL`` (a flat: R* = R_N),
  k = A_N / sqrt(R_N); its force is the sum of the fix's per-atom z-forces (only bead N
  touches it).
* damping: ``damping coeff_restitution`` (LAMMPS's Tsuji form on the reduced mass, as
  granchain's) at the e of lammps_restitution(alpha), and ``limit_damping`` (a contact
  never pulls, as granchain's).
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from granchain.assembly import (  # noqa: E402
    effective_modulus,
    effective_radius,
    hertz_coefficient,
    reduced_mass,
    tsuji_coefficient,
)
from granchain.config import load_config  # noqa: E402
from granchain.core.chain1d import integrate_chain1d  # noqa: E402
from granchain.core.structs import (  # noqa: E402
    CHAIN1D_SENSOR_CONTACT,
    Chain1d,
    Chain1dFixedSteps,
    Chain1dState,
    chain1d_samples,
)
from granchain.scene import Material  # noqa: E402

PAPER = ROOT / "configs" / "paper.yaml"

COUNT = 12  # beads
FIRST_RADIUS = 9.53e-3  # m, bead 1 (the paper's beads)
TAPER = 0.9  # R_{i+1} / R_i
DT = 1e-8  # s, both sides
T_END = 1.2e-3  # s: the wave crosses the chain and its first wall peak has passed
SAMPLE_EVERY = 10  # steps between the compared samples
STRIKER_SPHERE_RADIUS = 0.1  # m: LAMMPS's stand-in for the flat striker face
TOLERANCE = 1e-3  # of the peak wall force: the must-show
ALPHA_N = 0.01  # the damped case: configs/paper.yaml's contact.alpha_n on every contact


class TaperedChain(NamedTuple):
    """A chain at the level of granchain's model arrays: bodies 0..N (0 = the striker),
    contacts 0..N (0 = striker face on bead 1, N = bead N on the wall)."""

    radii: np.ndarray  # (N,) bead radii, bead 1 first
    masses: np.ndarray  # (N,) bead masses
    striker_mass: float
    impact_velocity: float
    hertz: np.ndarray  # (N + 1,) Hertz A_c per contact
    contact_length: np.ndarray  # (N + 1,) the radii that meet at contact c (a face: 0)


def tapered_radii(count: int, first: float, taper: float) -> np.ndarray:
    """Bead 1 of radius ``first``, each next one ``taper`` times the one before."""
    return first * taper ** np.arange(count, dtype=float)


def density_masses(radii: np.ndarray, material: Material) -> np.ndarray:
    """Solid spheres of the material's density."""
    return material.density * 4.0 / 3.0 * math.pi * radii**3


def chain_contacts(radii: np.ndarray, bead: Material, striker: Material,
                   sensor: Material) -> tuple[np.ndarray, np.ndarray]:
    """(Hertz A_c, contact length L_c) of contacts 0..N: the striker's flat face on bead 1,
    bead c on bead c + 1, bead N on the flat sensor (granchain.scene's Hertz helpers, the
    ones every level uses)."""
    n = len(radii)
    e_bb = effective_modulus(bead, bead)
    a = np.empty(n + 1)
    length = np.empty(n + 1)
    a[0] = hertz_coefficient(radii[0], effective_modulus(bead, striker))
    length[0] = radii[0]
    for c in range(1, n):
        a[c] = hertz_coefficient(effective_radius(radii[c - 1], radii[c]), e_bb)
        length[c] = radii[c - 1] + radii[c]
    a[n] = hertz_coefficient(radii[n - 1], effective_modulus(bead, sensor))
    length[n] = radii[n - 1]
    return a, length


def paper_materials() -> tuple[Material, Material, Material, float, float]:
    """configs/paper.yaml's (bead, striker, sensor) materials, its lightest striker mass and
    its impact speed."""
    scenes = load_config(PAPER).scenes
    scene = min(scenes, key=lambda s: s.striker.mass)
    return (scene.beads.material, scene.striker.material, scene.sensor,
            scene.striker.mass, scene.striker.impact_velocity)


def tapered_chain(count: int = COUNT, first: float = FIRST_RADIUS,
                  taper: float = TAPER) -> tuple[TaperedChain, Material]:
    """The benchmark's chain (module docstring), and its bead material."""
    bead, striker, sensor, striker_mass, v0 = paper_materials()
    radii = tapered_radii(count, first, taper)
    a, length = chain_contacts(radii, bead, striker, sensor)
    return TaperedChain(radii, density_masses(radii, bead), striker_mass, v0, a,
                        length), bead


def tsuji_coefficients(chain: TaperedChain, alpha: float) -> np.ndarray:
    """Tsuji gamma_c / d^(1/4) = alpha sqrt(m_c A_c) of contacts 0..N, m_c the reduced mass
    of the two bodies (the fixed wall: bead N's own), granchain's convention."""
    bodies = np.concatenate(([chain.striker_mass], chain.masses, [math.inf]))
    return np.array([tsuji_coefficient(alpha, reduced_mass(bodies[c], bodies[c + 1]), a)
                     for c, a in enumerate(chain.hertz)])


def lammps_restitution(alpha: float) -> float:
    """The e for which LAMMPS's ``damping coeff_restitution`` (its Tsuji form: prefactor
    -sqrt(5) ln e / sqrt(pi^2 + ln^2 e) x sqrt(m* F_el / d), m* the reduced mass) gives
    granchain's alpha sqrt(m* A) d^(1/4)."""
    return math.exp(-alpha * math.pi / math.sqrt(5.0 - alpha**2))


def touching_heights(contact_length: np.ndarray) -> np.ndarray:
    """Striker face height, then bead centre heights, wall at 0, every contact at d = 0."""
    n = len(contact_length) - 1
    z = np.zeros(n + 1)
    below = 0.0
    for c in range(n, 0, -1):
        z[c] = below + contact_length[c]
        below = z[c]
    z[0] = z[1] + contact_length[0]
    return z


def granchain_wall_force(radii: np.ndarray, masses: np.ndarray, striker_mass: float,
                         impact_velocity: float, hertz: np.ndarray,
                         contact_length: np.ndarray, dt: float, n_steps: int,
                         sample_every: int, tsuji: np.ndarray | None = None) -> np.ndarray:
    """The wall force at steps 0, every, 2 every, ... from granchain's chain1d Verlet kernel
    given per-body masses and per-contact Hertz and Tsuji coefficients (no Tsuji: undamped;
    g = 0). ``radii``
    enter through ``contact_length``; they stay in the signature for the later switch to a
    config with ``beads.radius: {taper: q, first: R}``."""
    assert len(radii) == len(masses) == len(hertz) - 1 == len(contact_length) - 1
    chain = Chain1d(mass=np.concatenate(([striker_mass], masses)),
                    contact_length=np.asarray(contact_length, dtype=float),
                    hertz_coef=np.asarray(hertz, dtype=float),
                    tsuji_coef=(np.zeros(len(hertz)) if tsuji is None
                                else np.asarray(tsuji, dtype=float)), gravity=0.0)
    velocity = np.zeros(len(masses) + 1)
    velocity[0] = -impact_velocity
    state = Chain1dState(height=touching_heights(chain.contact_length), velocity=velocity)
    energy = 0.5 * striker_mass * impact_velocity**2
    run = Chain1dFixedSteps(dt=dt, n_steps=n_steps, sample_every=sample_every,
                            energy_scale=energy, energy_tolerance=1e-3)
    samples = chain1d_samples(n_steps // sample_every + 1, len(hertz))
    status, _steps, rows = integrate_chain1d(chain, state, run, samples)
    if status != 0 or rows != samples.contact_force.shape[0]:
        raise RuntimeError(f"granchain run failed: status {status}, {rows} rows")
    return samples.contact_force[:, CHAIN1D_SENSOR_CONTACT].copy()


def lammps_pair_k(hertz: float, r_i: float, r_j: float) -> float:
    """LAMMPS's ``hertz k`` for which its force k sqrt(R* d) d, R* of the two spheres it
    sees (math.inf: a flat wall), is the contact's A d^(3/2)."""
    return hertz / math.sqrt(effective_radius(r_i, r_j))


def _num(x: float) -> str:
    """A float as LAMMPS reads it back exactly (shortest round-trip repr)."""
    return repr(float(x))


def lammps_input(chain: TaperedChain, bead: Material, dt: float, n_steps: int,
                 sample_every: int, out: str, modulus_factor: float = 1.0,
                 alpha: float = 0.0) -> str:
    """The LAMMPS input of the same chain, printing the wall force every ``sample_every``
    steps into ``out`` (module docstring: how LAMMPS holds the flats). ``modulus_factor``
    scales the beads' E on the LAMMPS side only: the comparison's own sensitivity.
    ``alpha`` > 0: Tsuji damping on every contact (``damping coeff_restitution`` at
    lammps_restitution(alpha), ``limit_damping``: a contact never pulls, as granchain's)."""
    n = len(chain.radii)
    striker_type = n + 1
    z = touching_heights(chain.contact_length)
    rs = STRIKER_SPHERE_RADIUS
    top = z[0] + 2 * rs + 0.01
    half = rs + 0.01
    k_striker = lammps_pair_k(chain.hertz[0], chain.radii[0], rs)
    k_wall = lammps_pair_k(chain.hertz[n], chain.radii[n - 1], math.inf)
    e, nu = bead.youngs_modulus * modulus_factor, bead.poisson_ratio
    no_friction = "tangential linear_nohistory 0.0 0.0"
    damp = "0.0"
    if alpha > 0:
        damp = _num(lammps_restitution(alpha))
        no_friction = f"damping coeff_restitution {no_friction} limit_damping"
    lines = [
        "units si", "atom_style sphere", "dimension 3", "boundary f f f",
        "atom_modify map array",
        f"region box block {_num(-half)} {_num(half)} {_num(-half)} {_num(half)} "
        f"-0.01 {_num(top)}",
        f"create_box {striker_type} box", "comm_modify vel yes",
    ]
    for i in range(n):
        lines += [f"create_atoms {i + 1} single 0 0 {_num(z[i + 1])}",
                  f"set atom {i + 1} diameter {_num(2 * chain.radii[i])}",
                  f"set atom {i + 1} mass {_num(chain.masses[i])}"]
    lines += [f"create_atoms {striker_type} single 0 0 {_num(z[0] + rs)}",
              f"set atom {striker_type} diameter {_num(2 * rs)}",
              f"set atom {striker_type} mass {_num(chain.striker_mass)}",
              "velocity all set 0.0 0.0 0.0",
              f"set atom {striker_type} vz {_num(-chain.impact_velocity)}",
              "pair_style granular",
              # every bead pair (and a never-touching striker pair) from 440C's E and nu
              f"pair_coeff * * hertz/material {_num(e)} {damp} {_num(nu)} {no_friction}",
              # the flat striker face on bead 1: the flat's own A_0
              f"pair_coeff 1 {striker_type} hertz {_num(k_striker)} {damp} {no_friction}",
              "neighbor 0.001 bin", "neigh_modify every 1 delay 0 check yes",
              f"fix wall all wall/gran granular hertz {_num(k_wall)} {damp} {no_friction} "
              "zplane 0.0 NULL contacts",
              "fix nve all nve/sphere",
              "compute wall_force all reduce sum f_wall[4]",
              "variable wall_force equal c_wall_force",
              f"timestep {_num(dt)}",
              f'fix out all print {sample_every} "$(step) $(v_wall_force:%.17g)" '
              f"file {out} screen no",
              "thermo 0",
              f"run {n_steps}"]
    return "\n".join(lines) + "\n"


def lammps_wall_force(lmp: str, script: str, out: Path) -> np.ndarray:
    """Run ``script`` with the ``lmp`` of .venv-lammps, serially, one OpenMP thread."""
    inp = out.with_suffix(".in")
    inp.write_text(script)
    out.unlink(missing_ok=True)  # a file of an earlier run is no answer
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run([lmp, "-in", str(inp), "-log", "none"],
                          env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0 or not out.exists():
        raise RuntimeError(f"LAMMPS failed ({done.returncode}): {done.stdout[-2000:]}"
                           f"{done.stderr[-2000:]}")
    data = np.loadtxt(out, comments="#")
    return data[:, 1]


def lammps_versions(lmp: str) -> str:
    """The lammps and mpich wheels installed beside ``lmp`` (the Makefile pins them)."""
    code = ("from importlib.metadata import version as v; "
            "print(f\"lammps=={v('lammps')}, mpich=={v('mpich')}\")")
    done = subprocess.run([str(Path(lmp).parent / "python"), "-c", code], capture_output=True,
                          text=True, check=False)
    return done.stdout.strip() or f"unknown ({done.stderr.strip()[-200:]})"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lmp", default=str(ROOT / ".venv-lammps" / "bin" / "lmp"),
                        help="the lmp of the LAMMPS venv (make bench-lammps builds it)")
    parser.add_argument("--count", type=int, default=COUNT)
    parser.add_argument("--taper", type=float, default=TAPER)
    args = parser.parse_args(argv)
    command = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    chain, bead = tapered_chain(args.count, FIRST_RADIUS, args.taper)
    n_steps = round(T_END / DT)
    print(f"{args.count} beads, R_1 = {FIRST_RADIUS * 1e3:g} mm, q = {args.taper:g} "
          f"(R_N = {chain.radii[-1] * 1e3:.3f} mm), masses {chain.masses[0] * 1e3:.2f}"
          f"..{chain.masses[-1] * 1e3:.3f} g; striker {chain.striker_mass * 1e3:g} g at "
          f"{chain.impact_velocity:.4g} m/s; dt = {DT:g} s, {n_steps} steps")
    print(f"command: {command}")
    print(f"LAMMPS: {lammps_versions(args.lmp)}, serial (one process, one OpenMP thread)")
    print()
    print("| chain | peak wall force, granchain (N) | at (ms) | peak, LAMMPS (N) | "
          "max \\|F_granchain − F_LAMMPS\\| / peak | for scale: max \\|F(dt) − F(dt/2)\\| "
          "/ peak, granchain | wall time granchain / LAMMPS (s) |")
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "wall_force.txt"
        for label, alpha in (("pure Hertz", 0.0), (f"Tsuji α_n = {ALPHA_N:g}", ALPHA_N)):
            tsuji = tsuji_coefficients(chain, alpha)
            start = time.perf_counter()
            ours = granchain_wall_force(chain.radii, chain.masses, chain.striker_mass,
                                        chain.impact_velocity, chain.hertz,
                                        chain.contact_length, DT, n_steps, SAMPLE_EVERY, tsuji)
            ours_time = time.perf_counter() - start
            half = granchain_wall_force(chain.radii, chain.masses, chain.striker_mass,
                                        chain.impact_velocity, chain.hertz,
                                        chain.contact_length, DT / 2, 2 * n_steps,
                                        2 * SAMPLE_EVERY, tsuji)
            start = time.perf_counter()
            theirs = lammps_wall_force(args.lmp, lammps_input(
                chain, bead, DT, n_steps, SAMPLE_EVERY, str(out), alpha=alpha), out)
            theirs_time = time.perf_counter() - start
            if theirs.shape != ours.shape:
                raise RuntimeError(f"LAMMPS wrote {theirs.shape[0]} samples, granchain "
                                   f"{ours.shape[0]}")
            peak = ours.max()
            error = np.abs(ours - theirs).max() / peak
            worst = max(worst, error)
            print(f"| {label} | {peak:.6f} | {ours.argmax() * SAMPLE_EVERY * DT * 1e3:.4f} | "
                  f"{theirs.max():.6f} | {error:.1e} | {np.abs(ours - half).max() / peak:.1e} "
                  f"| {ours_time:.2f} / {theirs_time:.2f} |")
            if alpha > 0.0:  # LAMMPS damps with the half-step velocity: first order in dt
                for k in (2, 4):
                    finer = granchain_wall_force(
                        chain.radii, chain.masses, chain.striker_mass, chain.impact_velocity,
                        chain.hertz, chain.contact_length, DT / k, k * n_steps,
                        k * SAMPLE_EVERY, tsuji)
                    theirs = lammps_wall_force(args.lmp, lammps_input(
                        chain, bead, DT / k, k * n_steps, k * SAMPLE_EVERY, str(out),
                        alpha=alpha), out)
                    print(f"| {label}, dt/{k} on both sides | {finer.max():.6f} | | "
                          f"{theirs.max():.6f} | "
                          f"{np.abs(finer - theirs).max() / finer.max():.1e} | | |")
            if alpha == 0.0:  # the comparison's resolution: one modulus 1 % off on one side
                stiffer = lammps_wall_force(args.lmp, lammps_input(
                    chain, bead, DT, n_steps, SAMPLE_EVERY, str(out), 1.01), out)
                print(f"| pure Hertz, LAMMPS's bead E 1 % higher (for scale) | | | "
                      f"{stiffer.max():.6f} | {np.abs(ours - stiffer).max() / peak:.1e} | | |")
    ok = worst <= TOLERANCE
    print(f"\n{'PASS' if ok else 'FAIL'}: the largest, {worst:.1e}, "
          f"{'<=' if ok else '>'} {TOLERANCE:g}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
