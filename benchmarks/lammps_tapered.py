"""A tapered chain's wall force: granchain's chain1d level against LAMMPS (issue 23 item 7).

    make bench-lammps
    .venv/bin/python benchmarks/lammps_tapered.py --lmp .venv-lammps/bin/lmp

``make bench-lammps`` builds .venv-lammps (LAMMPS from its PyPI wheel, ``lammps[mpi]``, and
the ``mpich`` wheel its mpi extra pulls in, both pinned in the Makefile's LAMMPS_PINS; the
wheel's ``lmp`` puts mpich's libmpi.so.12 on its own library path) and runs this script
with the project's .venv: granchain runs here, LAMMPS runs serially as a child process
(``lmp -in``) in its own environment, and the two exchange two small text files (the
LAMMPS input this script writes, the wall-force history LAMMPS prints). Not run by CI;
tests/test_lammps_tapered.py checks the chain and the LAMMPS input without LAMMPS.

The chain is a config, benchmarks/lammps_tapered.yaml: N = 12 steel beads numbered from the
striker end, ``beads.radius: {taper: 0.9, first: 9.53 mm}``, masses from 440C's density, the
paper's lightest striker (a flat face) at the paper's v0, a fixed flat sensor under bead N,
g = 0 (LAMMPS has none) and no settle, so every contact just touches at t = 0. granchain runs
it as any config runs: ``granchain.models.base.simulate`` on the loaded scene at the chain1d
level, velocity Verlet at the config's fixed dt = 10 ns, the wall force its
``sensor_force`` history. Pure Hertz (``contact.alpha_n: 0``), then Tsuji damping
alpha_n = 0.01 on every contact. With damping the two differ at O(dt): LAMMPS evaluates the
damping force with the half-step velocity, granchain with a second-order predictor of the
end-of-step one (core/chain1d.py), so the damped case is also run at dt/2 and dt/4.

LAMMPS gets the same chain from granchain's own arrays: the per-body radii and masses and
the per-contact Hertz rows of ``granchain.assembly.assemble(scene)``, the initial heights of
chain1d's ``initial_state``, the steps and sampling of the level's plan. How it holds it
(units si, atom_style sphere, pair_style granular, fix nve/sphere):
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from granchain.assembly import LAW_HERTZ_A, assemble, effective_radius  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.models.base import simulate  # noqa: E402
from granchain.models.chain1d import build_chain, initial_state  # noqa: E402
from granchain.models.registry import LEVELS  # noqa: E402
from granchain.scene import Scene  # noqa: E402

CONFIG = ROOT / "benchmarks" / "lammps_tapered.yaml"
LEVEL = LEVELS["chain1d"]
STRIKER_SPHERE_RADIUS = 0.1  # m: LAMMPS's stand-in for the flat striker face
TOLERANCE = 1e-3  # of the peak wall force: the must-show
ALPHA_N = 0.01  # the damped case: configs/paper.yaml's contact.alpha_n on every contact


def tapered_scene(*overrides: str, alpha: float = 0.0, refine: int = 1) -> Scene:
    """The one scene of benchmarks/lammps_tapered.yaml with ``overrides`` (``KEY=VALUE``, as
    ``--set``), Tsuji ``alpha`` on every contact, and its dt divided by ``refine`` (the
    sample times kept)."""
    dt = load_config(CONFIG).scenes[0].solver.dt
    scenes = load_config(CONFIG, [*overrides, f"contact.alpha_n={alpha!r}",
                                  f"solver.dt={dt / refine!r} s"]).scenes
    if len(scenes) != 1:
        raise ValueError(f"{CONFIG.name} with {overrides} gives {len(scenes)} scenes, not 1")
    return scenes[0]


def granchain_wall_force(scene: Scene) -> tuple[np.ndarray, float]:
    """(the wall force at the plan's samples, the kernel's wall time in s) of ``scene`` run
    by granchain's own entry point at the chain1d level."""
    result = simulate(scene, LEVEL)
    return result.histories["sensor_force"], result.wall_time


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


def lammps_input(scene: Scene, out: str, modulus_factor: float = 1.0) -> str:
    """The LAMMPS input of ``scene``'s chain, run at the level's dt and steps, printing the
    wall force at the level's samples into ``out`` (module docstring: how LAMMPS holds the
    flats). ``modulus_factor`` scales the beads' E on the LAMMPS side only: the comparison's
    own sensitivity. The scene's alpha_n > 0: Tsuji damping on every contact (``damping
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
              f"timestep {_num(plan.dt)}",
              f'fix out all print {plan.strides["t"]} "$(step) $(v_wall_force:%.17g)" '
              f"file {out} screen no",
              "thermo 0",
              f"run {plan.steps}"]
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
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a config override of benchmarks/lammps_tapered.yaml "
                             "(beads.count=5, say)")
    args = parser.parse_args(argv)
    command = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    scene = tapered_scene(*args.set)
    x, plan = assemble(scene), LEVEL.plan(scene)
    dt, every = plan.dt, plan.strides["t"]
    print(f"{' '.join([str(CONFIG.relative_to(ROOT)), *args.set])}: {x.count} beads, "
          f"beads.radius = {scene.beads.radius[0] * 1e3:g} mm ... "
          f"{scene.beads.radius[-1] * 1e3:.3f} mm, masses {x.mass[1] * 1e3:.2f}.."
          f"{x.mass[-1] * 1e3:.3f} g; striker {x.mass[0] * 1e3:g} g at "
          f"{scene.striker.impact_velocity:.4g} m/s; g = {scene.gravity:g}; "
          f"dt = {dt:g} s, {plan.steps} steps")
    print(f"command: {command}")
    print(f"LAMMPS: {lammps_versions(args.lmp)}, serial (one process, one OpenMP thread)")
    print()
    print("| chain | peak wall force, granchain (N) | at (ms) | peak, LAMMPS (N) | "
          "max \\|F_granchain − F_LAMMPS\\| / peak | for scale: max \\|F(dt) − F(dt/2)\\| "
          "/ peak, granchain | kernel time granchain / wall time LAMMPS (s) |")
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "wall_force.txt"
        for label, alpha in (("pure Hertz", 0.0), (f"Tsuji α_n = {ALPHA_N:g}", ALPHA_N)):
            here = tapered_scene(*args.set, alpha=alpha)
            ours, ours_time = granchain_wall_force(here)
            half, _ = granchain_wall_force(tapered_scene(*args.set, alpha=alpha, refine=2))
            start = time.perf_counter()
            theirs = lammps_wall_force(args.lmp, lammps_input(here, str(out)), out)
            theirs_time = time.perf_counter() - start
            if theirs.shape != ours.shape:
                raise RuntimeError(f"LAMMPS wrote {theirs.shape[0]} samples, granchain "
                                   f"{ours.shape[0]}")
            peak = ours.max()
            error = np.abs(ours - theirs).max() / peak
            worst = max(worst, error)
            print(f"| {label} | {peak:.6f} | {ours.argmax() * every * dt * 1e3:.4f} | "
                  f"{theirs.max():.6f} | {error:.1e} | {np.abs(ours - half).max() / peak:.1e} "
                  f"| {ours_time:.2f} / {theirs_time:.2f} |")
            if alpha > 0.0:  # LAMMPS damps with the half-step velocity: first order in dt
                for k in (2, 4):
                    finer_scene = tapered_scene(*args.set, alpha=alpha, refine=k)
                    finer, _ = granchain_wall_force(finer_scene)
                    theirs = lammps_wall_force(args.lmp, lammps_input(finer_scene, str(out)),
                                               out)
                    print(f"| {label}, dt/{k} on both sides | {finer.max():.6f} | | "
                          f"{theirs.max():.6f} | "
                          f"{np.abs(finer - theirs).max() / finer.max():.1e} | | |")
            if alpha == 0.0:  # the comparison's resolution: one modulus 1 % off on one side
                stiffer = lammps_wall_force(args.lmp, lammps_input(here, str(out), 1.01), out)
                print(f"| pure Hertz, LAMMPS's bead E 1 % higher (for scale) | | | "
                      f"{stiffer.max():.6f} | {np.abs(ours - stiffer).max() / peak:.1e} | | |")
    ok = worst <= TOLERANCE
    print(f"\n{'PASS' if ok else 'FAIL'}: the largest, {worst:.1e}, "
          f"{'<=' if ok else '>'} {TOLERANCE:g}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
