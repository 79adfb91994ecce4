"""A tapered chain's wall force and leading pulse, chain1d against LAMMPS (issues 23, 24).

    make bench-lammps
    .venv/bin/python benchmarks/lammps_tapered.py --lmp .venv-lammps/bin/lmp

``make bench-lammps`` builds .venv-lammps (LAMMPS from its PyPI wheel, ``lammps[mpi]``, and
the ``mpich`` wheel its mpi extra pulls in, both pinned in the Makefile's LAMMPS_PINS; the
wheel's ``lmp`` puts mpich's libmpi.so.12 on its own library path) and runs this script
with the project's .venv: granchain runs here, LAMMPS runs serially as a child process
(``lmp -in``) in its own environment, and the two exchange two small text files (the
LAMMPS input this script writes, the force histories LAMMPS prints). Not run by CI;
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

How LAMMPS holds the chain, and how every contact's force comes back from its per-atom
z-forces: benchmarks/lammps_chain.py (shared with ``make bench-peers``).

The leading pulse (issue 24 item 2): both sides' every-contact force histories (granchain's
``contact_forces``; LAMMPS's from its printed per-atom z-forces) go through granchain's own
wave analysis, ``granchain.quantities.wave_profile`` as a run's derived values use it: the
pulse's amplitude contact by contact and its decay per bead fitted over the interior
contacts; the must-show: the two decays within 2 %.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.lammps_chain import (  # noqa: E402
    LEVEL,
    LammpsRun,
    history_difference,
    lammps_input,
    lammps_versions,
    run_lammps,
    wave_of,
)
from granchain.assembly import assemble  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.models.base import RunResult, simulate  # noqa: E402
from granchain.scene import Scene  # noqa: E402

CONFIG = ROOT / "benchmarks" / "lammps_tapered.yaml"
TOLERANCE = 1e-3  # of the peak wall force: issue 23's must-show
DECAY_TOLERANCE = 0.02  # relative, on the leading pulse's decay per bead: issue 24's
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


def relative(ours: float, theirs: float) -> float:
    """(theirs - ours) / |ours|."""
    return (theirs - ours) / abs(ours)


def pulse_table(scene: Scene, ours: RunResult, theirs: LammpsRun) -> tuple[list[str], float]:
    """The leading pulse on both sides by granchain's own wave analysis (lammps_chain.wave_of
    on granchain's ``contact_forces`` and on LAMMPS's contact forces): the markdown rows of
    its amplitude contact by contact, the histories' difference per contact and the fitted
    decay per bead; and the decays' relative difference."""
    h = ours.histories
    mine = wave_of(scene, h["t"], h["contact_forces"])
    yours = wave_of(scene, h["t"], theirs.contact_forces)
    if mine is None or yours is None:
        raise RuntimeError("no leading pulse: the run stores no contact_forces")
    diff = history_difference(h["contact_forces"], theirs.contact_forces)
    lines = ["| contact c | in the fit | arrival, granchain (ms) | amplitude, granchain (N) | "
             "amplitude, LAMMPS (N) | relative difference | max \\|F_c,granchain − "
             "F_c,LAMMPS\\| / peak of F_c |", "|---|---|---|---|---|---|---|"]
    for c, fit, t, a, b, d in zip(mine.contact, mine.fitted, mine.arrival, mine.amplitude,
                                  yours.amplitude, diff, strict=True):
        lines.append(f"| {c} | {'yes' if fit else 'no'} | {t * 1e3:.4f} | {a:.6f} | {b:.6f} | "
                     f"{relative(a, b):.1e} | {d:.1e} |")
    decay = relative(mine.decay, yours.decay)
    lines += ["", f"decay per bead (fitted over contacts {mine.contact[mine.fitted].min()}.."
              f"{mine.contact[mine.fitted].max()}): granchain {mine.decay:.8f}, LAMMPS "
              f"{yours.decay:.8f}, relative difference {decay:.1e}; pulse speed granchain "
              f"{mine.speed:.4f} m/s, LAMMPS {yours.speed:.4f} m/s"]
    return lines, decay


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
    worst, pulses, decays = 0.0, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "forces.txt"
        for label, alpha in (("pure Hertz", 0.0), (f"Tsuji α_n = {ALPHA_N:g}", ALPHA_N)):
            here = tapered_scene(*args.set, alpha=alpha)
            run = simulate(here, LEVEL)
            ours = run.histories["sensor_force"]
            half, _ = granchain_wall_force(tapered_scene(*args.set, alpha=alpha, refine=2))
            lammps = run_lammps(args.lmp, lammps_input(here, str(out)), out)
            theirs = lammps.wall_force
            if theirs.shape != ours.shape:
                raise RuntimeError(f"LAMMPS wrote {theirs.shape[0]} samples, granchain "
                                   f"{ours.shape[0]}")
            peak = ours.max()
            error = np.abs(ours - theirs).max() / peak
            worst = max(worst, error)
            # the running sum's last contact is the wall's: the fix's own sum, to round-off
            summed = np.abs(lammps.contact_forces[:, -1] - theirs).max() / peak
            if summed > 1e-9:
                raise RuntimeError(f"LAMMPS's per-atom z-forces sum to the wall force only to "
                                   f"{summed:.1e} of its peak")
            pulses[label], decays[label] = pulse_table(here, run, lammps)
            print(f"| {label} | {peak:.6f} | {ours.argmax() * every * dt * 1e3:.4f} | "
                  f"{theirs.max():.6f} | {error:.1e} | {np.abs(ours - half).max() / peak:.1e} "
                  f"| {run.wall_time:.2f} / {lammps.wall_time:.2f} |")
            if alpha > 0.0:  # LAMMPS damps with the half-step velocity: first order in dt
                for k in (2, 4):
                    finer_scene = tapered_scene(*args.set, alpha=alpha, refine=k)
                    finer, _ = granchain_wall_force(finer_scene)
                    theirs = run_lammps(args.lmp, lammps_input(finer_scene, str(out)),
                                        out).wall_force
                    print(f"| {label}, dt/{k} on both sides | {finer.max():.6f} | | "
                          f"{theirs.max():.6f} | "
                          f"{np.abs(finer - theirs).max() / finer.max():.1e} | | |")
            if alpha == 0.0:  # the comparison's resolution: one modulus 1 % off on one side
                stiffer = run_lammps(args.lmp, lammps_input(here, str(out), 1.01),
                                     out).wall_force
                print(f"| pure Hertz, LAMMPS's bead E 1 % higher (for scale) | | | "
                      f"{stiffer.max():.6f} | {np.abs(ours - stiffer).max() / peak:.1e} | | |")
    for label, lines in pulses.items():
        print(f"\nThe leading pulse, {label} (granchain.quantities.wave_profile on both sides' "
              "every-contact force histories):\n")
        print("\n".join(lines))
    ok = worst <= TOLERANCE
    print(f"\n{'PASS' if ok else 'FAIL'}: the wall force's largest difference, {worst:.1e}, "
          f"{'<=' if ok else '>'} {TOLERANCE:g}")
    decay = max(abs(d) for d in decays.values())
    decay_ok = decay <= DECAY_TOLERANCE
    print(f"{'PASS' if decay_ok else 'FAIL'}: the decays' largest relative difference, "
          f"{decay:.1e}, {'<=' if decay_ok else '>'} {DECAY_TOLERANCE:g}")
    return 0 if ok and decay_ok else 1


if __name__ == "__main__":
    sys.exit(main())
