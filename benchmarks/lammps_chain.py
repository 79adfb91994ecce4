"""A straight granchain chain in LAMMPS: the input, the serial run, and what comes back.

Shared by benchmarks/lammps_tapered.py (``make bench-lammps``: a tapered chain's wall force
and leading-pulse decay, issues 23 item 7 and 24 item 2) and benchmarks/lammps_peers.py
(``make bench-peers``: the paper's straight chain, cost per step side by side, issue 25
item 5). LAMMPS runs from .venv-lammps (its PyPI wheel, pinned in the Makefile's
LAMMPS_PINS) as a child process, ``lmp -in``, serially with one OpenMP thread; the two sides
exchange two small text files (the input written here, the history LAMMPS prints).

LAMMPS gets the chain from granchain's own arrays: the per-body radii and masses and the
per-contact Hertz rows of ``granchain.assembly.assemble(scene)``, the initial heights of
chain1d's ``initial_state``, the steps and sampling of the level's plan. How it holds it
(units si, atom_style sphere, pair_style granular, fix nve/sphere), the chain along z with
bead N on the wall at z = 0:
* bead i is atom type i (and atom id i), so every bead pair has its own pair_coeff:
  ``hertz/material E 0 nu`` (LAMMPS forms E* and F = (4/3) E* sqrt(R*) d^(3/2) itself from
  the beads' E and nu);
* the flat striker is a sphere of radius STRIKER_SPHERE_RADIUS (type and id N + 1) given the
  striker's mass, with ``hertz k`` per type pair, k = A_0 / sqrt(R* of that sphere on
  bead 1): LAMMPS's hertz force k sqrt(R* d) d is then exactly the flat's A_0 d^(3/2);
* the wall is ``fix wall/gran ... granular hertz k ... zplane 0 NULL`` (a flat: R* = R_N),
  k = A_N / sqrt(R_N); its force is the sum of the fix's per-atom z-forces (only bead N
  touches it).
* damping: ``damping coeff_restitution`` (LAMMPS's Tsuji form on the reduced mass, as
  granchain's) at the e of lammps_restitution(alpha), and ``limit_damping`` (a contact
  never pulls, as granchain's).
At every sample LAMMPS prints the step, the wall force and every atom's z-force (the pair
forces and the wall's, in body order: the striker, then beads 1..N). In a 1-D chain the
z-force on body j is F_j - F_{j-1} (contact j below it pushes it up, contact j - 1 above
it down), so every contact's normal force is the running sum from the striker contact
(``contact_forces_from_atoms``), and the last, the wall's, is the system's net force.
"""

from __future__ import annotations

import math
import os
import resource
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granchain.assembly import LAW_HERTZ_A, assemble, effective_radius
from granchain.models.chain1d import build_chain, initial_state
from granchain.models.registry import LEVELS
from granchain.quantities import AnalysisInputs, WaveProfile, wave_profile
from granchain.scene import Scene

LEVEL = LEVELS["chain1d"]
STRIKER_SPHERE_RADIUS = 0.1  # m: LAMMPS's stand-in for the flat striker face


def lammps_restitution(alpha: float) -> float:
    """The e for which LAMMPS's ``damping coeff_restitution`` (its Tsuji form: prefactor
    -sqrt(5) ln e / sqrt(pi^2 + ln^2 e) x sqrt(m* F_el / d), m* the reduced mass) gives
    granchain's alpha sqrt(m* A) d^(1/4)."""
    return math.exp(-alpha * math.pi / math.sqrt(5.0 - alpha**2))


def lammps_pair_k(hertz: float, r_i: float, r_j: float) -> float:
    """LAMMPS's ``hertz k`` for which its force k sqrt(R* d) d, R* of the two spheres it
    sees (math.inf: a flat wall), is the contact's A d^(3/2)."""
    return hertz / math.sqrt(effective_radius(r_i, r_j))


def _num(x: float) -> str:
    """A float as LAMMPS reads it back exactly (shortest round-trip repr)."""
    return repr(float(x))


def body_atom_ids(count: int) -> list[int]:
    """LAMMPS's atom ids in granchain's body order: the striker (id N + 1), beads 1..N."""
    return [count + 1, *range(1, count + 1)]


# what a LAMMPS run writes at the sample stride: ``print`` the step, the wall force and
# every body's z-force (fix print: what the comparisons read); ``dump`` every atom's id and
# z-force (dump custom: LAMMPS's cheapest per-atom text output, for the cost only); ``none``
LAMMPS_OUTPUTS = ("print", "dump", "none")


def lammps_input(scene: Scene, out: str, modulus_factor: float = 1.0,
                 steps: int | None = None, output: str = "print") -> str:
    """The LAMMPS input of ``scene``'s chain, run at the level's dt for the level's steps
    (or ``steps``), printing at the level's sample stride into ``out`` the step, the wall
    force and every body's z-force (module docstring; ``output``: LAMMPS_OUTPUTS).
    ``modulus_factor`` scales the beads' E on the LAMMPS side only: the comparison's own
    sensitivity. The scene's alpha_n > 0: Tsuji damping on every contact (``damping
    coeff_restitution`` at lammps_restitution(alpha), ``limit_damping``: a contact never
    pulls, as granchain's)."""
    x = assemble(scene)
    plan = LEVEL.plan(scene)
    n = x.count
    radii, masses, hertz = x.radius[1:], x.mass[1:], x.params[x.chain, LAW_HERTZ_A]
    bead = x.materials[int(x.material[1])]
    if any(x.materials[int(m)] != bead for m in x.material[1:]):
        raise ValueError("lammps_input: one bead material (its pair_coeff * *)")
    z = initial_state(scene, build_chain(scene)).height  # striker face, bead centres
    alpha = scene.contact.damping("steel_steel")[0]
    striker_type = n + 1
    rs = STRIKER_SPHERE_RADIUS
    top = z[0] + 2 * rs + 0.01
    half = rs + 0.01
    k_striker = lammps_pair_k(hertz[0], radii[0], rs)
    k_wall = lammps_pair_k(hertz[n], radii[n - 1], math.inf)
    e, nu = bead.youngs_modulus * modulus_factor, bead.poisson_ratio
    no_friction = "tangential linear_nohistory 0.0 0.0"
    damp = "0.0"
    if alpha > 0:
        damp = _num(lammps_restitution(alpha))
        no_friction = f"damping coeff_restitution {no_friction} limit_damping"
    if output not in LAMMPS_OUTPUTS:
        raise ValueError(f"lammps_input: output {output!r}, not one of {LAMMPS_OUTPUTS}")
    body_forces = " ".join(f"$(fz[{i}]:%.17g)" for i in body_atom_ids(n))
    stride = plan.strides["t"]
    writes = {"print": [f'fix out all print {stride} "$(step) $(v_wall_force:%.17g) '
                        f'{body_forces}" file {out} screen no'],
              "dump": [f"dump out all custom {stride} {out} id fz",
                       "dump_modify out sort id format float %.17g"],
              "none": []}[output]
    lines = [
        "units si", "atom_style sphere", "dimension 3", "boundary f f f",
        "atom_modify map array",
        f"region box block {_num(-half)} {_num(half)} {_num(-half)} {_num(half)} "
        f"-0.01 {_num(top)}",
        f"create_box {striker_type} box", "comm_modify vel yes",
    ]
    for i in range(n):
        lines += [f"create_atoms {i + 1} single 0 0 {_num(z[i + 1])}",
                  f"set atom {i + 1} diameter {_num(2 * radii[i])}",
                  f"set atom {i + 1} mass {_num(masses[i])}"]
    lines += [f"create_atoms {striker_type} single 0 0 {_num(z[0] + rs)}",
              f"set atom {striker_type} diameter {_num(2 * rs)}",
              f"set atom {striker_type} mass {_num(x.mass[0])}",
              "velocity all set 0.0 0.0 0.0",
              f"set atom {striker_type} vz {_num(-scene.striker.impact_velocity)}",
              "pair_style granular",
              # every bead pair (and a never-touching striker pair) from the beads' E and nu
              f"pair_coeff * * hertz/material {_num(e)} {damp} {_num(nu)} {no_friction}",
              # the flat striker face on bead 1: the flat's own A_0
              f"pair_coeff 1 {striker_type} hertz {_num(k_striker)} {damp} {no_friction}",
              "neighbor 0.001 bin", "neigh_modify every 1 delay 0 check yes",
              f"fix wall all wall/gran granular hertz {_num(k_wall)} {damp} {no_friction} "
              "zplane 0.0 NULL contacts",
              "fix nve all nve/sphere",
              "compute wall_force all reduce sum f_wall[4]",
              "variable wall_force equal c_wall_force",
              f"timestep {_num(plan.dt)}",
              # after fix wall: the printed forces hold the wall's
              *writes,
              "thermo 0",
              f"run {plan.steps if steps is None else steps}"]
    return "\n".join(lines) + "\n"


def contact_forces_from_atoms(body_fz: np.ndarray) -> np.ndarray:
    """Every contact's normal force (samples x contacts 0..N, compressive positive) from the
    bodies' z-forces (samples x bodies: the striker, beads 1..N): F_c = sum of f_z over
    bodies 0..c, as f_z of body j is F_j - F_{j-1}; the last, F_N, is the wall's."""
    return np.cumsum(np.asarray(body_fz, dtype=float), axis=1)


@dataclass(frozen=True)
class LammpsRun:
    """What one LAMMPS run printed, and what it cost."""

    step: np.ndarray
    wall_force: np.ndarray  # N: the fix wall/gran's own sum
    contact_forces: np.ndarray  # N, samples x contacts 0..N (contact_forces_from_atoms)
    cpu_time: float  # s: user + system of the lmp process (start-up included)
    wall_time: float  # s: of the lmp process


def run_lammps(lmp: str, script: str, out: Path, read: bool = True) -> LammpsRun:
    """Run ``script`` with the ``lmp`` of .venv-lammps, serially, one OpenMP thread; with
    ``read`` (a script of output ``print``) read back what it printed into ``out``, else
    (a timing) only its costs."""
    inp = out.with_suffix(".in")
    inp.write_text(script)
    out.unlink(missing_ok=True)  # a file of an earlier run is no answer
    env = dict(os.environ, OMP_NUM_THREADS="1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([lmp, "-in", str(inp), "-log", "none"],
                          env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0 or (read and not out.exists()):
        raise RuntimeError(f"LAMMPS failed ({done.returncode}): {done.stdout[-2000:]}"
                           f"{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    data = np.loadtxt(out, comments="#", ndmin=2) if read else np.zeros((0, 2))
    return LammpsRun(data[:, 0].astype(np.int64), data[:, 1],
                     contact_forces_from_atoms(data[:, 2:]), cpu, wall)


def lammps_versions(lmp: str) -> str:
    """The lammps and mpich wheels installed beside ``lmp`` (the Makefile pins them)."""
    code = ("from importlib.metadata import version as v; "
            "print(f\"lammps=={v('lammps')}, mpich=={v('mpich')}\")")
    done = subprocess.run([str(Path(lmp).parent / "python"), "-c", code], capture_output=True,
                          text=True, check=False)
    return done.stdout.strip() or f"unknown ({done.stderr.strip()[-200:]})"


def wave_of(scene: Scene, t: np.ndarray, contact_forces: np.ndarray) -> WaveProfile | None:
    """granchain's own wave analysis (quantities.wave_profile, as a run's derived values
    use it) of every contact's force history ``contact_forces`` at the samples ``t`` of
    ``scene``'s chain: the leading pulse's arrival and amplitude per contact, its fitted
    decay per bead."""
    return wave_profile({"t": t, "contact_forces": contact_forces},
                        AnalysisInputs.of_scene(scene))


def history_difference(ours: np.ndarray, theirs: np.ndarray) -> np.ndarray:
    """Per contact, max over the samples of |F_granchain - F_LAMMPS| over granchain's peak
    of that contact (samples x contacts in, one per contact out)."""
    if ours.shape != theirs.shape:
        raise RuntimeError(f"LAMMPS printed {theirs.shape} (samples x contacts), granchain "
                           f"stored {ours.shape}")
    return np.abs(ours - theirs).max(axis=0) / np.abs(ours).max(axis=0)
